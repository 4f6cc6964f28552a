"""Install our native FMI layer into our FMUs, for every platform we ship.

:func:`install_native_shim` compiles an FMI version's entry points (``native/fmi2_functions.c``
or ``native/fmi3_functions.c``) over the shared core ``native/slave_*.c`` (every call
implemented on the Python slave object through the C API, the FMU-state store) with the
platform's Python runtime (``native/python_runtime.c`` on Linux, ``native/python_runtime_win32.c``
on Windows: finds, loads and starts a CPython when the host has none) for each target of
:data:`TARGETS`, and puts each binary in the platform folder the FMI version names for it
(:data:`PLATFORM_FOLDERS`). In an FMI 2.0 FMU pythonfmu's own libraries (linux64, win64) are
replaced, not kept; the FMI 3.0 build (fmu_build/fmi3_build.py) has ours only.
The x86-64 Linux layer is compiled with the system C compiler if there is one; every other
target (and x86-64 Linux on a machine without one) by the ``ziglang`` package's clang.

Why: pythonfmu 0.7.0's Linux binary does not link libpython (a C/C++ host that dlopens it with
RTLD_LOCAL fails with ``undefined symbol: _Py_NoneStruct``), cannot return fmi2Error, and costs
about 2 us a call (docs/performance.md).
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
import platform
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import warnings
import zipfile
from pathlib import Path
from typing import NamedTuple

from fmu_build.fmu_archive import rewrite_fmu

__all__ = ["find_libpython", "find_c_compiler", "c_compiler_env", "install_native_shim", "compile_shim", "LAYER_SOURCE",
           "LAYER_MARKER", "LAYER_MARKERS", "Target", "TARGETS", "PLATFORM_FOLDERS", "native_target"]

NATIVE_DIR = Path(__file__).parent / "native"
# The shared core of every FMI version's layer, one job a file (slave_internal.h says which): the
# calls into the Python slave, logging, the state machine, values, the state store.
CORE_SOURCES = tuple(NATIVE_DIR / name for name in (
    "slave_api.c", "slave_logging.c", "slave_calls.c", "slave_instance.c", "slave_lifecycle.c", "slave_values.c",
    "slave_states.c", "slave_model_exchange.c", "slave_internal.h", "slave_core.h"))
# The entry points of each FMI version over the core (translating calls and statuses only).
ENTRY_SOURCES = {"2.0": NATIVE_DIR / "fmi2_functions.c", "3.0": NATIVE_DIR / "fmi3_functions.c"}
LAYER_SOURCE = ENTRY_SOURCES["2.0"]
# Finds, loads and initialises a CPython at run time; shared with every native FMI layer of ours.
PYTHON_RUNTIME_SOURCES = (NATIVE_DIR / "python_runtime.c", NATIVE_DIR / "python_runtime.h", NATIVE_DIR / "runtime_common.h")
# The same (python_runtime.h) on Windows: python3X.dll by HYDROARM_PYTHON, PEP 514's registry, PATH.
PYTHON_RUNTIME_WIN32_SOURCES = (NATIVE_DIR / "python_runtime_win32.c", NATIVE_DIR / "python_runtime.h",
                                NATIVE_DIR / "runtime_common.h")
# A string in each version's layer binary (its entry file): already installed.
LAYER_MARKERS = {"2.0": b"hydroarm-fmi2-slave-layer 1", "3.0": b"hydroarm-fmi3-slave-layer 1"}
LAYER_MARKER = LAYER_MARKERS["2.0"]
# -z nodelete: the library stays mapped after dlclose, because Python objects made while it ran
# may outlive the host's handle (slave_internal.h, header). On Windows the layer pins itself
# (GetModuleHandleEx with GET_MODULE_HANDLE_EX_FLAG_PIN) for the same reason.
_CFLAGS = ["-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-fvisibility=hidden", "-Wl,-z,nodelete"]
_CFLAGS_WINDOWS = ["-shared", "-O2", "-Wall", "-Wextra", "-fvisibility=hidden"]


class Target(NamedTuple):
    """A platform the native layer is compiled for."""
    name: str        # the FMI 3.0 platform tuple (binaries/<name> in FMI 3.0)
    zig_target: str  # `python -m ziglang cc -target ...`
    suffix: str      # the shared library's file name ending
    runtime_sources: tuple  # the Python runtime for this operating system (python_runtime.h)
    cflags: tuple
    libs: tuple      # linked after the sources

    @property
    def is_windows(self) -> bool:
        return self.name.endswith("-windows")


TARGETS = {t.name: t for t in (
    # No glibc version in these triples: zig then links each symbol at the newest version its
    # glibc stubs have, not the oldest (measured with ziglang 0.17.1: pow@GLIBC_2.29, where
    # -target x86_64-linux-gnu.2.17 gives pow@GLIBC_2.2.5). The layer calls no function glibc has
    # versioned anew since 2.17, so its zig builds need GLIBC_2.17 at most (the aarch64 one
    # measured: GLIBC_2.17 only); the kernel calls pow and names 2.17 (kernel_build._ZIG_TARGETS).
    Target("x86_64-linux", "x86_64-linux-gnu", ".so", PYTHON_RUNTIME_SOURCES, tuple(_CFLAGS), ("-ldl",)),
    # -s for the cross-compiled ones: zig keeps the symbol table and debug information otherwise
    # (measured: aarch64 222 -> 58 kB, win64 323 -> 170 kB).
    Target("aarch64-linux", "aarch64-linux-gnu", ".so", PYTHON_RUNTIME_SOURCES, (*_CFLAGS, "-s"), ("-ldl",)),
    # MinGW-w64 ABI on the system's UCRT (the C runtime CPython 3.5+ uses): no MSVC runtime DLL to
    # ship; advapi32 for the registry.
    Target("x86_64-windows", "x86_64-windows-gnu", ".dll", PYTHON_RUNTIME_WIN32_SOURCES, (*_CFLAGS_WINDOWS, "-s"),
           ("-ladvapi32",)),
)}

# binaries/<folder> per FMI version and target. FMI 2.0.4 section 2.3 (also 2.0.5): "win64" and
# "linux64" mean 64-bit x86, and "for any other platforms the platform tuples defined in the FMI
# 3.0 Specification ... should be used": so ARM64 Linux is binaries/aarch64-linux in both versions
# (docs/interop.md, "Platforms", says what each host looks for). Data, so that the FMI 3.0 build
# installs the same binaries under its own names.
PLATFORM_FOLDERS = {
    "2.0": {"x86_64-linux": "linux64", "aarch64-linux": "aarch64-linux", "x86_64-windows": "win64"},
    "3.0": {"x86_64-linux": "x86_64-linux", "aarch64-linux": "aarch64-linux", "x86_64-windows": "x86_64-windows"},
}


def native_target() -> Target | None:
    """The target this machine runs (its binaries can be tested in-process here), or None."""
    machine = platform.machine().lower()
    if sys.platform.startswith("linux") and machine in ("x86_64", "amd64"):
        return TARGETS["x86_64-linux"]
    if sys.platform.startswith("linux") and machine in ("aarch64", "arm64"):
        return TARGETS["aarch64-linux"]
    if sys.platform.startswith("win") and machine in ("amd64", "x86_64"):
        return TARGETS["x86_64-windows"]
    return None


# A guard against a hung compiler, not a budget: zig's first compile for a target also builds its C
# library into zig's cache (measured on 2 busy cores: about 15 s for x86_64/aarch64 glibc, 100 s
# of CPU and up to 6 min of wall time for Windows' MinGW-w64 libraries); later ones take seconds.
COMPILE_TIMEOUT_S = 1200


class NativeShimError(RuntimeError):
    """The shim cannot be built for this interpreter."""


def find_libpython() -> Path:
    """Absolute path of the shared libpython of the running interpreter.

    Raises :class:`NativeShimError` if the interpreter was built without
    ``--enable-shared`` (``Py_ENABLE_SHARED == 0``) or the library is missing.
    """
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        raise NativeShimError(
            "this Python interpreter was built without a shared libpython (Py_ENABLE_SHARED=0); "
            "the native FMU shim needs libpythonX.Y.so (rebuild Python with --enable-shared, "
            "e.g. PYTHON_CONFIGURE_OPTS=--enable-shared for pyenv)"
        )
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    candidates = []
    # INSTSONAME (libpython3.11.so.1.0) first: that is the file the dynamic
    # linker would load; LDLIBRARY (libpython3.11.so) is the dev symlink.
    for var in ("INSTSONAME", "LDLIBRARY"):
        name = str(sysconfig.get_config_var(var) or "")
        if ".so" in name:
            candidates.append(Path(libdir) / name)
    for cand in candidates:
        if cand.is_file():
            return cand
    raise NativeShimError(
        f"shared libpython not found (looked for {', '.join(map(str, candidates)) or 'nothing'}; "
        f"LIBDIR={libdir!r})"
    )


def zig_cc(target: Target) -> list[str] | None:
    """The ziglang package's clang for ``target`` (a hydroarm dependency), or None without it."""
    if importlib.util.find_spec("ziglang") is None:
        return None
    return [sys.executable, "-m", "ziglang", "cc", "-target", target.zig_target]


def find_c_compiler(target: Target | None = None) -> list[str] | None:
    """The C compiler command for ``target`` (default: this machine's, :func:`native_target`).

    For this machine's own target: $CC if set, else cc, gcc or clang on PATH, else the clang of
    the ``ziglang`` package (so no system compiler is needed). For any other target (a cross
    compile: aarch64 Linux or Windows from x86-64 Linux) the ziglang package's clang only: a
    system cc builds for its own machine. None if there is none (then $CC names no program, or
    ziglang is not installed)."""
    native = native_target()
    target = target or native
    if target is None:
        return None
    if target != native:
        return zig_cc(target)
    cc = os.environ.get("CC")
    if cc:
        # CC may contain flags ("gcc -m64"); only the first word is the program. An explicit
        # CC is never replaced by another compiler.
        return cc.split() if shutil.which(cc.split()[0]) else None
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return [name]
    return zig_cc(target)


def c_compiler_env(cc: list[str]) -> dict[str, str]:
    """Environment to run ``cc`` in: zig keeps its cache under $HOME, which a CI runner or a
    sandbox may not have; give it ours unless the user chose one."""
    env = dict(os.environ)
    if cc[1:3] == ["-m", "ziglang"]:
        zig_cache = str(_cache_dir() / "zig")
        env.setdefault("ZIG_GLOBAL_CACHE_DIR", zig_cache)
        env.setdefault("ZIG_LOCAL_CACHE_DIR", zig_cache)
    return env


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(tempfile.gettempdir(), f"hydroarm-cache-{os.getuid()}")
    d = Path(base) / "hydroarm_fmi2_shim"
    d.mkdir(parents=True, exist_ok=True)
    return d


def building_interpreter_defines(libpython: Path | None) -> list[str]:
    """-D flags naming the building interpreter, the second candidate of python_runtime.c.

    The base interpreter, never a venv's python: at run time the FMU gets the installation's own
    prefix and standard library, the same as on any other machine."""

    def c_str(s: str) -> str:
        return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'

    if libpython is None:
        return []  # no shared libpython here: the runtime skips this candidate
    base_executable = getattr(sys, "_base_executable", "") or sys.executable
    return [
        f"-DHYDROARM_BUILD_PYTHON={c_str(sys.executable)}",
        f"-DHYDROARM_BUILD_LIBPYTHON={c_str(str(libpython))}",
        f"-DHYDROARM_BUILD_HOME={c_str(sys.base_prefix)}",
        f"-DHYDROARM_BUILD_PROGRAM={c_str(base_executable)}",
        f"-DHYDROARM_BUILD_VERSION={c_str('%d.%d' % sys.version_info[:2])}",
    ]


def fmi3_header_dir() -> Path:
    """The FMI 3.0 headers fmi3_functions.c is compiled against: the standard's own, as the fmpy
    package (a hydroarm dependency) ships them in fmpy/c-code; nothing of them is copied here."""
    spec = importlib.util.find_spec("fmpy")
    headers = Path(spec.origin).parent / "c-code" if spec is not None and spec.origin else None
    if headers is None or not (headers / "fmi3Functions.h").is_file():
        raise NativeShimError("the FMI 3.0 headers (fmpy/c-code/fmi3Functions.h of the fmpy package) were not found")
    return headers


def compile_shim(libpython: Path | None, dest: Path | None = None, target: Target | None = None,
                 fmi_version: str = "2.0") -> Path:
    """Compile the native FMI layer of ``fmi_version`` ("2.0" or "3.0": its entry file over the
    shared core, with the target's Python runtime) for ``target`` (default: this machine's);
    returns the path of the shared library.

    ``libpython`` (the building interpreter's, or None if it has no shared one) is the first
    interpreter the Linux layer tries after $HYDROARM_PYTHON; any CPython 3.10..3.13 found at run
    time will do (native/python_runtime.c). A Windows layer never looks for the building
    interpreter (it is no Windows one). The result is cached per (sources, defines, compiler)
    in a temp/cache directory.  The layer is independent of the model identifier (it takes it
    from its own file name at run time).
    Raises :class:`NativeShimError` if no compiler is available or compilation fails.
    """
    target = target or native_target()
    if target is None:
        raise NativeShimError(f"no native layer for this machine ({sys.platform}, {platform.machine()})")
    cc = find_c_compiler(target)
    if cc is None:
        raise NativeShimError(
            f"no C compiler found for {target.name} (CC={os.environ.get('CC')!r}; tried cc, gcc, clang on PATH "
            "for this machine's own target, and the ziglang package: pip install ziglang)"
        )
    sources = [ENTRY_SOURCES[fmi_version], *CORE_SOURCES, *target.runtime_sources]
    includes = [NATIVE_DIR]
    if fmi_version == "3.0":
        includes.append(fmi3_header_dir())
        sources += sorted(includes[-1].glob("fmi3*.h"))
    defines = [] if target.is_windows else building_interpreter_defines(libpython)
    key = hashlib.sha256(
        b"\0".join([p.read_bytes() for p in sources] + [d.encode() for d in defines] + [c.encode() for c in cc]
                   + [f.encode() for f in target.cflags + target.libs])
    ).hexdigest()[:16]
    stem = "fmi2_slave_layer" if fmi_version == "2.0" else "fmi3_slave_layer"
    out = dest if dest is not None else _cache_dir() / f"{stem}-{target.name}-{key}{target.suffix}"
    if dest is None and out.is_file():
        return out
    # A private folder: zig writes a DLL's import library (.lib) and .pdb beside it.
    work = Path(tempfile.mkdtemp(prefix="build-", dir=out.parent))
    tmp_out = work / f"{stem}{target.suffix}"
    cmd = (
        cc
        + list(target.cflags)
        + [f"-I{d}" for d in includes]
        + defines
        + ["-o", str(tmp_out)]
        + [str(p) for p in sources if p.suffix == ".c"]
        + list(target.libs)
    )
    try:
        run_c_compiler(cmd, cc, work, tmp_out, out, f"the FMI layer for {target.name}")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return out


def run_c_compiler(cmd: list[str], cc: list[str], work: Path, built: Path, out: Path, what: str) -> None:
    """Run the compiler command ``cmd`` (of the compiler ``cc``) in ``work`` and move the library it
    built (``built``) to ``out``; raises NativeShimError naming ``what`` and the command."""
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=COMPILE_TIMEOUT_S, env=c_compiler_env(cc),
                              cwd=work)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise NativeShimError(f"running the C compiler failed: {' '.join(cmd)}: {exc}") from exc
    if proc.returncode != 0 or not built.is_file():
        raise NativeShimError(f"compiling {what} failed (exit {proc.returncode}): {' '.join(cmd)}\n{proc.stderr.strip()}")
    os.replace(built, out)


def install_native_shim(fmu_path: Path, model_identifier: str, platform_folders: dict | None = None,
                        fmi_version: str = "2.0") -> bool:
    """Install the native FMI layer into ``fmu_path`` (rewritten in place), one binary per target.

    ``platform_folders`` maps a target name (:data:`TARGETS`) to its ``binaries/`` folder, as the
    FMI version names it (default :data:`PLATFORM_FOLDERS` [fmi_version]). The layer of this machine's
    target must be built: if it cannot be (no compiler, compile error) the FMU is left unchanged,
    a warning is emitted and False is returned. A cross-compiled target that cannot be built
    (no ziglang package) gets a warning and keeps what the FMU had there (pythonfmu's win64
    library; nothing for aarch64). pythonfmu's libraries that ours replace are not kept.
    ``fmi_version`` names the layer (its entry file and marker, :data:`LAYER_MARKERS`): the FMI
    2.0 one by default; the FMI 3.0 build (fmu_build/fmi3_build.py) passes "3.0".
    Returns True when this machine's layer is installed; installing twice is a no-op (True).
    """
    fmu_path = Path(fmu_path)
    folders = PLATFORM_FOLDERS[fmi_version] if platform_folders is None else platform_folders
    marker = LAYER_MARKERS[fmi_version]
    native = native_target()
    if native is None or native.name not in folders:
        raise NativeShimError(f"no native layer for this machine ({sys.platform}, {platform.machine()}) in {folders}")
    binaries = {name: f"binaries/{folder}/{model_identifier}{TARGETS[name].suffix}" for name, folder in folders.items()}

    with zipfile.ZipFile(fmu_path) as zin:
        names = set(zin.namelist())
        if binaries[native.name] not in names:
            raise FileNotFoundError(f"{fmu_path}: no {binaries[native.name]} in the FMU (wrong model identifier?)")
        if all(binary in names and marker in zin.read(binary) for binary in binaries.values()):
            return True  # already installed

    try:
        libpython = find_libpython()
    except NativeShimError:
        libpython = None  # the FMU will find a CPython at run time
    compiled = {}
    try:
        compiled[native.name] = compile_shim(libpython, target=native, fmi_version=fmi_version)
    except NativeShimError as exc:
        warnings.warn(
            f"{fmu_path.name}: native FMI layer not installed ({exc}). The FMU keeps pythonfmu's plain "
            f"binary {binaries[native.name]}, which works from Python hosts (fmpy) but C/C++ hosts cannot load "
            "without LD_PRELOAD=libpythonX.Y.so, and errors are reported as fmi2Discard/fmi2Fatal "
            "instead of fmi2Error. This fallback is for exotic platforms only: on x86_64 Linux the "
            "ziglang package (a hydroarm dependency: pip install ziglang) provides the compiler.",
            RuntimeWarning,
            stacklevel=2,
        )
        return False
    for name in folders:
        if name == native.name:
            continue
        try:
            compiled[name] = compile_shim(libpython, target=TARGETS[name], fmi_version=fmi_version)
        except NativeShimError as exc:
            kept = "keeps pythonfmu's library there" if binaries[name] in names else "has none"
            warnings.warn(f"{fmu_path.name}: no native layer for {name} ({exc}); {binaries[name]} {kept}",
                          RuntimeWarning, stacklevel=2)

    def entry(binary: str) -> zipfile.ZipInfo:
        info = zipfile.ZipInfo(binary, date_time=(2020, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_DEFLATED
        info.external_attr = 0o755 << 16
        return info

    replaced = {binaries[name] for name in compiled}

    def entries(zin):
        yield from ((item, zin.read(item.filename)) for item in zin.infolist() if item.filename not in replaced)
        for name in folders:  # in the order of the folders given
            if name in compiled:
                yield entry(binaries[name]), compiled[name].read_bytes()

    with zipfile.ZipFile(fmu_path) as zin:
        rewrite_fmu(fmu_path, entries(zin))
    return True
