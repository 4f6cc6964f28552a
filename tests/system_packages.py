"""The Debian packages some tests need, and the skips where one is missing.

Everything else the suite needs comes from PyPI through the README's commands (the C compiler
too: without cc/gcc/clang, fmu_build.native_shim.find_c_compiler gives the ziglang package's). A test that
needs one of these skips with a message naming the package; README.md lists them in one line
and .ci/run installs them, so that CI runs every test (tests/test_docs.py checks both lists).
DEBIAN_PACKAGES is the one list of allowed skips: `.ci/run` runs the suite with every package
installed, where `.ci/check-skips` lets no test skip, and once more with libtbb12, chromium,
qemu-user, wine64 and valgrind hidden (`.ci/without-packages`), where a skip must name a hidden package of
this list in the words of SKIP_REASON. Any other skip fails CI. One line per package.
"""
import ctypes
import os
import shutil

import pytest

DEBIAN_PACKAGES = {
    "libtbb12": "the Ecos host shipped in ecospy (its library and CLI load libtbb.so.12)",
    "chromium": "the browser test of report.html",
    # The aarch64-linux binary end to end (tests/test_cross_platform.py); the arm64 library needs
    # `dpkg --add-architecture arm64 && apt-get update` first.
    "qemu-user": "qemu-aarch64 runs our arm64 C host with the FMUs' aarch64-linux binary",
    "libpython3.11:arm64": "Debian's arm64 CPython, the Python of the FMUs under qemu",
    "wine64": "runs the FMUs' win64 binary and our Windows C host",
    "valgrind": "checks that our native layer reads no freed memory when a host misuses FMU states",
}

# The words of every such skip; .ci/check-skips rebuilds them (skip_message) to match a skip whole.
SKIP_REASON = "needs the Debian package {package} ({setup}apt-get install {package}): {why}"


def skip_message(package: str, why: str) -> str:
    assert package in DEBIAN_PACKAGES, package
    arch = package.partition(":")[2]  # a foreign architecture's package: apt needs the architecture first
    setup = f"dpkg --add-architecture {arch} && apt-get update && " if arch else ""
    return SKIP_REASON.format(package=package, setup=setup, why=why)


def _skip(package: str, why: str):
    pytest.skip(skip_message(package, why))  # .ci/check-skips allows only skips raised here (tests/report_facts.py)


def require_library(soname: str, package: str) -> None:
    """Skip unless the dynamic loader finds `soname` (e.g. libtbb.so.12)."""
    try:
        ctypes.CDLL(soname)
    except OSError as error:
        _skip(package, str(error))


def require_file(path: str, package: str) -> str:
    """`path` (a file a package installs, e.g. a foreign architecture's library); skips if missing."""
    if not os.path.isfile(path):
        _skip(package, f"{path} not found")
    return path


def require_program(name: str, package: str) -> str:
    """The path of the program `name` (or an absolute path); skips if it is not there."""
    found = shutil.which(name)
    if found is None:
        _skip(package, f"{name} not found")
    return found
