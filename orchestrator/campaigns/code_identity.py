"""Which hydroarm code a process runs: what the client and every worker of a campaign compare.

A campaign's metrics are computed on the workers by the master and metrics of their own
installed orchestrator package (the physics travels inside the FMUs, by content). The
package's version number does not change from one commit to the next, so a worker left on an
older checkout would pass a version check and silently compute other numbers. The identity
is the version plus a hash of every source file of the orchestrator package as this process
imported it.
"""
import functools
import hashlib
from importlib import metadata
from pathlib import Path

import orchestrator

PACKAGE_DIR = Path(orchestrator.__file__).resolve().parent


@functools.lru_cache(maxsize=None)
def hydroarm_code(package_dir: Path = PACKAGE_DIR) -> str:
    """'<version> sources <12 hex digits>' of the orchestrator package at package_dir (the one
    this process imported, by default): the sha256 of its .py files' paths and bytes, in order."""
    digest = hashlib.sha256()
    for path in sorted(Path(package_dir).rglob("*.py")):
        digest.update(path.relative_to(package_dir).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    try:
        version = metadata.version("hydroarm")
    except metadata.PackageNotFoundError:
        version = "not installed"
    return f"{version} sources {digest.hexdigest()[:12]}"
