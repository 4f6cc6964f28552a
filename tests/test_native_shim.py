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
    LAYER_MARKER,
    c_compiler_env,
    find_c_compiler,
    find_libpython,
    install_native_shim,
)
from system_packages import require_library, require_program  # noqa: E402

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
    assert LAYER_MARKER in zipfile.ZipFile(shim_fmu).read(f"binaries/linux64/{MODEL_ID}.so")
    # pythonfmu's libraries are replaced, not shipped next to ours: one binary per platform, each ours
    assert sorted(n for n in names if n.startswith("binaries/")) == sorted(
        [f"binaries/linux64/{MODEL_ID}.so", f"binaries/aarch64-linux/{MODEL_ID}.so", f"binaries/win64/{MODEL_ID}.dll"])
    for binary in (f"binaries/aarch64-linux/{MODEL_ID}.so", f"binaries/win64/{MODEL_ID}.dll"):
        assert LAYER_MARKER in zipfile.ZipFile(shim_fmu).read(binary), binary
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
    assert LAYER_MARKER not in zipfile.ZipFile(fmu).read(f"binaries/linux64/{MODEL_ID}.so")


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
    assert ("status=3 category=logStatusError msg=fmi2Instantiate: no usable CPython 3.10..3.13 found; tried: "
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


# --------------------------------------------------------------------------- every status path
# tests/data/layer_probe_slave.py: plain pythonfmu methods, so the layer's compatibility rules.
PROBE_ID = "LayerProbe"
VR_X, VR_MODE = 0, 1
OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4


@pytest.fixture(scope="module")
def probe_dir(tmp_path_factory) -> Path:
    if _cc() is None:
        pytest.skip("no C compiler (cc / $CC / the ziglang package) available to build the native layer")
    fmu = _build_probe(tmp_path_factory.mktemp("layer_probe"), DATA / "layer_probe_slave.py")
    assert install_native_shim(fmu, PROBE_ID) is True
    return _extract(fmu, tmp_path_factory.mktemp("layer_probe_x"))


class RawSlave:
    """An instance of an FMU's binary called through ctypes with the statuses returned, not raised,
    and every logged message kept as (status, category, text)."""

    def __init__(self, unzipdir: Path, model_id: str, name: str, logging_on: bool = False):
        from fmpy import calloc, free
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        from fmpy.logging import addLoggerProxy

        self.messages: list[tuple[int, str, str]] = []

        def logger(env, instance, status, category, message):
            self.messages.append((status, category.decode(), message.decode("utf-8", "replace")))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(cb))
        self._callbacks = cb
        self.fmu = FMU2Slave(guid=_guid(unzipdir), unzipDirectory=str(unzipdir), modelIdentifier=model_id, instanceName=name)
        self.fmu.instantiate(callbacks=cb, loggingOn=logging_on)
        self.c = ctypes.c_void_p(self.fmu.component)

    def __call__(self, function: str, *args) -> int:
        f = self.fmu.dll[function]  # unprototyped: the arguments are ctypes objects
        f.restype = ctypes.c_int
        return f(self.c, *args)

    def start(self):
        assert self("fmi2SetupExperiment", 0, ctypes.c_double(0.0), ctypes.c_double(0.0), 0, ctypes.c_double(0.0)) == OK
        assert self("fmi2EnterInitializationMode") == OK
        assert self("fmi2ExitInitializationMode") == OK

    def step(self, t: float, h: float = 0.1) -> int:
        return self("fmi2DoStep", ctypes.c_double(t), ctypes.c_double(h), 1)

    def set_mode(self, mode: int) -> int:
        return self("fmi2SetInteger", (ctypes.c_uint * 1)(VR_MODE), ctypes.c_size_t(1), (ctypes.c_int * 1)(mode))

    def get_x(self):
        value = (ctypes.c_double * 1)()
        status = self("fmi2GetReal", (ctypes.c_uint * 1)(VR_X), ctypes.c_size_t(1), value)
        return status, value[0]

    def set_debug_logging(self, on: bool, *categories: str) -> int:
        array = (ctypes.c_char_p * max(1, len(categories)))(*[c.encode() for c in categories])
        return self("fmi2SetDebugLogging", int(on), ctypes.c_size_t(len(categories)), array)

    def take_messages(self):
        out, self.messages[:] = list(self.messages), []
        return out

    def free(self):
        self.fmu.freeInstance()


@pytest.fixture
def probe(probe_dir, request):
    slave = RawSlave(probe_dir, PROBE_ID, request.node.name[:40])
    slave.start()
    yield slave
    slave.free()


def test_ok_step_and_last_successful_time(probe):
    assert probe.step(0.0) == OK and probe.step(0.1) == OK
    assert probe.get_x() == (OK, pytest.approx(0.2))
    status, t = ctypes.c_int(-1), ctypes.c_double()
    assert probe("fmi2GetStatus", 0, ctypes.byref(status)) == OK and status.value == OK  # fmi2DoStepStatus
    assert probe("fmi2GetRealStatus", 2, ctypes.byref(t)) == OK and t.value == pytest.approx(0.2)  # fmi2LastSuccessfulTime
    terminated = ctypes.c_int(-1)
    assert probe("fmi2GetBooleanStatus", 3, ctypes.byref(terminated)) == OK and terminated.value == 0


def test_logging_categories(probe):
    """loggingOn=False: errors only; then all, one category, logAll, an unknown one, off."""
    probe.step(0.0)
    assert probe.take_messages() == []  # info and warning filtered, no error
    assert probe.set_debug_logging(True) == OK
    probe.step(0.1)
    assert [(s, c) for s, c, _ in probe.take_messages()] == [(OK, "logAll"), (WARNING, "logStatusWarning")]
    assert probe.set_debug_logging(True, "logStatusWarning") == OK
    probe.step(0.2)
    assert [(s, c) for s, c, _ in probe.take_messages()] == [(WARNING, "logStatusWarning")]
    assert probe.set_debug_logging(True, "logAll") == OK
    probe.step(0.3)
    assert len(probe.take_messages()) == 2
    # a category the FMU does not declare: fmi2Warning, said so, and ignored
    assert probe.set_debug_logging(True, "noSuchCategory") == WARNING
    assert probe.take_messages() == [(WARNING, "logStatusWarning", "fmi2SetDebugLogging: unknown log category 'noSuchCategory' ignored")]
    probe.step(0.4)
    assert probe.take_messages() == []
    # off: an error still reaches the host
    assert probe.set_debug_logging(False) == OK
    assert probe.set_mode(3) == OK
    assert probe.step(0.5) == ERROR
    assert probe.take_messages() == [(ERROR, "logStatusError", "probe error at t=0.5")]


def test_logged_error_is_fmi2error(probe):
    assert probe.set_mode(3) == OK
    assert probe.step(0.0) == ERROR
    status = ctypes.c_int(-1)
    assert probe("fmi2GetStatus", 0, ctypes.byref(status)) == OK and status.value == ERROR


def test_false_without_error_is_discard_and_terminated(probe):
    assert probe.set_mode(2) == OK
    assert probe.step(0.0) == DISCARD
    terminated, t = ctypes.c_int(-1), ctypes.c_double(-1.0)
    assert probe("fmi2GetBooleanStatus", 3, ctypes.byref(terminated)) == OK and terminated.value == 1
    assert probe("fmi2GetRealStatus", 2, ctypes.byref(t)) == OK and t.value == 0.0


def test_exception_is_fmi2error_with_its_text_and_the_instance_goes_on(probe):
    assert probe.set_mode(1) == OK
    assert probe.step(0.0) == ERROR
    (status, category, text), = probe.take_messages()
    assert (status, category) == (ERROR, "logStatusError")
    assert text.startswith("fmi2DoStep: do_step raised Traceback") and "ZeroDivisionError: probe failure at t=0.0" in text
    assert probe.set_mode(0) == OK and probe.step(0.0) == OK


def test_bad_value_reference_is_fmi2error(probe):
    value = (ctypes.c_double * 1)()
    assert probe("fmi2GetReal", (ctypes.c_uint * 1)(99), ctypes.c_size_t(1), value) == ERROR
    assert "KeyError: 99" in probe.take_messages()[-1][2]
    assert probe("fmi2GetReal", None, ctypes.c_size_t(1), value) == ERROR  # NULL array
    assert probe.take_messages()[-1][2] == "fmi2GetReal: NULL array for 1 value references"


def test_unsupported_functions_and_status_kinds(probe):
    nothing = ctypes.c_size_t(0)
    calls = {"fmi2GetDirectionalDerivative": (None, nothing, None, nothing, None, None),
             "fmi2SetRealInputDerivatives": (None, nothing, None, None),
             "fmi2GetRealOutputDerivatives": (None, nothing, None, None),
             "fmi2CancelStep": ()}
    for function, args in calls.items():
        assert probe(function, *args) == ERROR, function
        assert f"{function} is not supported" in probe.take_messages()[-1][2]
    value = ctypes.c_int()
    assert probe("fmi2GetIntegerStatus", 0, ctypes.byref(value)) == DISCARD
    assert probe("fmi2GetStatus", 1, ctypes.byref(value)) == DISCARD  # fmi2PendingStatus: never pending
    text = ctypes.c_char_p()
    assert probe("fmi2GetStringStatus", 1, ctypes.byref(text)) == DISCARD


def test_state_get_set_serialize_and_bad_state(probe):
    state = ctypes.c_void_p()
    probe.step(0.0)
    assert probe("fmi2GetFMUstate", ctypes.byref(state)) == OK and state.value
    probe.step(0.1)
    assert probe("fmi2SetFMUstate", state) == OK and probe.get_x() == (OK, 0.1)
    probe.step(0.1)
    again = state.value
    assert probe("fmi2GetFMUstate", ctypes.byref(state)) == OK and state.value == again  # overwritten in place
    size = ctypes.c_size_t()
    assert probe("fmi2SerializedFMUstateSize", state, ctypes.byref(size)) == OK and size.value > 0
    blob = (ctypes.c_char * size.value)()
    assert probe("fmi2SerializeFMUstate", state, blob, ctypes.c_size_t(size.value - 1)) == ERROR  # too small
    assert probe("fmi2SerializeFMUstate", state, blob, size) == OK
    copy = ctypes.c_void_p()
    assert probe("fmi2DeSerializeFMUstate", blob, size, ctypes.byref(copy)) == OK
    probe.step(0.2)
    assert probe("fmi2SetFMUstate", copy) == OK and probe.get_x() == (OK, 0.2)
    assert probe("fmi2DeSerializeFMUstate", b"not json", ctypes.c_size_t(8), ctypes.byref(ctypes.c_void_p())) == ERROR
    not_a_state = ctypes.create_string_buffer(64)
    assert probe("fmi2SetFMUstate", not_a_state) == ERROR
    message = probe.take_messages()[-1][2]
    assert message.startswith("fmi2SetFMUstate: 0x") and "is not an FMU state of this FMU instance" in message
    for s in (state, copy):
        assert probe("fmi2FreeFMUstate", ctypes.byref(s)) == OK and s.value is None
    assert probe("fmi2FreeFMUstate", ctypes.byref(ctypes.c_void_p())) == OK  # NULL: nothing to do


def test_failed_reset_leaves_the_instance_unusable_until_a_good_reset(probe, monkeypatch):
    monkeypatch.setenv("LAYER_PROBE_REFUSE", "1")
    assert probe("fmi2Reset") == ERROR
    assert "LayerProbe refuses to be constructed" in probe.take_messages()[-1][2]
    assert probe.step(0.0) == ERROR
    assert probe.take_messages()[-1][2].startswith("fmi2DoStep refused: fmi2Reset failed")
    monkeypatch.delenv("LAYER_PROBE_REFUSE")
    assert probe("fmi2Reset") == OK
    probe.start()
    assert probe.step(0.0) == OK and probe.get_x() == (OK, pytest.approx(0.1))


def test_instantiate_failures_are_null_with_a_reason(c_host, probe_dir, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(probe_dir, broken)
    so = broken / "binaries/linux64" / f"{PROBE_ID}.so"
    (broken / "resources" / "slavemodule.txt").write_text("no_such_module_anywhere\n")
    p = _run_host(c_host, [(so, broken / "resources", _guid(broken), 1, 1, 1, 0.1)], tmp_path)
    assert p.returncode == 4 and "fmu0 instantiate=NULL" in p.stdout, p.stdout + p.stderr
    assert ("msg=fmi2Instantiate: import no_such_module_anywhere raised ModuleNotFoundError: "
            "No module named 'no_such_module_anywhere'") in p.stdout
    (broken / "resources" / "slavemodule.txt").write_text("layer_probe_slave\n")
    renamed = so.with_name("NoSuchClass.so")
    so.rename(renamed)
    p = _run_host(c_host, [(renamed, broken / "resources", _guid(broken), 1, 1, 1, 0.1)], tmp_path)
    assert p.returncode == 4, p.stdout + p.stderr
    assert "has no class NoSuchClass (the model identifier)" in p.stdout
    p = _run_host(c_host, [(renamed, tmp_path / "nowhere", _guid(broken), 1, 1, 1, 0.1)], tmp_path)
    assert p.returncode == 4 and "cannot read the slave module's name from" in p.stdout, p.stdout


def test_c_host_sees_fatal_once_the_host_finalized_python(c_host, shim_dir, tmp_path):
    """fmi2Fatal is for a broken interpreter only: the host finalizes Python, the next call says so."""
    so = shim_dir / "binaries/linux64" / f"{MODEL_ID}.so"
    env = _clean_env(tmp_path)
    env["HOST_FINALIZE_PYTHON_AFTER_INIT"] = "1"
    p = subprocess.run([str(c_host), str(so), str(shim_dir / "resources"), _guid(shim_dir), "1", "1", "2", "0.1"],
                       capture_output=True, text=True, env=env, timeout=60)
    assert p.returncode == 0, p.stdout + p.stderr
    r = _parse_host(p.stdout)
    assert r["host finalizePython"] == "ok"
    assert r["fmu0 doStep[0]"] == "4"
    assert "status=4 category=logStatusFatal msg=fmi2DoStep: the Python interpreter of this process is no longer running" in p.stdout


# --------------------------------------------------------------------------- our slaves' protocol
# tests/data/spec_probe_slave.py is a SpecSlave: the fmi2_* calls return the status themselves.
@pytest.fixture(scope="module")
def spec_probe_dir(tmp_path_factory) -> Path:
    if _cc() is None:
        pytest.skip("no C compiler (cc / $CC / the ziglang package) available to build the native layer")
    fmu = _build_probe(tmp_path_factory.mktemp("spec_probe"), DATA / "spec_probe_slave.py",
                       project_files=[REPO / "slave_support"])
    assert install_native_shim(fmu, "SpecProbe") is True
    return _extract(fmu, tmp_path_factory.mktemp("spec_probe_x"))


@pytest.fixture
def spec_probe(spec_probe_dir, request):
    slave = RawSlave(spec_probe_dir, "SpecProbe", request.node.name[:40], logging_on=True)
    slave.start()
    vr = {v.name: v.valueReference for v in __import__("fmpy").read_model_description(str(spec_probe_dir)).modelVariables}
    slave.vr = vr
    yield slave
    slave.free()


def _set_real(slave, names, values):
    n = len(names)
    return slave("fmi2SetReal", (ctypes.c_uint * n)(*[slave.vr[x] for x in names]), ctypes.c_size_t(n),
                 (ctypes.c_double * n)(*values))


def _get_real(slave, names):
    n = len(names)
    out = (ctypes.c_double * n)()
    status = slave("fmi2GetReal", (ctypes.c_uint * n)(*[slave.vr[x] for x in names]), ctypes.c_size_t(n), out)
    return status, list(out)


def test_protocol_ok_and_warning(spec_probe):
    assert _set_real(spec_probe, ["u"], [2.0]) == OK
    assert spec_probe.step(0.0) == OK
    assert _get_real(spec_probe, ["y", "u"]) == (OK, [0.2, 2.0])
    assert _set_real(spec_probe, ["u"], [20.0]) == OK
    assert spec_probe.step(0.1) == WARNING  # the slave logged a warning: the call says so
    assert (WARNING, "logStatusWarning", "u = 20.0 is large") in spec_probe.take_messages()


@pytest.mark.parametrize("names,values,expected", [
    (["u"], [math.nan], "input u = nan rejected: must be finite; keeping 0.0"),
    (["y"], [1.0], "y is an output: it cannot be set (1.0 rejected)"),
])
def test_protocol_bad_set_is_fmi2error_naming_the_variable(spec_probe, names, values, expected):
    assert _set_real(spec_probe, names, values) == ERROR
    assert (ERROR, "logStatusError", expected) in spec_probe.take_messages()
    assert _get_real(spec_probe, ["u", "y"]) == (OK, [0.0, 0.0])  # old values kept


def test_protocol_fixed_parameter_after_initialization(spec_probe):
    assert _set_real(spec_probe, ["k"], [2.0]) == ERROR
    assert spec_probe.take_messages()[-1] == (ERROR, "logStatusError", "parameter k is fixed after initialization; 2.0 rejected")


def test_protocol_bad_value_reference(spec_probe):
    out = (ctypes.c_double * 1)()
    assert spec_probe("fmi2GetReal", (ctypes.c_uint * 1)(77), ctypes.c_size_t(1), out) == ERROR
    assert "TypeError: value reference 77 is not a Real variable of SpecProbe" in spec_probe.take_messages()[-1][2]


def test_protocol_step_failures(spec_probe):
    assert _set_real(spec_probe, ["u"], [-20.0]) == OK
    assert spec_probe.step(0.0) == ERROR  # step returned False without a message: the adapter says so
    assert spec_probe.take_messages()[-1] == (ERROR, "logStatusError", "doStep at t = 0.0 s failed")
    assert _set_real(spec_probe, ["u"], [-5.0]) == OK
    assert spec_probe.step(0.0) == ERROR  # an exception: its text
    assert "ZeroDivisionError: division by zero" in spec_probe.take_messages()[-1][2]
    assert _set_real(spec_probe, ["u"], [1.0]) == OK and spec_probe.step(0.0) == OK


# --------------------------------------------------------------------------- wrong FMU-state handles
@pytest.fixture(scope="module")
def state_handle_host(tmp_path_factory) -> Path:
    cc = _cc()
    if cc is None:
        pytest.skip("no C compiler (cc / $CC / the ziglang package) available to build tests/data/state_handle_host.c")
    exe = tmp_path_factory.mktemp("state_host") / "state_handle_host"
    build = _compile(cc, "-O1", "-Wall", "-Wextra", "-o", str(exe), str(DATA / "state_handle_host.c"), "-ldl")
    assert build.returncode == 0, build.stderr
    return exe


def _probe_library(probe_dir: Path, fmi_version: str) -> Path:
    """The probe's layer for fmi_version; for "3", the FMI 3.0 layer compiled beside the FMI 2.0
    one, with the resource naming the independent variable that fmi3_build writes."""
    if fmi_version == "2":
        return probe_dir / "binaries/linux64" / f"{PROBE_ID}.so"
    from fmu_build.fmi3_build import (FMI3_PLATFORM_DIR, INDEPENDENT_VARIABLE_FILE, fmi3_model_description,
                                      independent_variable_resource)
    from fmu_build.native_shim import compile_shim

    library = probe_dir / FMI3_PLATFORM_DIR / f"{PROBE_ID}.so"
    if not library.is_file():
        library.parent.mkdir(parents=True, exist_ok=True)
        compile_shim(find_libpython(), dest=library, fmi_version="3.0")
        fmi3_xml = fmi3_model_description((probe_dir / "modelDescription.xml").read_bytes())
        (probe_dir / "resources" / INDEPENDENT_VARIABLE_FILE).write_bytes(independent_variable_resource(fmi3_xml))
    return library


@pytest.mark.parametrize("fmi_version", ["2", "3"])
def test_wrong_state_handles_are_errors_not_crashes(state_handle_host, probe_dir, tmp_path, fmi_version):
    """Issue 20 item 4: a freed state, a state of another instance, and the state passed where its
    address belongs, to every state call. Each is an error with a log line (fmi2Error /
    fmi3Error = 3), except freeing the state itself, which frees it with a warning (1); the host
    runs to its end (a crash would be a signal exit)."""
    library = _probe_library(probe_dir, fmi_version)
    p = subprocess.run([str(state_handle_host), fmi_version, str(library), str(probe_dir / "resources")],
                       capture_output=True, text=True, env=_clean_env(tmp_path), timeout=60)
    assert p.returncode == 0 and p.stdout.rstrip().endswith("done"), p.stdout + p.stderr
    r = _parse_host(p.stdout)
    # the right use
    assert [r[k] for k in ("get", "size", "serialize", "free", "free_cleared")] == ["0", "0", "0", "0", "1"]
    # a freed state: every call refuses it
    for case in ("freed_set", "freed_size", "freed_serialize", "freed_free", "freed_get_into"):
        assert r[case] == str(ERROR), case
    # another instance's state: refused by A, still good for B
    assert r["b_get"] == "0"
    for case in ("other_set", "other_size", "other_serialize", "other_free"):
        assert r[case] == str(ERROR), case
    assert r["other_still_b"] == "0"
    # the state where its address belongs: get and deserialize refuse it (the state stays live);
    # free frees it with a warning, and the state is gone
    assert r["a_get"] == "0"
    assert r["state_as_address_get"] == str(ERROR) and r["state_as_address_deserialize"] == str(ERROR)
    assert r["state_still_live"] == "0"
    assert r["state_as_address_free"] == str(WARNING) and r["state_gone"] == str(ERROR)
    assert r["deserialize"] == "0" and r["deserialized_set"] == "0"
    log = [line for line in p.stdout.splitlines() if line.startswith("LOG ")]
    prefix = "fmi2" if fmi_version == "2" else "fmi3"
    state_name = "FMUstate" if fmi_version == "2" else "FMUState"
    unknown = [line for line in log if line.startswith("LOG status=3 ") and "is not an FMU state of this FMU instance" in line]
    # one line for each refused unknown handle: 5 freed (the get into it says so, and why) + 4 other + 1 gone
    assert len(unknown) == 10, "\n".join(log)
    # and which of the two it is: a freed state of A (5 + the one freed through its value), or B's
    assert sum(line.endswith("any more: it was freed") for line in unknown) == 6, "\n".join(log)
    assert sum(line.endswith("(another instance's, or no state at all)") for line in unknown) == 4, "\n".join(log)
    assert any(line.startswith(f"LOG status=3 msg={prefix}Set{state_name}: 0x") for line in unknown)
    assert sum(f"{prefix}Get{state_name}: given the FMU state" in line for line in log) == 1
    assert any(line.startswith("LOG status=1 ") and f"{prefix}Free{state_name}: given the FMU state" in line
               and "instead of its address; freed it" in line for line in log), "\n".join(log)


# --------------------------------------------------------------------------- freed states, under valgrind
@pytest.fixture(scope="module")
def state_misuse_host(tmp_path_factory) -> Path:
    cc = _cc()
    if cc is None:
        pytest.skip("no C compiler (cc / $CC / the ziglang package) available to build tests/data/state_misuse_host.c")
    exe = tmp_path_factory.mktemp("misuse_host") / "state_misuse_host"
    build = _compile(cc, "-O1", "-g", "-Wall", "-Wextra", "-o", str(exe), str(DATA / "state_misuse_host.c"), "-ldl")
    assert build.returncode == 0, build.stderr
    return exe


# What the misuse host's calls must return (tests/data/state_misuse_host.c): the right use, then
# the freed state again every way, a new state in the freed one's slot, garbage, misaligned addresses.
MISUSE_STATUSES = {
    "get": OK, "size": OK, "serialize": OK, "free": OK, "free_cleared": 1, "free_null": OK, "free_no_pointer": OK,
    "double_free": ERROR, "freed_as_address_free": ERROR, "freed_as_address_get": ERROR,
    "freed_as_address_deserialize": ERROR, "freed_set": ERROR, "freed_size": ERROR, "freed_serialize": ERROR,
    "freed_get_into": ERROR,
    "get_again": OK, "old_handle_set": ERROR, "new_handle_set": OK,
    "garbage_set": ERROR, "garbage_size": ERROR, "garbage_free": ERROR, "garbage_get_into": ERROR,
    "misaligned_free": ERROR, "misaligned_get": ERROR, "still_good_set": OK, "last_free": OK,
}


def _valgrind_errors_in(xml_file: Path, library: Path) -> list[str]:
    """valgrind's errors whose top frame is in `library` (CPython's own reports are not ours)."""
    from xml.etree import ElementTree as ET

    found = []
    for error in ET.parse(xml_file).getroot().iter("error"):
        top = error.find("stack/frame")
        if top is not None and Path(top.findtext("obj") or "").name == library.name:
            found.append(f"{error.findtext('kind')} in {top.findtext('fn')}: "
                         f"{error.findtext('what') or error.findtext('xwhat/text')} ({error.findtext('auxwhat')})")
    return found


@pytest.mark.parametrize("fmi_version", ["2", "3"])
def test_freed_states_are_never_read_under_valgrind(state_misuse_host, probe_dir, tmp_path, fmi_version):
    """Issue 24 item 4: a freed state freed again (through a copy, and given where the address of
    a state variable belongs), then given to get, deserialize, set, size and serialize; a new state
    in its slot; garbage handles and misaligned addresses. Each wrong call is fmi2Error/fmi3Error
    with a log line, and valgrind finds no error whose top frame is in our layer (today's main:
    "Invalid read of size 8 ... inside a block of size 16 free'd" in layer_free_state and
    store_state, then a segfault on the misaligned address)."""
    valgrind = require_program("valgrind", "valgrind")
    library = _probe_library(probe_dir, fmi_version)
    report = tmp_path / "valgrind.xml"
    env = _clean_env(tmp_path) | {"PYTHONMALLOC": "malloc"}  # every Python allocation seen by valgrind too
    p = subprocess.run([valgrind, "-q", "--leak-check=no", "--error-exitcode=99", "--xml=yes", f"--xml-file={report}",
                        str(state_misuse_host), fmi_version, str(library), str(probe_dir / "resources"), "misuse"],
                       capture_output=True, text=True, env=env, timeout=600)
    # 99: CPython's own uninitialised-value reports (not ours, filtered below); a signal would be negative
    assert p.returncode in (0, 99) and p.stdout.rstrip().endswith("done"), p.stdout + p.stderr
    assert _valgrind_errors_in(report, library) == []
    r = _parse_host(p.stdout)
    assert {case: int(r[case]) for case in MISUSE_STATUSES} == MISUSE_STATUSES
    log = [line for line in p.stdout.splitlines() if line.startswith("LOG ")]
    # every refusal logged: the freed state 8 times (the gets into it twice: which, and why), the old
    # handle once more, garbage 4 (+1), misaligned 2
    assert len(log) == sum(status == ERROR for status in MISUSE_STATUSES.values()) + 2, "\n".join(log)
    assert all(line.startswith("LOG status=3 ") for line in log), "\n".join(log)
    assert sum("it was freed" in line or "a freed FMU state of this instance" in line for line in log) == 9
    assert sum("misaligned for one" in line for line in log) == 2


@pytest.mark.parametrize("fmi_version", ["2", "3"])
def test_freed_states_stay_recognisable_in_bounded_memory(state_misuse_host, probe_dir, tmp_path, fmi_version):
    """Issue 24 item 4: 50000 get/free cycles; the first state freed is still refused as freed at
    the end, and the heap does not grow with the number of states freed (a record per free of as
    little as 2 bytes would add 96 kB between cycle 2000 and 50000). Live states are bounded too:
    8192 at once, the next get refused, and after freeing them states are handed out again."""
    library = _probe_library(probe_dir, fmi_version)
    p = subprocess.run([str(state_misuse_host), fmi_version, str(library), str(probe_dir / "resources"), "churn"],
                       capture_output=True, text=True, env=_clean_env(tmp_path), timeout=120)
    assert p.returncode == 0 and p.stdout.rstrip().endswith("done"), p.stdout + p.stderr
    r = _parse_host(p.stdout)
    assert r["churn_refused"] == "0"
    assert int(r["heap_after_50000"]) - int(r["heap_after_2000"]) < 32 * 1024, r
    assert r["first_freed_set"] == str(ERROR)
    assert any(line.endswith("any more: it was freed") for line in p.stdout.splitlines()), p.stdout
    assert r["most_live"] == "8192"
    assert f"LOG status=3 msg={'fmi2GetFMUstate' if fmi_version == '2' else 'fmi3GetFMUState'}: this FMU instance " \
           "already holds 8192 live FMU states, its most; free some first" in p.stdout.splitlines()
    assert (r["after_limit_get"], r["after_limit_free"]) == ("0", "0")
