"""The Python an FMU carries for run time: pythonfmu's run-time modules without its builder, and
every packed source compiled in advance for the building interpreter.

Why: a host pays for the FMU's Python at every fmi2Instantiate of a fresh process, and these two
were a third of that cost (docs/performance.md, seventh round):
- pythonfmu's package __init__ imports its builder (argparse, inspect, xml.dom.minidom, zipfile),
  which nothing inside an FMU uses; the FMU keeps a run-time __init__ that exports the same
  names but FmuBuilder.
- Without a .pyc every packed module is compiled from source at the first instantiation in each
  process (the resources are extracted afresh, so no cache survives). The .pyc files are
  checked-hash ones (PEP 552): the interpreter hashes the source next to it and compiles again if
  they differ, so an edited resource is never shadowed by a stale .pyc, and the extraction's
  timestamps do not matter. They carry the building interpreter's cache tag (cpython-311 ...);
  another CPython ignores them and compiles, as before.
"""
from __future__ import annotations

import importlib.util
import py_compile
import tempfile
import zipfile
from pathlib import Path, PurePosixPath

from fmu_build.fmu_archive import rewrite_fmu

PYTHONFMU_DIR = "resources/pythonfmu/"
# pythonfmu's modules that only build FMUs: its builder and the command line around it.
BUILD_ONLY_MODULES = ("builder.py", "csvbuilder.py", "deploy.py", "__main__.py")
# pythonfmu 0.7.0's __init__ without `from .builder import FmuBuilder`.
RUNTIME_INIT = (
    '"""pythonfmu\'s run-time modules, as packed into a hydroarm FMU (its builder is left out: '
    'fmu_build/runtime_code.py)."""\n'
    "from ._version import __version__\n"
    "from .enums import Fmi2Causality, Fmi2Initial, Fmi2Variability\n"
    "from .fmi2slave import Fmi2Slave\n"
    "from .variables import Boolean, Integer, Real, String\n"
    "from .default_experiment import DefaultExperiment\n"
)
_EXPECTED_INIT_IMPORT = "from .builder import FmuBuilder"


def runtime_entries(fmu: zipfile.ZipFile) -> list:
    """[(ZipInfo or name, bytes)] of the FMU with pythonfmu reduced to its run-time modules and a
    checked-hash .pyc beside every resources/**.py; raises ValueError if pythonfmu's __init__ is
    not the one RUNTIME_INIT stands for (another pythonfmu version: look again before packing)."""
    entries = []
    for item in fmu.infolist():
        name = item.filename
        if name.endswith(".pyc"):
            continue  # compiled again below, from the sources as packed
        if name.startswith(PYTHONFMU_DIR) and name[len(PYTHONFMU_DIR):] in BUILD_ONLY_MODULES:
            continue
        data = fmu.read(name)
        if name == PYTHONFMU_DIR + "__init__.py":
            if _EXPECTED_INIT_IMPORT not in data.decode("utf-8"):
                raise ValueError(f"{name} does not import {_EXPECTED_INIT_IMPORT!r}: not pythonfmu 0.7.0's; "
                                 "check RUNTIME_INIT against it")
            data = RUNTIME_INIT.encode("utf-8")
        entries.append((item, data))
    with tempfile.TemporaryDirectory(prefix="hydroarm_pyc_") as folder:
        compiled = []
        for item, data in entries:
            name = item.filename
            if name.startswith("resources/") and name.endswith(".py"):
                compiled.append((_pyc_name(name), _checked_hash_pyc(Path(folder), name, data)))
    return entries + compiled


def _pyc_name(source_name: str) -> str:
    """resources/a/b.py -> resources/a/__pycache__/b.<cache tag>.pyc, as the importer looks for it."""
    path = PurePosixPath(source_name)
    return str(path.parent / "__pycache__" / PurePosixPath(importlib.util.cache_from_source(path.name)).name)


def _checked_hash_pyc(folder: Path, name: str, source: bytes) -> bytes:
    source_path = folder / name
    source_path.parent.mkdir(parents=True, exist_ok=True)
    source_path.write_bytes(source)
    pyc_path = folder / (name + "c")
    # dfile: the name a traceback shows until the importer sets the extracted path in its place.
    py_compile.compile(str(source_path), cfile=str(pyc_path), dfile=name, doraise=True,
                       invalidation_mode=py_compile.PycInvalidationMode.CHECKED_HASH)
    return pyc_path.read_bytes()


def pack_runtime_code(fmu_path: Path) -> None:
    """Rewrite the FMU at fmu_path in place with runtime_entries (running it twice changes nothing)."""
    with zipfile.ZipFile(fmu_path) as zin:
        entries = runtime_entries(zin) if _needs_packing(zin) else None
    if entries is not None:
        rewrite_fmu(fmu_path, entries)


def _needs_packing(fmu: zipfile.ZipFile) -> bool:
    init = PYTHONFMU_DIR + "__init__.py"
    return init in fmu.namelist() and fmu.read(init).decode("utf-8") != RUNTIME_INIT
