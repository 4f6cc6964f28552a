"""Tests for fmu_build/native_shim.py and the native FMI 2.0 shim it installs.

The probe FMU (tests/data/shim_probe_slave.py) integrates y' = k*u and reports
validation failures by logging with Fmi2Status.error + returning False / normally.
The shim must make such FMUs loadable by C/C++ hosts (dlopen RTLD_LOCAL, no
LD_PRELOAD) and turn those logged errors into fmi2Error (3) return codes.
"""
from __future__ import annotations

import ctypes
import math
import os
import shutil
import stat
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data"
sys.path.insert(0, str(REPO))

from fmu_build.native_shim import (  # noqa: E402
    INNER_SUFFIX,
    c_compiler_env,
    find_c_compiler,
    find_libpython,
    install_native_shim,
)
from system_packages import require_library  # noqa: E402

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the native shim is Linux-only")

MODEL_ID = "ShimProbe"
VR_U, VR_Y, VR_K = 0, 1, 2
CLEAN_ENV_BASE = {"PATH": "/usr/bin:/bin"}


# --------------------------------------------------------------------------- helpers
def _cc() -> list[str] | None:
    """The compiler the build uses: a system one, else the ziglang package's."""
    return find_c_compiler()


def _compile(cc: list[str], *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(cc + list(args), capture_output=True, text=True, env=c_compiler_env(cc), timeout=300)


def _build_probe(dest: Path, script: Path = DATA / "shim_probe_slave.py", **build_kw) -> Path:
    from pythonfmu.builder import FmuBuilder

    dest.mkdir(parents=True, exist_ok=True)
    return Path(FmuBuilder.build_FMU(script, dest=dest, **build_kw))


def _extract(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return dest


def _guid(unzipdir: Path) -> str:
    from fmpy import read_model_description

    return read_model_description(str(unzipdir)).guid


def _parse_host(stdout: str) -> dict[str, str]:
    """key=value lines of fmi2_host; the first occurrence wins (re-init after reset repeats keys)."""
    out: dict[str, str] = {}
    for line in stdout.splitlines():
        if line.startswith("LOG ") or "=" not in line:
            continue
        key, _, val = line.partition("=")
        out.setdefault(key.strip(), val.strip())
    return out


def _clean_env(tmp: Path) -> dict[str, str]:
    env = dict(CLEAN_ENV_BASE)
    env["HOME"] = str(tmp)
    return env


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def shim_fmu(tmp_path_factory) -> Path:
    if _cc() is None:
        pytest.skip("no C compiler (cc / $CC / the ziglang package) available to build the native shim")
    d = tmp_path_factory.mktemp("probe")
    fmu = _build_probe(d)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert install_native_shim(fmu, MODEL_ID) is True
    return fmu


@pytest.fixture(scope="module")
def shim_dir(shim_fmu, tmp_path_factory) -> Path:
    return _extract(shim_fmu, tmp_path_factory.mktemp("probe_x"))


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    cc = _cc()
    if cc is None:
        pytest.skip("no C compiler (cc / $CC / the ziglang package) available to build tests/data/fmi2_host.c")
    exe = tmp_path_factory.mktemp("host") / "fmi2_host"
    build = _compile(cc, "-O1", "-Wall", "-Wextra", "-o", str(exe), str(DATA / "fmi2_host.c"), "-ldl", "-lm")
    assert build.returncode == 0, build.stderr
    return exe


def _run_host(c_host: Path, specs: list[tuple], tmp: Path, **extra_env: str) -> subprocess.CompletedProcess:
    args = [str(c_host)]
    for so, resdir, guid, k, u, nsteps, dt in specs:
        args += [str(so), str(resdir), guid, str(k), str(u), str(nsteps), str(dt)]
    return subprocess.run(args, capture_output=True, text=True, env={**_clean_env(tmp), **extra_env}, timeout=60)


# --------------------------------------------------------------------------- packaging
def test_find_libpython():
    lib = find_libpython()
    assert lib.is_file() and lib.name.startswith("libpython")


def test_fmu_layout(shim_fmu):
    names = zipfile.ZipFile(shim_fmu).namelist()
    assert f"binaries/linux64/{MODEL_ID}.so" in names
    assert f"binaries/linux64/{MODEL_ID}{INNER_SUFFIX}" in names
    # installing twice is a no-op
    assert install_native_shim(shim_fmu, MODEL_ID) is True
    assert sorted(zipfile.ZipFile(shim_fmu).namelist()) == sorted(names)


def test_fallback_without_compiler(tmp_path, monkeypatch):
    fmu = _build_probe(tmp_path)
    before = fmu.read_bytes()
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.warns(RuntimeWarning, match="keeps pythonfmu's plain binary.*LD_PRELOAD"):
        assert install_native_shim(fmu, MODEL_ID) is False
    assert fmu.read_bytes() == before
    assert f"binaries/linux64/{MODEL_ID}{INNER_SUFFIX}" not in zipfile.ZipFile(fmu).namelist()


# --------------------------------------------------------------------------- C host
def test_c_host_plain_pythonfmu_binary_fails(c_host, tmp_path):
    """Sanity check of the premise: without the shim a RTLD_LOCAL C host cannot load the FMU."""
    d = _extract(_build_probe(tmp_path / "b"), tmp_path / "x")
    p = _run_host(c_host, [(d / "binaries/linux64" / f"{MODEL_ID}.so", d / "resources", _guid(d), 1, 1, 1, 0.1)], tmp_path)
    assert p.returncode == 3, p.stdout + p.stderr
    assert "undefined symbol" in p.stdout


def test_c_host_runs_shimmed_fmu(c_host, shim_dir, tmp_path):
    so = shim_dir / "binaries/linux64" / f"{MODEL_ID}.so"
    p = _run_host(c_host, [(so, shim_dir / "resources", _guid(shim_dir), 2.0, 0.5, 10, 0.1)], tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    r = _parse_host(p.stdout)
    assert r["fmu0 instantiate"] == "ok"
    for key in ("setupExperiment", "enterInitializationMode", "setReal_k", "setReal_u", "exitInitializationMode"):
        assert r[f"fmu0 {key}"] == "0", key
    assert all(r[f"fmu0 doStep[{i}]"] == "0" for i in range(10))
    assert float(r["fmu0 y"]) == pytest.approx(2.0 * 0.5 * 1.0, rel=1e-12)
    assert r["fmu0 terminate"] == "0"
    assert "fmu0 freed" in p.stdout and "done" in p.stdout


def test_c_host_nan_input_gives_fmi2error_and_reset_works(c_host, shim_dir, tmp_path):
    so = shim_dir / "binaries/linux64" / f"{MODEL_ID}.so"
    p = _run_host(c_host, [(so, shim_dir / "resources", _guid(shim_dir), "nan", "nan", 3, 0.1)], tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    r = _parse_host(p.stdout)
    # setter validation: logged error + kept old value -> fmi2Error, not Fatal
    assert r["fmu0 setReal_k"] == "3"
    assert "k=NaN rejected (keeping %s=%d style text literal), k stays 1.0" in p.stdout  # '%' text passed literally
    assert r["fmu0 exitInitializationMode"] == "0"
    # do_step validation: pythonfmu says Discard (2), the shim maps it to Error (3)
    assert r["fmu0 doStep[0]"] == "3"
    assert "fmu0 doStep[1]" not in r
    assert "status=3 category=logStatusError msg=invalid input u=nan at t=0.0 (100% rejected)" in p.stdout
    # FMI 2.0: fmi2Reset is allowed after fmi2Error; the instance must stay usable
    assert r["fmu0 reset"] == "0"
    assert r["fmu0 afterReset_doStep"] == "0"
    assert r["fmu0 terminate"] == "0"
    assert "done" in p.stdout


def test_c_host_without_the_building_interpreter_uses_python3_on_path(c_host, tmp_path, monkeypatch):
    """The building interpreter's libpython is gone: the shim asks the python3 on PATH instead."""
    import fmu_build.native_shim as ns

    if shutil.which("python3", path=CLEAN_ENV_BASE["PATH"]) is None:
        pytest.skip(f"no python3 on {CLEAN_ENV_BASE['PATH']} (Debian package python3)")
    monkeypatch.setattr(ns, "find_libpython", lambda: Path("/nonexistent/hydroarm/libpython3.11.so.1.0"))
    fmu = _build_probe(tmp_path / "b")
    assert ns.install_native_shim(fmu, MODEL_ID) is True
    d = _extract(fmu, tmp_path / "x")
    so = d / "binaries/linux64" / f"{MODEL_ID}.so"
    p = _run_host(c_host, [(so, d / "resources", _guid(d), 2.0, 0.5, 10, 0.1)], tmp_path, HYDROARM_PYTHON_VERBOSE="1")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "via python3 on PATH, initialised by this FMU" in p.stderr, p.stderr
    assert float(_parse_host(p.stdout)["fmu0 y"]) == pytest.approx(1.0, rel=1e-12)


def test_c_host_unusable_python_is_reported_not_a_crash(c_host, shim_dir, tmp_path):
    so = shim_dir / "binaries/linux64" / f"{MODEL_ID}.so"
    p = _run_host(c_host, [(so, shim_dir / "resources", _guid(shim_dir), 1, 1, 1, 0.1)], tmp_path,
                  HYDROARM_PYTHON="/nonexistent/hydroarm/python3")
    assert p.returncode == 4, p.stdout + p.stderr  # fmi2Instantiate returned NULL, no crash
    assert "fmu0 instantiate=NULL" in p.stdout
    assert ("status=3 category=logStatusError msg=fmi2_python_shim: no usable CPython 3.10..3.13 found; tried: "
            "HYDROARM_PYTHON=/nonexistent/hydroarm/python3: no such executable") in p.stdout, p.stdout


def test_c_host_two_different_shimmed_fmus_in_one_process(c_host, shim_dir, tmp_path):
    """Two FMUs (each with its own shim + pythonfmu copy) share one interpreter."""
    script = tmp_path / "shim_probe_two.py"
    script.write_text((DATA / "shim_probe_slave.py").read_text().replace("class ShimProbe(", "class ShimProbeTwo("))
    fmu2 = _build_probe(tmp_path / "b2", script=script)
    assert install_native_shim(fmu2, "ShimProbeTwo") is True
    d2 = _extract(fmu2, tmp_path / "x2")
    specs = [
        (shim_dir / "binaries/linux64" / f"{MODEL_ID}.so", shim_dir / "resources", _guid(shim_dir), 2.0, 0.5, 10, 0.1),
        (d2 / "binaries/linux64/ShimProbeTwo.so", d2 / "resources", _guid(d2), 3.0, 2e6, 4, 0.1),
    ]
    p = _run_host(c_host, specs, tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    r = _parse_host(p.stdout)
    assert r["fmu0 instantiate"] == r["fmu1 instantiate"] == "ok"
    assert float(r["fmu0 y"]) == pytest.approx(1.0, rel=1e-12)
    assert r["fmu1 doStep[0]"] == "3"
    assert "LOG fmu1 instance=probe1 status=3" in p.stdout
    assert "LOG fmu0" not in p.stdout  # errors are attributed to the right instance / environment
    assert r["fmu1 reset"] == "0" and r["fmu1 afterReset_doStep"] == "0"


# --------------------------------------------------------------------------- fmpy (Python host)
def _fmpy_slave(unzipdir: Path, name: str):
    from fmpy.fmi2 import (
        FMU2Slave,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    from fmpy import calloc, free
    from fmpy.logging import addLoggerProxy

    messages: list[tuple[int, str]] = []

    def logger(env, instance, status, category, message):
        messages.append((status, message.decode("utf-8", "replace")))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(ctypes.byref(cb))  # formats the variadic message in C
    fmu = FMU2Slave(guid=_guid(unzipdir), unzipDirectory=str(unzipdir), modelIdentifier=MODEL_ID, instanceName=name)
    fmu.instantiate(callbacks=cb)
    return fmu, messages


def test_fmpy_in_process(shim_dir):
    fmu, messages = _fmpy_slave(shim_dir, "fmpy_ok")
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([VR_K], [2.0])
        fmu.setReal([VR_U], [0.5])
        fmu.exitInitializationMode()
        t = 0.0
        for _ in range(10):
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=0.1)
            t += 0.1
        assert fmu.getReal([VR_Y])[0] == pytest.approx(1.0, rel=1e-12)
        fmu.terminate()
    finally:
        fmu.freeInstance()
    assert not [m for m in messages if m[0] >= 3]


def test_fmpy_error_is_status_3_not_fatal(shim_dir):
    from fmpy.fmi1 import FMICallException

    fmu, messages = _fmpy_slave(shim_dir, "fmpy_err")
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        with pytest.raises(FMICallException) as exc:
            fmu.setReal([VR_K], [math.nan])
        assert exc.value.status == 3
        assert fmu.getReal([VR_K])[0] == 1.0  # old value kept
        fmu.setReal([VR_U], [math.nan])
        fmu.exitInitializationMode()
        with pytest.raises(FMICallException) as exc:
            fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
        assert exc.value.status == 3, str(exc.value)
        assert any(s == 3 and "invalid input u=nan" in m for s, m in messages), messages
        # still usable after the error
        fmu.reset()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([VR_U], [1.0])
        fmu.exitInitializationMode()
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
        assert math.isfinite(fmu.getReal([VR_Y])[0])
        fmu.terminate()
    finally:
        fmu.freeInstance()


# --------------------------------------------------------------------------- ecos (C++ host)
def _ecos_exe(tmp: Path) -> Path | None:
    """ecospy ships the `ecos` CLI as package data, without the executable bit."""
    found = shutil.which("ecos")
    candidates = [Path(found)] if found else []
    try:
        import ecospy

        candidates.append(Path(ecospy.__file__).parent / "binaries" / "ecos")
    except ImportError:
        pass
    for cand in candidates:
        if not cand.is_file():
            continue
        if os.access(cand, os.X_OK):
            return cand
        exe = tmp / "ecos"
        shutil.copy2(cand, exe)
        exe.chmod(exe.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
        return exe
    return None


@pytest.fixture(scope="module")
def ecos(tmp_path_factory) -> Path:
    require_library("libtbb.so.12", "libtbb12")  # before importing ecospy, which loads it
    exe = _ecos_exe(tmp_path_factory.mktemp("ecos"))
    if exe is None:
        pytest.skip("ecos executable not available (pip install ecospy; needs libtbb12)")
    probe = subprocess.run([str(exe), "--version"], capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip(f"ecos executable not runnable (missing libtbb12?): {probe.stderr.strip()[:300]}")
    return exe


def _run_ecos(ecos: Path, fmu: Path, tmp: Path) -> subprocess.CompletedProcess:
    cmd = [str(ecos), "simulate", "--path", str(fmu), "--stepSize", "0.1", "--stopTime", "1",
           "--noParallel", "-l", "debug"]
    return subprocess.run(cmd, capture_output=True, text=True, env=_clean_env(tmp), cwd=tmp, timeout=120)


def test_ecos_runs_shimmed_fmu(ecos, shim_fmu, tmp_path):
    fmu = tmp_path / "ShimProbe.fmu"
    shutil.copy2(shim_fmu, fmu)
    p = _run_ecos(ecos, fmu, tmp_path)
    # a failed instantiation makes ecos segfault (returncode -11)
    assert p.returncode == 0, f"ecos exited {p.returncode}\n{p.stdout}\n{p.stderr}"
    csv = fmu.with_suffix(".csv")
    assert csv.is_file(), p.stdout
    header, *rows = [line.split(",") for line in csv.read_text().strip().splitlines()]
    header = [h.strip() for h in header]
    y = float(rows[-1][header.index("instance::y[REAL]")])
    assert float(rows[-1][header.index("time")]) == pytest.approx(1.0)
    assert y == pytest.approx(1.0, rel=1e-6)  # u_start=1, k=1, t=1


def test_ecos_sees_fmi2error(ecos, tmp_path):
    from pythonfmu.builder import FmuBuilder

    # u starts above the probe's 1e6 limit -> first doStep logs an error
    fmu = Path(FmuBuilder.build_FMU(DATA / "shim_probe_slave.py", dest=tmp_path / "ShimProbe.fmu", newargs={"u_start": 2e6}))
    assert install_native_shim(fmu, MODEL_ID) is True
    p = _run_ecos(ecos, fmu, tmp_path)
    out = p.stdout + p.stderr
    assert p.returncode >= 0, f"ecos crashed with signal {-p.returncode}\n{out}"
    assert "fmi2Error invalid input u=2000000.0" in out, out


# --------------------------------------------------------------------------- the real plant FMU
def test_c_host_steps_the_real_hydraulic_arm(fmu_dir, tmp_path):
    """HydraulicArm.fmu as built by `hydroarm build`, in a C host without LD_PRELOAD: set M
    (k) and a constant valve current i_valve (u), step 0.2 s, read theta (y); compare with fmpy."""
    from fmpy import read_model_description, simulate_fmu

    cc = _cc()
    if cc is None:
        pytest.skip("no C compiler (cc / $CC / the ziglang package) available to build tests/data/fmi2_host.c")
    fmu = fmu_dir / "HydraulicArm.fmu"
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    exe = tmp_path / "arm_host"
    build = _compile(cc, "-O1", "-Wall", f"-DHOST_VR_U={vr['i_valve']}", f"-DHOST_VR_Y={vr['theta']}",
                     f"-DHOST_VR_K={vr['M']}", "-o", str(exe), str(DATA / "fmi2_host.c"), "-ldl", "-lm")
    assert build.returncode == 0, build.stderr
    unzipdir = _extract(fmu, tmp_path / "arm")
    so = unzipdir / "binaries/linux64" / f"{md.coSimulation.modelIdentifier}.so"
    p = _run_host(exe, [(so, unzipdir / "resources", md.guid, 30.0, 5.0, 40, 0.005)], tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    r = _parse_host(p.stdout)
    assert r["fmu0 instantiate"] == "ok" and r["fmu0 exitInitializationMode"] == "0"
    assert all(r[f"fmu0 doStep[{i}]"] == "0" for i in range(40))
    reference = simulate_fmu(str(fmu), stop_time=0.2, step_size=0.005, output_interval=0.005,
                             start_values={"M": 30.0, "i_valve": 5.0}, output=["theta"])
    assert float(r["fmu0 y"]) == pytest.approx(reference["theta"][-1], abs=1e-12)
    assert r["fmu0 terminate"] == "0" and "done" in p.stdout
