"""Build the arm's native kernel (fmu_build/native/arm_kernel.c over the right-hand side that
fmu_build/kernel_codegen.py generates from plant_fmu/arm_model.py) and pack it into the FMUs that
integrate the model.

The same compilers as our FMI layer (fmu_build/native_shim.py): the system C compiler for this
machine's target where there is one, else the ziglang package's clang, which also makes the
cross builds (aarch64-linux, x86_64-windows). One library per platform serves every CPython
3.10-3.13: its ABI is plain C (doubles in, doubles out), no Python API.

In the FMU the libraries sit beside the packed plant_fmu/native_kernel.py, which loads the one of
its platform with ctypes (KERNEL_DIR/<target>/<KERNEL_NAME><suffix>).
"""
from __future__ import annotations

import hashlib
import shutil
import tempfile
import zipfile
from pathlib import Path

from fmu_build import kernel_codegen
from fmu_build.fmu_archive import rewrite_fmu
from fmu_build.native_shim import (NATIVE_DIR, TARGETS, NativeShimError, Target, _cache_dir, find_c_compiler,
                                   native_target, run_c_compiler)

KERNEL_SOURCE = NATIVE_DIR / "arm_kernel.c"
# The library's file stem, and the folder beside native_kernel.py that holds one per target: the
# loader (plant_fmu/native_kernel.py) has the same two names.
KERNEL_NAME = "hydroarm_kernel"
KERNEL_DIR = "kernel"
# -O2, and -ffp-contract=off: without it a compiler may fuse a * b + c into one FMA instruction
# (clang does by default, and gcc for aarch64), which rounds once instead of twice and so
# departs from the Python's bits (measured on the prototype: 85 % of the right-hand sides differed
# on aarch64). Never -ffast-math or -Ofast: they reassociate sums and assume no NaN, and the
# kernel must take Python's order and NaN semantics. -fno-builtin keeps each math call a call of
# the C library's function (the one CPython calls), not a compiler's constant folding of it.
KERNEL_CFLAGS = ("-O2", "-ffp-contract=off", "-fno-builtin", "-Wall", "-Wextra", "-fvisibility=hidden")
_PLATFORM_FLAGS = {"x86_64-linux": ("-shared", "-fPIC"), "aarch64-linux": ("-shared", "-fPIC", "-s"),
                   "x86_64-windows": ("-shared", "-s")}
# zig links glibc's newest symbol versions without a baseline (pow@GLIBC_2.29): 2.17 is the one
# the FMI layer's binaries need too, so the kernel loads wherever the layer does.
_ZIG_TARGETS = {"x86_64-linux": "x86_64-linux-gnu.2.17", "aarch64-linux": "aarch64-linux-gnu.2.17",
                "x86_64-windows": "x86_64-windows-gnu"}


def kernel_file_name(target: Target) -> str:
    return KERNEL_NAME + target.suffix


def _compiler(target: Target) -> list[str] | None:
    cc = find_c_compiler(target)
    if cc is not None and cc[1:3] == ["-m", "ziglang"]:
        cc = cc[:cc.index("-target") + 1] + [_ZIG_TARGETS[target.name]]
    return cc


def build_kernel(target: Target | None = None, dest: Path | None = None) -> Path:
    """Generate the right-hand side from arm_model.py and compile the kernel for ``target``
    (default: this machine's); returns the library's path (cached per sources, flags, compiler).
    Raises kernel_codegen.TranslationError when the model leaves the translator's subset and
    NativeShimError when there is no compiler or the compile fails."""
    target = target or native_target()
    if target is None:
        raise NativeShimError("no native kernel for this machine")
    cc = _compiler(target)
    if cc is None:
        raise NativeShimError(f"no C compiler found for {target.name} (the ziglang package builds every target)")
    generated = kernel_codegen.generate()
    flags = list(_PLATFORM_FLAGS[target.name]) + list(KERNEL_CFLAGS)
    libs = [] if target.is_windows else ["-lm"]
    key = hashlib.sha256(b"\0".join([generated.source.encode(), KERNEL_SOURCE.read_bytes()]
                                    + [c.encode() for c in cc + flags + libs])).hexdigest()[:16]
    out = dest if dest is not None else _cache_dir() / f"{KERNEL_NAME}-{target.name}-{key}{target.suffix}"
    if dest is None and out.is_file():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="kernel-", dir=out.parent))
    try:
        (work / "arm_rhs.h").write_text(generated.source)
        tmp_out = work / kernel_file_name(target)
        cmd = cc + flags + [f"-I{work}", "-o", str(tmp_out), str(KERNEL_SOURCE)] + libs
        run_c_compiler(cmd, cc, work, tmp_out, out, f"the arm kernel for {target.name}")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return out


def uses_kernel(packed: list) -> bool:
    """Whether an FMU whose packed modules (builder.packed_modules) are ``packed`` loads the kernel."""
    return Path("plant_fmu/native_kernel.py") in [Path(p) for p in packed]


def pack_kernel(fmu_path: Path, vendor: str) -> list[str]:
    """Put the kernel of every target into the FMU's resources, beside the packed native_kernel.py
    of the vendor package; returns the targets packed (all of TARGETS). A target that cannot be
    built (no compiler, a failed compile) stops the build with NativeShimError naming it, the FMU
    left as it was: an FMU that silently lacked a platform's kernel would run the Python model
    there at a fraction of the speed, which nobody would see before a campaign took hours. A
    model outside the translator's subset stops the build too (TranslationError)."""
    fmu_path = Path(fmu_path)
    libraries = {}
    for name, target in TARGETS.items():
        try:
            libraries[name] = build_kernel(target)
        except NativeShimError as exc:
            raise NativeShimError(f"{fmu_path.name}: the native kernel for {name} cannot be built ({exc}); the FMU would "
                                  "run the Python model there, so the build stops (the ziglang package builds every "
                                  "target: pip install -e .)") from exc
    folder = f"resources/{vendor}/plant_fmu/{KERNEL_DIR}"
    paths = {f"{folder}/{name}/{kernel_file_name(TARGETS[name])}": path for name, path in libraries.items()}

    def entry(name: str) -> zipfile.ZipInfo:
        info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_DEFLATED
        info.external_attr = 0o755 << 16
        return info

    def entries(zin):
        yield from ((item, zin.read(item.filename)) for item in zin.infolist() if item.filename not in paths)
        for name, path in paths.items():
            yield entry(name), path.read_bytes()

    with zipfile.ZipFile(fmu_path) as zin:
        rewrite_fmu(fmu_path, entries(zin))
    return sorted(libraries)
