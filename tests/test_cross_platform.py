"""The FMUs' binaries for the other platforms, checked on this x86-64 Linux machine (issue 19).

ARM64 Linux, end to end: our C host (tests/data/fmi2_host.c) cross-compiled by the ziglang
package for aarch64-linux-gnu runs under `qemu-aarch64 -L /` with each FMU's
binaries/aarch64-linux library and Debian's arm64 CPython (libpython3.11:arm64); every FMU
steps and its output matches the x86-64 result (fmpy in this process) to 1e-9 relative, and
bad input is still fmi2Error. (fmpy's communication points are k dt, its steps their
differences; the host adds dt up, so the plant's adaptive steps differ in the last bits. The
closed loop on aarch64 bit for bit, the host making the orchestrator's calls:
tests/test_closed_loop_on_aarch64.py.) The FMI 3.0 builds (fmus/fmi3/) the same way with an FMI 3.0 C host
(tests/data/fmi3_host.c: fmi3InstantiateCoSimulation, fmi3DoStep, fmi3GetFloat64) on their
binaries/aarch64-linux library: they match the FMI 2.0 x86-64 result too, and bad input is fmi3Error.

Windows, as far as wine64 can check it (no Windows CPython can be installed here): a Windows C
host (tests/data/fmi2_win_check.c) shows that each FMU's win64 DLL (our layer, built by zig for
x86_64-windows-gnu) loads, exports every FMI 2.0 co-simulation function and, with no CPython,
gives fmi2Instantiate = NULL and one fmi2Error message naming every candidate; that
pythonfmu's own win64 DLL does not even load there; and, with a stand-in python3X.dll
(tests/data/fake_python.c), that the registry, PATH and HYDROARM_PYTHON lead to it and it is
refused with the reason. Each FMI 3.0 FMU's x86_64-windows DLL likewise (tests/data/fmi3_win_check.c):
it loads, exports every function of the standard's fmi3Functions.h and, with no CPython, gives
fmi3InstantiateCoSimulation = NULL and one fmi3Error message. What runs after a real CPython
starts is untested on Windows (docs/interop.md, "Platforms").
"""
from __future__ import annotations

import os
import re
import shutil
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fmu_build.native_shim import (LAYER_MARKER, LAYER_MARKERS, PLATFORM_FOLDERS, TARGETS, c_compiler_env, find_c_compiler,
                                   fmi3_header_dir)
from system_packages import require_file, require_program
from test_foreign_machine import RUNS, arm_fmus, home_results  # noqa: F401 -- arm_fmus, home_results are fixtures
from test_native_shim import DATA, _extract, _parse_host

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="cross-checks run on a Linux machine")

ARM64_LIBPYTHON = "/usr/lib/aarch64-linux-gnu/libpython3.11.so.1.0"  # Debian 12's libpython3.11:arm64
ARM64_VS_X86_64_REL = 1e-9  # issue 19; measured: see test_each_fmu_steps_on_arm64_as_on_x86_64
FOLDERS = PLATFORM_FOLDERS["2.0"]
FOLDERS3 = PLATFORM_FOLDERS["3.0"]
ELF_MACHINE = {"x86_64-linux": 62, "aarch64-linux": 183}  # EM_X86_64, EM_AARCH64
PE_MACHINE_AMD64 = 0x8664


def _compile_for(target_name: str, out: Path, source: Path, *flags: str) -> Path:
    cc = find_c_compiler(TARGETS[target_name])
    if cc is None:
        pytest.skip(f"no C compiler for {target_name} (the ziglang package, a hydroarm dependency)")
    p = subprocess.run(cc + ["-O1", "-Wall", *flags, "-o", str(out), str(source)], capture_output=True, text=True,
                       env=c_compiler_env(cc), timeout=600, cwd=out.parent)
    assert p.returncode == 0, p.stderr
    return out


# --------------------------------------------------------------------------- what the FMUs carry
@pytest.mark.parametrize("fmi_version", ["2.0", "3.0"])
def test_every_fmu_carries_our_layer_for_each_platform(fmu_dir, fmi_version):
    folders = PLATFORM_FOLDERS[fmi_version]
    other_marker = LAYER_MARKERS["3.0" if fmi_version == "2.0" else "2.0"]
    for name in RUNS:
        path = fmu_dir / f"{name}.fmu" if fmi_version == "2.0" else fmu_dir / "fmi3" / f"{name}.fmu"
        with zipfile.ZipFile(path) as z:
            binaries = sorted(n for n in z.namelist() if n.startswith("binaries/"))
            assert binaries == sorted(f"binaries/{folders[t]}/{name}{TARGETS[t].suffix}" for t in folders), binaries
            for target in folders:
                data = z.read(f"binaries/{folders[target]}/{name}{TARGETS[target].suffix}")
                assert LAYER_MARKERS[fmi_version] in data and other_marker not in data, (name, target)
                if TARGETS[target].is_windows:
                    pe = struct.unpack_from("<I", data, 0x3C)[0]
                    assert data[:2] == b"MZ" and data[pe:pe + 4] == b"PE\0\0"
                    assert struct.unpack_from("<H", data, pe + 4)[0] == PE_MACHINE_AMD64, name
                else:
                    assert data[:4] == b"\x7fELF" and struct.unpack_from("<H", data, 18)[0] == ELF_MACHINE[target], (name, target)


# --------------------------------------------------------------------------- ARM64 Linux under qemu
@pytest.fixture(scope="module")
def qemu_aarch64() -> list[str]:
    qemu = require_program("qemu-aarch64", "qemu-user")
    require_file(ARM64_LIBPYTHON, "libpython3.11:arm64")
    return [qemu, "-L", "/"]  # the arm64 loader and libraries come from Debian's multiarch tree


@pytest.fixture(scope="module")
def arm64_fmus(fmu_dir, tmp_path_factory):
    """name -> (unzipped dir, model description, arm64 C host compiled with its value references)."""
    from fmpy import read_model_description

    out = {}
    hosts = tmp_path_factory.mktemp("arm64_hosts")
    for name, run in RUNS.items():
        d = _extract(fmu_dir / f"{name}.fmu", tmp_path_factory.mktemp(f"arm64_{name}"))
        md = read_model_description(str(d))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        host = _compile_for("aarch64-linux", hosts / f"host_{name}", DATA / "fmi2_host.c", f"-DHOST_VR_K={vr[run['k'][0]]}",
                            f"-DHOST_VR_U={vr[run['u'][0]]}", f"-DHOST_VR_Y={vr[run['y']]}", "-ldl", "-lm")
        out[name] = (d, md, host)
    return out


def _run_arm64(qemu: list[str], arm64_fmus, name: str, tmp: Path, k=None, u=None, **env: str) -> subprocess.CompletedProcess:
    d, md, host = arm64_fmus[name]
    run = RUNS[name]
    so = d / "binaries" / FOLDERS["aarch64-linux"] / f"{md.coSimulation.modelIdentifier}.so"
    args = [str(host), str(so), str(d / "resources"), md.guid, str(run["k"][1] if k is None else k),
            str(run["u"][1] if u is None else u), str(run["nsteps"]), str(run["dt"])]
    base = {"PATH": "/usr/bin:/bin", "HOME": str(tmp), "HYDROARM_PYTHON_VERBOSE": "1"}
    return subprocess.run(qemu + args, capture_output=True, text=True, env={**base, **env}, timeout=300)


@pytest.mark.parametrize("name", list(RUNS))
def test_each_fmu_steps_on_arm64_as_on_x86_64(name, qemu_aarch64, arm64_fmus, home_results, tmp_path):  # noqa: F811
    p = _run_arm64(qemu_aarch64, arm64_fmus, name, tmp_path, HYDROARM_PYTHON=ARM64_LIBPYTHON)
    assert p.returncode == 0, f"{name}: exit {p.returncode}\n{p.stdout}\n{p.stderr}"
    r = _parse_host(p.stdout)
    assert r["fmu0 instantiate"] == "ok" and r["fmu0 exitInitializationMode"] == "0", p.stdout
    assert all(r[f"fmu0 doStep[{i}]"] == "0" for i in range(RUNS[name]["nsteps"])), p.stdout
    assert float(r["fmu0 y"]) == pytest.approx(home_results[name], rel=ARM64_VS_X86_64_REL, abs=0.0), name
    assert r["fmu0 terminate"] == "0" and "done" in p.stdout
    assert "CPython 3.11" in p.stderr and f"from {ARM64_LIBPYTHON}" in p.stderr and "via HYDROARM_PYTHON" in p.stderr, p.stderr


def test_arm64_finds_debians_arm64_python_by_itself(qemu_aarch64, arm64_fmus, home_results, tmp_path):  # noqa: F811
    """No HYDROARM_PYTHON: the building interpreter and the python3 on PATH are x86-64 ones (their
    libpython cannot be loaded into an arm64 process), so the soname search finds the arm64 one."""
    p = _run_arm64(qemu_aarch64, arm64_fmus, "Trajectory", tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert float(_parse_host(p.stdout)["fmu0 y"]) == pytest.approx(home_results["Trajectory"], rel=ARM64_VS_X86_64_REL, abs=0.0)
    assert "aarch64-linux-gnu/libpython3.11.so.1.0" in p.stderr and "via libpython3.11.so.1.0" in p.stderr, p.stderr


def test_bad_input_on_arm64_is_fmi2error(qemu_aarch64, arm64_fmus, tmp_path):
    p = _run_arm64(qemu_aarch64, arm64_fmus, "HydraulicArm", tmp_path, u="nan", HYDROARM_PYTHON=ARM64_LIBPYTHON)
    assert p.returncode == 0, p.stdout + p.stderr
    r = _parse_host(p.stdout)
    assert r["fmu0 setReal_u"] == "3", p.stdout  # the NaN current is refused, the old value kept
    assert "status=3 category=logStatusError msg=input i_valve = nan rejected: must be finite" in p.stdout, p.stdout
    p = _run_arm64(qemu_aarch64, arm64_fmus, "HydraulicArm", tmp_path, k="nan", HYDROARM_PYTHON=ARM64_LIBPYTHON)
    assert p.returncode == 0, p.stdout + p.stderr
    r = _parse_host(p.stdout)
    assert r["fmu0 exitInitializationMode"] == "3" and r["fmu0 doStep[0]"] == "3", p.stdout
    assert "msg=doStep refused: M = nan: must be finite" in p.stdout, p.stdout
    assert r["fmu0 reset"] == "0" and r["fmu0 afterReset_doStep"] == "0"


def test_arm64_without_a_usable_python_is_fmi2error(qemu_aarch64, arm64_fmus, tmp_path):
    p = _run_arm64(qemu_aarch64, arm64_fmus, "HydraulicArm", tmp_path, HYDROARM_PYTHON="/nonexistent/libpython3.11.so.1.0")
    assert p.returncode == 4, f"exit {p.returncode} (4 = fmi2Instantiate returned NULL)\n{p.stdout}\n{p.stderr}"
    assert "fmu0 instantiate=NULL" in p.stdout
    assert ("status=3 category=logStatusError msg=fmi2Instantiate: no usable CPython 3.10..3.13 found; tried: "
            "HYDROARM_PYTHON=/nonexistent/libpython3.11.so.1.0: ") in p.stdout, p.stdout


@pytest.fixture(scope="module")
def arm64_fmi3_fmus(fmu_dir, tmp_path_factory):
    """name -> (unzipped FMI 3.0 FMU, model description, arm64 FMI 3.0 C host with its value references)."""
    from fmpy import read_model_description

    out = {}
    hosts = tmp_path_factory.mktemp("arm64_fmi3_hosts")
    for name, run in RUNS.items():
        d = _extract(fmu_dir / "fmi3" / f"{name}.fmu", tmp_path_factory.mktemp(f"arm64_fmi3_{name}"))
        md = read_model_description(str(d))
        assert md.fmiVersion == "3.0"
        vr = {v.name: v.valueReference for v in md.modelVariables}
        host = _compile_for("aarch64-linux", hosts / f"host3_{name}", DATA / "fmi3_host.c", f"-I{fmi3_header_dir()}",
                            f"-DHOST_VR_K={vr[run['k'][0]]}", f"-DHOST_VR_U={vr[run['u'][0]]}", f"-DHOST_VR_Y={vr[run['y']]}",
                            "-ldl", "-lm")
        out[name] = (d, md, host)
    return out


def _run_arm64_fmi3(qemu: list[str], arm64_fmi3_fmus, name: str, tmp: Path, u=None, **env: str) -> subprocess.CompletedProcess:
    d, md, host = arm64_fmi3_fmus[name]
    run = RUNS[name]
    so = d / "binaries" / FOLDERS3["aarch64-linux"] / f"{md.coSimulation.modelIdentifier}.so"
    args = [str(host), str(so), str(d / "resources"), md.guid, str(run["k"][1]), str(run["u"][1] if u is None else u),
            str(run["nsteps"]), str(run["dt"])]
    base = {"PATH": "/usr/bin:/bin", "HOME": str(tmp), "HYDROARM_PYTHON_VERBOSE": "1"}
    return subprocess.run(qemu + args, capture_output=True, text=True, env={**base, **env}, timeout=300)


@pytest.mark.parametrize("name", list(RUNS))
def test_each_fmi3_fmu_steps_on_arm64_as_fmi2_on_x86_64(name, qemu_aarch64, arm64_fmi3_fmus, home_results, tmp_path):  # noqa: F811
    """The FMI 3.0 build's aarch64-linux library through the FMI 3.0 API; the reference is the FMI
    2.0 build under fmpy here (tests/test_fmi3.py shows the two builds agree bit for bit)."""
    p = _run_arm64_fmi3(qemu_aarch64, arm64_fmi3_fmus, name, tmp_path, HYDROARM_PYTHON=ARM64_LIBPYTHON)
    assert p.returncode == 0, f"{name}: exit {p.returncode}\n{p.stdout}\n{p.stderr}"
    r = _parse_host(p.stdout)
    assert r["fmu0 loaded version"] == "3.0" and r["fmu0 instantiate"] == "ok", p.stdout
    assert r["fmu0 enterInitializationMode"] == "0" and r["fmu0 exitInitializationMode"] == "0", p.stdout
    assert all(r[f"fmu0 doStep[{i}]"] == "0" for i in range(RUNS[name]["nsteps"])), p.stdout
    assert r["fmu0 getFloat64_y"] == "0", p.stdout
    assert float(r["fmu0 y"]) == pytest.approx(home_results[name], rel=ARM64_VS_X86_64_REL, abs=0.0), name
    assert r["fmu0 terminate"] == "0" and "done" in p.stdout
    assert "CPython 3.11" in p.stderr and f"from {ARM64_LIBPYTHON}" in p.stderr, p.stderr


def test_bad_input_on_arm64_is_fmi3error(qemu_aarch64, arm64_fmi3_fmus, tmp_path):
    p = _run_arm64_fmi3(qemu_aarch64, arm64_fmi3_fmus, "HydraulicArm", tmp_path, u="nan", HYDROARM_PYTHON=ARM64_LIBPYTHON)
    assert p.returncode == 0, p.stdout + p.stderr
    r = _parse_host(p.stdout)
    assert r["fmu0 setFloat64_u"] == "3", p.stdout  # fmi3Error: the NaN current refused, the old value kept
    assert "status=3 category=logStatusError msg=input i_valve = nan rejected: must be finite" in p.stdout, p.stdout
    assert all(r[f"fmu0 doStep[{i}]"] == "0" for i in range(RUNS["HydraulicArm"]["nsteps"])), p.stdout


# --------------------------------------------------------------------------- Windows under wine
@pytest.fixture(scope="module")
def wine(tmp_path_factory) -> dict:
    """How to run a Windows program here: wine64 with its own prefix (made on first use)."""
    program = require_program("/usr/lib/wine/wine64", "wine64")
    prefix = tmp_path_factory.mktemp("wineprefix")
    env = {"PATH": "/usr/bin:/bin", "HOME": str(prefix), "WINEPREFIX": str(prefix), "WINEDEBUG": "-all"}
    exe = _compile_for("x86_64-windows", tmp_path_factory.mktemp("win_host") / "fmi2_win_check.exe",
                       DATA / "fmi2_win_check.c")
    return {"wine": program, "env": env, "check": exe}


def _windows_path(path: Path) -> str:
    return "Z:" + str(path).replace("/", "\\")  # wine maps Z: to the Unix root


def _run_wine(wine: dict, *args: str, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run([wine["wine"], *args], capture_output=True, text=True, env={**wine["env"], **env}, timeout=300)


def _check(wine: dict, dll: Path, unzipdir: Path, guid: str, **env: str) -> tuple[subprocess.CompletedProcess, dict]:
    p = _run_wine(wine, str(wine["check"]), _windows_path(dll), "file:///" + _windows_path(unzipdir / "resources").replace("\\", "/"),
                  guid, **env)
    return p, {k: v for k, v in (line.partition("=")[::2] for line in p.stdout.splitlines() if not line.startswith("LOG "))}


def _logs(p: subprocess.CompletedProcess) -> list[str]:
    return [line for line in p.stdout.splitlines() if line.startswith("LOG ")]


def _dll(arm_fmus, name: str) -> Path:
    d, md = arm_fmus[name]
    return d / "binaries" / FOLDERS["x86_64-windows"] / f"{md.coSimulation.modelIdentifier}.dll"


NO_PYTHON_LOG = ("LOG status=3 category=logStatusError msg=fmi2Instantiate: no usable CPython 3.10..3.13 found; "
                 "tried: HYDROARM_PYTHON: not set; registry (PEP 514): no Software\\Python\\PythonCore\\3.10..3.13\\"
                 "InstallPath in HKEY_CURRENT_USER or HKEY_LOCAL_MACHINE; python.exe on PATH: not found. Install one "
                 "(python.org's installer registers it), or set HYDROARM_PYTHON to a python.exe or python3X.dll "
                 "(docs/interop.md)")


@pytest.mark.parametrize("name", list(RUNS))
def test_win64_binary_loads_exports_everything_and_fails_cleanly_without_python(name, wine, arm_fmus):
    d, md = arm_fmus[name]
    p, r = _check(wine, _dll(arm_fmus, name), d, md.guid)
    assert p.returncode == 4, f"exit {p.returncode} (4 = fmi2Instantiate returned NULL)\n{p.stdout}\n{p.stderr}"
    assert r["load"] == "ok" and r["exports"] == "34/34" and "missing" not in r, p.stdout
    assert r["version"] == "2.0" and r["types_platform"] == "default"
    assert r["instantiate"] == "NULL" and p.stdout.rstrip().endswith("done"), p.stdout
    assert _logs(p) == [NO_PYTHON_LOG], p.stdout


def _fmi3_functions() -> list[str]:
    """Every function the FMI 3.0 standard's fmi3Functions.h declares (as fmpy ships it)."""
    names = re.findall(r"FMI3_Export\s+fmi3\w+TYPE\s+(fmi3\w+)\s*;", (fmi3_header_dir() / "fmi3Functions.h").read_text())
    assert "fmi3InstantiateCoSimulation" in names and "fmi3DoStep" in names, names
    return names


@pytest.fixture(scope="module")
def fmi3_win_check(wine, tmp_path_factory) -> Path:
    return _compile_for("x86_64-windows", tmp_path_factory.mktemp("win_host3") / "fmi3_win_check.exe",
                        DATA / "fmi3_win_check.c", f"-I{fmi3_header_dir()}")


@pytest.mark.parametrize("name", list(RUNS))
def test_fmi3_win64_binary_loads_exports_everything_and_fails_cleanly_without_python(name, wine, fmi3_win_check, fmu_dir,
                                                                                     tmp_path):
    from fmpy import read_model_description

    d = _extract(fmu_dir / "fmi3" / f"{name}.fmu", tmp_path)
    md = read_model_description(str(d))
    dll = d / "binaries" / FOLDERS3["x86_64-windows"] / f"{md.coSimulation.modelIdentifier}.dll"
    functions = _fmi3_functions()
    p = _run_wine(wine, str(fmi3_win_check), _windows_path(dll), _windows_path(d / "resources") + "\\", md.guid, *functions)
    r = {k: v for k, v in (line.partition("=")[::2] for line in p.stdout.splitlines() if not line.startswith("LOG "))}
    assert p.returncode == 4, f"exit {p.returncode} (4 = fmi3InstantiateCoSimulation returned NULL)\n{p.stdout}\n{p.stderr}"
    assert r["load"] == "ok" and r["exports"] == f"{len(functions)}/{len(functions)}" and "missing" not in r, p.stdout
    assert len(functions) == 75  # FMI 3.0's API as fmpy 0.3.x ships it: every one exported
    assert r["version"] == "3.0"
    assert r["instantiate"] == "NULL" and p.stdout.rstrip().endswith("done"), p.stdout
    assert _logs(p) == [NO_PYTHON_LOG.replace("msg=fmi2Instantiate:", "msg=fmi3InstantiateCoSimulation:")], p.stdout


def test_pythonfmus_win64_binary_does_not_load_without_python(wine, arm_fmus, tmp_path):
    """Why we ship our own: pythonfmu 0.7.0's DLL imports python3.dll, so without a CPython on the
    machine the host cannot even load it (error 126), and nothing is logged."""
    import pythonfmu

    plain = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "win64" / "pythonfmu-export.dll"
    d, md = arm_fmus["Trajectory"]
    p, r = _check(wine, plain, d, md.guid)
    assert p.returncode == 3 and r["load"].startswith("failed error=126"), p.stdout
    assert _logs(p) == []


@pytest.fixture(scope="module")
def fake_pythons(wine, tmp_path_factory) -> dict:
    """Installations with a stand-in python311.dll: 'old' answers 3.9, 'bare' 3.11 with no
    standard library, 'stdlib' 3.11 with Lib/os.py and Lib/encodings but no interpreter inside."""
    root = tmp_path_factory.mktemp("fake_pythons")
    out = {}
    for kind, version in (("old", "3.9.18 (fake)"), ("bare", "3.11.9 (fake)"), ("stdlib", "3.11.9 (fake)")):
        home = root / kind
        home.mkdir()
        _compile_for("x86_64-windows", home / "python311.dll", DATA / "fake_python.c", "-shared",
                     f'-DFAKE_VERSION="{version}"')
        for byproduct in list(home.glob("*.pdb")) + list(home.glob("*.lib")):
            byproduct.unlink()
        shutil.copy(wine["check"], home / "python.exe")  # any program: only its folder is used
        if kind == "stdlib":
            (home / "Lib" / "encodings").mkdir(parents=True)
            (home / "Lib" / "os.py").write_text("")
            (home / "Lib" / "encodings" / "__init__.py").write_text("")
            shutil.copy(home / "python311.dll", home / "python3.dll")  # stands for the stable-ABI forwarder
        out[kind] = home
    return out


def _instantiate_log(wine, arm_fmus, **env) -> str:
    d, md = arm_fmus["PIDController"]
    p, r = _check(wine, _dll(arm_fmus, "PIDController"), d, md.guid, **env)
    assert p.returncode == 4 and r["instantiate"] == "NULL", p.stdout + p.stderr
    (log,) = _logs(p)
    assert log.startswith("LOG status=3 category=logStatusError msg=fmi2Instantiate: no usable CPython 3.10..3.13 found; tried: ")
    return log


def test_win64_python_on_path_too_old_is_refused(wine, arm_fmus, fake_pythons):
    home = _windows_path(fake_pythons["old"])
    log = _instantiate_log(wine, arm_fmus, WINEPATH=home)
    assert f"python.exe on PATH ({home}\\python.exe): {home}\\python311.dll: Python 3.9 is outside the supported 3.10..3.13" in log, log


def test_win64_registry_pep514_install_path_is_followed(wine, arm_fmus, fake_pythons):
    home = _windows_path(fake_pythons["bare"])
    key = "HKCU\\Software\\Python\\PythonCore\\3.11\\InstallPath"
    added = _run_wine(wine, "reg", "add", key, "/ve", "/d", home + "\\", "/f")
    assert added.returncode == 0, added.stdout + added.stderr
    try:
        log = _instantiate_log(wine, arm_fmus)
    finally:
        _run_wine(wine, "reg", "delete", "HKCU\\Software\\Python", "/f")
    assert (f"registry HKEY_CURRENT_USER\\Software\\Python\\PythonCore\\3.11\\InstallPath ({home}): {home}\\python311.dll: "
            f"no standard library under {home} (Lib\\os.py, Lib\\encodings)") in log, log


def test_win64_hydroarm_python_naming_python3_dll_takes_the_full_dll_beside_it(wine, arm_fmus, fake_pythons):
    home = _windows_path(fake_pythons["stdlib"])
    log = _instantiate_log(wine, arm_fmus, HYDROARM_PYTHON=home + "\\python3.dll", WINEPATH=_windows_path(fake_pythons["old"]))
    assert (f"HYDROARM_PYTHON={home}\\python3.dll: not a CPython runtime (Py_InitializeEx/PyEval_SaveThread/"
            "PyGILState_Ensure missing) (when HYDROARM_PYTHON is set nothing else is tried)") in log, log
    assert "PATH" not in log.split("tried: ")[1].split(". Install")[0], log  # nothing else was tried


# --------------------------------------------------------------------------- without ziglang
def test_without_a_cross_compiler_the_other_platforms_keep_what_they_had_with_a_warning(tmp_path, monkeypatch):
    """This machine's layer is installed; aarch64-linux and win64 cannot be compiled (no ziglang):
    each gets a warning, win64 keeps pythonfmu's library, aarch64-linux has none."""
    import fmu_build.native_shim as ns
    from test_native_shim import MODEL_ID, _build_probe

    native = ns.native_target()
    if ns.find_c_compiler(native) is None:
        pytest.skip("no C compiler for this machine's layer")
    real_find = ns.find_c_compiler
    monkeypatch.setattr(ns, "find_c_compiler", lambda target=None: real_find(target) if target in (None, native) else None)
    fmu = _build_probe(tmp_path)
    with pytest.warns(RuntimeWarning) as warned:
        assert ns.install_native_shim(fmu, MODEL_ID) is True
    messages = sorted(str(w.message) for w in warned)
    assert len(messages) == 2, messages
    assert messages[0].startswith("ShimProbe.fmu: no native layer for aarch64-linux (no C compiler found for aarch64-linux")
    assert messages[0].endswith(f"binaries/aarch64-linux/{MODEL_ID}.so has none"), messages[0]
    assert messages[1].startswith("ShimProbe.fmu: no native layer for x86_64-windows (no C compiler found for x86_64-windows")
    assert messages[1].endswith(f"binaries/win64/{MODEL_ID}.dll keeps pythonfmu's library there"), messages[1]
    with zipfile.ZipFile(fmu) as z:
        assert sorted(n for n in z.namelist() if n.startswith("binaries/")) == [
            f"binaries/linux64/{MODEL_ID}.so", f"binaries/win64/{MODEL_ID}.dll"]
        assert LAYER_MARKER in z.read(f"binaries/linux64/{MODEL_ID}.so")
        assert LAYER_MARKER not in z.read(f"binaries/win64/{MODEL_ID}.dll")  # pythonfmu's, unchanged


def test_fmi3_build_without_a_cross_compiler_has_this_machines_layer_only_with_a_warning(tmp_path, monkeypatch):
    """The FMI 3.0 build has no pythonfmu library to fall back on: without ziglang its FMU carries
    binaries/x86_64-linux only, and each missing platform is a warning naming its folder."""
    import fmu_build.native_shim as ns
    from fmu_build.fmi3_build import build_fmi3_fmu
    from test_native_shim import MODEL_ID, _build_probe

    native = ns.native_target()
    if ns.find_c_compiler(native) is None:
        pytest.skip("no C compiler for this machine's layer")
    real_find = ns.find_c_compiler
    monkeypatch.setattr(ns, "find_c_compiler", lambda target=None: real_find(target) if target in (None, native) else None)
    fmi2 = _build_probe(tmp_path / "fmi2")
    with pytest.warns(RuntimeWarning) as warned:
        fmu = build_fmi3_fmu(fmi2, tmp_path / "fmi3")
    messages = sorted(str(w.message) for w in warned)
    assert len(messages) == 2, messages
    assert messages[0].startswith("ShimProbe.fmu: no native layer for aarch64-linux (no C compiler found for aarch64-linux")
    assert messages[0].endswith(f"binaries/aarch64-linux/{MODEL_ID}.so has none"), messages[0]
    assert messages[1].startswith("ShimProbe.fmu: no native layer for x86_64-windows (no C compiler found for x86_64-windows")
    assert messages[1].endswith(f"binaries/x86_64-windows/{MODEL_ID}.dll has none"), messages[1]
    with zipfile.ZipFile(fmu) as z:
        assert sorted(n for n in z.namelist() if n.startswith("binaries/")) == [f"binaries/x86_64-linux/{MODEL_ID}.so"]
        assert LAYER_MARKERS["3.0"] in z.read(f"binaries/x86_64-linux/{MODEL_ID}.so")


# --------------------------------------------------------------------------- the orchestrator's choice
def test_the_orchestrator_loads_the_tuple_folder_on_a_non_x86_machine(fmu_dir, tmp_path, monkeypatch):
    """On ARM64, fmpy 0.3.32 would load binaries/linux64 (x86-64); the orchestrator extracts and
    loads binaries/aarch64-linux there. This machine is x86-64: its choice is fmpy's (no path), and
    an ARM64 machine's folders (what BINARY_FOLDERS is with platform_tuple aarch64-linux) are set by hand."""
    from fmpy import extract

    import orchestrator.core.system as system

    assert system.BINARY_FOLDERS == ("linux64",)
    assert system.library_path(str(tmp_path), "HydraulicArm") is None
    monkeypatch.setattr(system, "BINARY_FOLDERS", ("aarch64-linux", "linux64"))
    unzip_dir = extract(str(fmu_dir / "HydraulicArm.fmu"), unzipdir=str(tmp_path / "x"), include=system._needed_to_run)
    binaries = sorted(p.relative_to(unzip_dir).as_posix() for p in Path(unzip_dir, "binaries").rglob("*") if p.is_file())
    assert binaries == ["binaries/aarch64-linux/HydraulicArm.so", "binaries/linux64/HydraulicArm.so"]
    assert system.library_path(unzip_dir, "HydraulicArm") == str(Path(unzip_dir) / "binaries/aarch64-linux/HydraulicArm.so")
    # another tool's FMU with only linux64 (what fmpy and OpenModelica use on ARM64): fmpy's choice
    (Path(unzip_dir) / "binaries/aarch64-linux/HydraulicArm.so").unlink()
    assert system.library_path(unzip_dir, "HydraulicArm") is None
