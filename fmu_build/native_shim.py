"""Install our native FMI 2.0 layer into pythonfmu-built FMUs.

:func:`install_native_shim` replaces pythonfmu's ``binaries/linux64/<id>.so`` with a compiled
copy of ``native/fmi2_slave_layer.c`` (every FMI 2.0 co-simulation function, implemented on the
Python slave object through the C API) and ``native/python_runtime.c`` (finds, loads and starts
a CPython when the host has none). pythonfmu's Linux library is not shipped any more; the
win64 binary stays pythonfmu's own.

Why: pythonfmu 0.7.0's Linux binary does not link libpython (a C/C++ host that dlopens it with
RTLD_LOCAL fails with ``undefined symbol: _Py_NoneStruct``), cannot return fmi2Error, and costs
about 2 us a call (docs/performance.md).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import warnings
import zipfile
from pathlib import Path

__all__ = ["find_libpython", "install_native_shim", "compile_shim", "LAYER_SOURCES", "LAYER_MARKER"]

_NATIVE = Path(__file__).parent / "native"
# The FMI layer and the interpreter discovery it calls (python_runtime.h).
LAYER_SOURCES = (_NATIVE / "fmi2_slave_layer.c", _NATIVE / "python_runtime.c")
_LAYER_HEADERS = (_NATIVE / "python_runtime.h",)
LAYER_MARKER = b"hydroarm-fmi2-slave-layer 1"  # a string in the layer's binary: already installed
_PLATFORM_DIR = "binaries/linux64"
# -z nodelete: the library stays mapped after dlclose, because Python objects made while it ran
# may outlive the host's handle (fmi2_slave_layer.c, header).
_CFLAGS = ["-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-fvisibility=hidden", "-Wl,-z,nodelete"]


class NativeShimError(RuntimeError):
    """The shim cannot be built for this interpreter."""


def _libpython_soname() -> str:
    soname = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY") or ""
    return str(soname)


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


def _find_compiler() -> str | None:
    cc = os.environ.get("CC")
    if cc:
        # CC may contain flags ("gcc -m64"); only the first word is the program.
        prog = cc.split()[0]
        return cc if shutil.which(prog) else None
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return name
    return None


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(tempfile.gettempdir(), f"hydroarm-cache-{os.getuid()}")
    d = Path(base) / "hydroarm_fmi2_shim"
    d.mkdir(parents=True, exist_ok=True)
    return d


def compile_shim(libpython: Path, dest: Path | None = None, python_executable: str | None = None) -> Path:
    """Compile the shim for ``libpython``; returns the path of the .so.

    ``python_executable`` (default ``sys.executable``, possibly a venv's
    python) is baked in and handed to ``Py_SetProgramName`` when the shim
    starts Python in a non-Python host, so ``sys.prefix``/site-packages match
    the build environment.  The result is cached per (source hash, libpython,
    interpreter, compiler) in a temp/cache directory.  The shim is independent of the model identifier (it
    locates its inner library from its own file name at run time).
    Raises :class:`NativeShimError` if no compiler is available or compilation fails.
    """
    cc = _find_compiler()
    if cc is None:
        raise NativeShimError(
            f"no C compiler found (CC={os.environ.get('CC')!r}; tried cc, gcc, clang on PATH)"
        )
    source = b"\0".join(path.read_bytes() for path in LAYER_SOURCES + _LAYER_HEADERS)
    soname = _libpython_soname()
    exe = python_executable or sys.executable
    home = sys.base_prefix
    key = hashlib.sha256(
        b"\0".join(x.encode() if isinstance(x, str) else x for x in (source, str(libpython), soname, exe, home, cc))
    ).hexdigest()[:16]
    out = dest if dest is not None else _cache_dir() / f"fmi2_slave_layer-{key}.so"
    if dest is None and out.is_file():
        return out
    tmp_out = out.with_name(out.name + f".tmp{os.getpid()}")

    def c_str(s: str) -> str:
        return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'

    cmd = (
        cc.split()
        + _CFLAGS
        + [
            f"-DSHIM_LIBPYTHON_PATH={c_str(str(libpython))}",
            f"-DSHIM_LIBPYTHON_SONAME={c_str(soname)}",
            f"-DSHIM_PYTHON_EXECUTABLE={c_str(exe)}",
            f"-DSHIM_PYTHON_HOME={c_str(home)}",
            f"-I{_NATIVE}",
            "-o",
            str(tmp_out),
            *map(str, LAYER_SOURCES),
            "-ldl",
        ]
    )
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise NativeShimError(f"running the C compiler failed: {' '.join(cmd)}: {exc}") from exc
    if proc.returncode != 0 or not tmp_out.is_file():
        tmp_out.unlink(missing_ok=True)
        raise NativeShimError(
            f"compiling the FMI layer failed (exit {proc.returncode}): {' '.join(cmd)}\n{proc.stderr.strip()}"
        )
    os.replace(tmp_out, out)
    return out


def install_native_shim(fmu_path: Path, model_identifier: str) -> bool:
    """Install the native FMI layer into ``fmu_path`` (rewritten in place).

    The compiled layer replaces pythonfmu's ``binaries/linux64/<id>.so`` (which is not kept:
    nothing uses it). Returns True on success. If the layer cannot be built (no compiler,
    compile error, no shared libpython) the FMU is left unchanged, a warning is emitted and
    False is returned. Installing twice is a no-op (True).
    """
    fmu_path = Path(fmu_path)
    binary = f"{_PLATFORM_DIR}/{model_identifier}.so"

    with zipfile.ZipFile(fmu_path) as zin:
        if binary not in zin.namelist():
            raise FileNotFoundError(f"{fmu_path}: no {binary} in the FMU (wrong model identifier?)")
        if LAYER_MARKER in zin.read(binary):
            return True  # already installed

    try:
        layer = compile_shim(find_libpython())
    except NativeShimError as exc:
        warnings.warn(
            f"{fmu_path.name}: native FMI layer not installed ({exc}). The FMU keeps pythonfmu's plain "
            f"binary {binary}, which works from Python hosts (fmpy) but C/C++ hosts cannot load "
            "without LD_PRELOAD=libpythonX.Y.so, and errors are reported as fmi2Discard/fmi2Fatal "
            "instead of fmi2Error.",
            RuntimeWarning,
            stacklevel=2,
        )
        return False

    fd, tmp_name = tempfile.mkstemp(prefix=fmu_path.name + ".", suffix=".tmp", dir=str(fmu_path.parent))
    os.close(fd)
    try:
        with zipfile.ZipFile(fmu_path) as zin, zipfile.ZipFile(tmp_name, "w", zipfile.ZIP_DEFLATED) as zout:
            for item in zin.infolist():
                if item.filename != binary:
                    zout.writestr(item, zin.read(item.filename))
            info = zipfile.ZipInfo(binary, date_time=(2020, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o755 << 16
            zout.writestr(info, layer.read_bytes())
        os.replace(tmp_name, fmu_path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise
    return True
