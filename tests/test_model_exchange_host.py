"""Our own C Model Exchange host (tests/data/me_host.c, FMI 2.0, or FMI 3.0 compiled with
-DME_HOST_FMI3: dlopen RTLD_LOCAL, its own fixed-step RK4, event indicators, time, step and input
events through Event Mode) on x86-64 and, cross-compiled by the ziglang package, under
`qemu-aarch64 -L /` on aarch64 (the route of tests/test_cross_platform.py).

On the bouncing ball of tests/data/me_ball_model.h (FMUs that are neither ours nor Python, built
here for both machines and both versions), the host's answer is checked against the ball's closed form
(tests/me_ball_fixture.py): the host finds a bounce at the end of the 1 ms step in which the
indicator changed sign, so its error is that of a late event, measured 6.3e-6 m in h and
8.8e-6 m/s in v at 1.5 s; the aarch64 run must equal the x86-64 one bit for bit (the same C,
only + - * / and no libm call on the way, compiled without fused multiply-adds: -ffp-contract=off,
as the plant's kernel is; with them, the aarch64 build differed in the last bit of v)."""
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fmu_build.native_shim import TARGETS, c_compiler_env, find_c_compiler, fmi3_header_dir
from me_ball_fixture import BallMotion, build_me_ball
from system_packages import require_program

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the host is a Linux program")

DATA = Path(__file__).resolve().parent / "data"
BALL_GUID = "{8c4e810f-3df3-4a00-8276-176fa3c9f000}"
# a_in (vr 6) 0, then 5 m/s^2 from 0.3 s (an input event); a time event at t_kick (vr 7) adding
# dv (vr 8); a step event asked for from t_step_event (vr 10); printed: h, v, bounces, step_events, kicks
BALL_ARGS = ["set", "7", "0.8127", "set", "8", "1.5", "set", "10", "0.5", "at", "0", "6", "0", "at", "0.3", "6", "5",
             *[w for vr in (0, 2, 9, 11, 12) for w in ("print", str(vr))]]


def compile_host(target_name: str, out: Path, fmi_version: str = "2.0") -> Path:
    cc = find_c_compiler(TARGETS[target_name])
    if cc is None:
        pytest.fail(f"no C compiler for {target_name}: the ziglang package, a hydroarm dependency, is missing "
                    "(a skip is allowed only for a system package: tests/system_packages.py)")
    version = ["-DME_HOST_FMI3"] if fmi_version == "3.0" else []
    p = subprocess.run(cc + ["-O1", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror", *version, f"-I{fmi3_header_dir()}",
                             "-o", str(out), str(DATA / "me_host.c"), "-ldl", "-lm"],
                       capture_output=True, text=True, env=c_compiler_env(cc), timeout=600, cwd=out.parent)
    assert p.returncode == 0, p.stderr
    return out


def parse_host(stdout: str) -> dict:
    return dict(line.split("=", 1) for line in stdout.splitlines() if "=" in line and not line.startswith(("LOG", "ERROR")))


def run_host(command: list, unzipped: Path, library: str, guid: str, nx: int, nz: int, stop: float, step: float,
             args: list, **env) -> dict:
    p = subprocess.run([*command, str(unzipped / library), str(unzipped / "resources"), guid, str(nx), str(nz), str(stop),
                        str(step), *args], capture_output=True, text=True, timeout=900,
                       env={"PATH": "/usr/bin:/bin", **env})
    assert p.returncode == 0 and p.stdout.rstrip().endswith("done"), f"exit {p.returncode}\n{p.stdout}\n{p.stderr}"
    return parse_host(p.stdout)


BALLS = {"2.0": ("MeBall", BALL_GUID, {"x86_64-linux": "linux64", "aarch64-linux": "aarch64-linux"}),
         "3.0": ("MeBall3", "{8c4e810f-3df3-4a00-8276-176fa3c9f003}", {"x86_64-linux": "x86_64-linux", "aarch64-linux": "aarch64-linux"})}


@pytest.fixture(scope="module", params=["2.0", "3.0"])
def ball(request, tmp_path_factory):
    """The ball's FMU of one FMI version for both machines, unzipped; the host of that version for
    each machine; (identifier, token, binary folders)."""
    work = tmp_path_factory.mktemp("me_host")
    fmu = build_me_ball(work / "fmu", targets=("x86_64-linux", "aarch64-linux"), fmi_version=request.param)
    unzipped = work / "unzipped"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzipped)
    (unzipped / "resources").mkdir(exist_ok=True)
    hosts = {name: compile_host(name, work / f"me_host_{name}", request.param) for name in ("x86_64-linux", "aarch64-linux")}
    return unzipped, hosts, BALLS[request.param]


def _check_ball(r: dict) -> None:
    assert r["instantiate"] == "ok" and r["errors"] == "0" and r["log_errors"] == "0", r
    assert (r["state_events"], r["time_events"], r["step_events"], r["input_events"]) == ("1", "1", "1", "1"), r
    assert (r["vr9"], r["vr11"], r["vr12"]) == ("1", "1", "1"), r  # bounces, step_events, kicks: each event handled
    motion = BallMotion()
    motion.fly(0.3)
    motion.fly(0.8127, 5.0)
    motion.kick(1.5)
    motion.fly(1.5, 5.0)
    assert float(r["t"]) == 1.5
    assert abs(float(r["x[0]"]) - motion.h) < 2e-5 and abs(float(r["x[1]"]) - motion.v) < 2e-5, (r, motion.h, motion.v)
    assert r["x[0]"] == r["vr0"] and r["x[1]"] == r["vr2"]  # fmi2GetReal of the states is the states
    assert r["nan_status"] == "3" and r["nan_log_errors"] == "1", r  # NaN input: fmi2Error with its log line
    assert r["terminate"] == "0"


def _run_ball(command, ball, target_name: str) -> dict:
    unzipped, _hosts, (identifier, token, folders) = ball
    return run_host(command, unzipped, f"binaries/{folders[target_name]}/{identifier}.so", token, 2, 1, 1.5, 0.001, BALL_ARGS)


def test_our_me_host_runs_the_ball_on_x86_64(ball):
    _check_ball(_run_ball([str(ball[1]["x86_64-linux"])], ball, "x86_64-linux"))


def test_our_me_host_runs_the_ball_on_aarch64_as_on_x86_64(ball):
    qemu = require_program("qemu-aarch64", "qemu-user")
    home = _run_ball([str(ball[1]["x86_64-linux"])], ball, "x86_64-linux")
    arm = _run_ball([qemu, "-L", "/", str(ball[1]["aarch64-linux"])], ball, "aarch64-linux")
    _check_ball(arm)
    assert {k: arm[k] for k in home if k.startswith(("x[", "vr", "calls"))} == {k: home[k] for k in home if k.startswith(("x[", "vr", "calls"))}


# --------------------------------------------------------------------------- the plant
# From rest at the scenario's start (theta0 15 deg), i_valve 0, +2 mA at 0.02 s, -2 mA at 0.05 s
# (two input events; the spool's sign change is a state event), 0.1 s in 0.1 ms RK4 steps.
PLANT_STOP, PLANT_STEP = 0.1, 1e-4
PLANT_CURRENT = [(0.0, 0.0), (0.02, 2.0), (0.05, -2.0)]  # (s, mA)
# the host's RK4 (events found at the end of a step) against our master's CVode at 1e-10; measured
# (h27a's first ME plant) 3.4e-7 for omega (-0.05 rad/s), 6e-10 for theta, 4e-9 for the pressures
# (against fmpy's CVode at 1e-10 the same to two digits)
PLANT_STATES_VS_CVODE_REL = 1e-6


PLANT_FOLDERS = {"2.0": ("", {"x86_64-linux": "linux64", "aarch64-linux": "aarch64-linux"}),
                 "3.0": ("fmi3", {"x86_64-linux": "x86_64-linux", "aarch64-linux": "aarch64-linux"})}


@pytest.fixture(scope="module", params=["2.0", "3.0"])
def plant(request, fmu_dir, tmp_path_factory):
    """The plant's Model Exchange FMU of one FMI version (its path, unzipped), its description,
    our host of that version for both machines, the host's arguments and the binary folders."""
    from fmpy import read_model_description

    subfolder, folders = PLANT_FOLDERS[request.param]
    fmu = fmu_dir / subfolder / "HydraulicArmME.fmu"
    work = tmp_path_factory.mktemp("me_host_plant")
    unzipped = work / "HydraulicArmME"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzipped)
    md = read_model_description(str(unzipped))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    args = [w for t, mA in PLANT_CURRENT for w in ("at", repr(t), str(vr["i_valve"]), repr(mA))]
    args += [w for name in ("theta", "p1", "p2") for w in ("print", str(vr[name]))]
    hosts = {name: compile_host(name, work / f"me_host_{name}", request.param) for name in ("x86_64-linux", "aarch64-linux")}
    return fmu, unzipped, md, hosts, args, folders


def _run_plant(command, plant, target_name: str, **env) -> dict:
    _fmu, unzipped, md, _hosts, args, folders = plant
    return run_host(command, unzipped, f"binaries/{folders[target_name]}/HydraulicArmME.so", md.guid,
                    md.numberOfContinuousStates, md.numberOfEventIndicators, PLANT_STOP, PLANT_STEP, args, **env)


def _check_plant(r: dict, md) -> None:
    assert r["instantiate"] == "ok" and r["errors"] == "0" and r["log_errors"] == "0", r
    assert r["input_events"] == "2" and int(r["state_events"]) >= 1, r  # the spool's sign change at least
    assert r["nan_status"] == "3" and r["nan_log_errors"] == "1", r
    assert r["terminate"] == "0"


def _cvode_states(fmu: Path) -> dict:
    """The same run in our master (CVode at rtol 1e-10 between 10 ms points, the current held as
    the host holds it: it changes on those points), the plant alone: its states at the end."""
    from orchestrator.core.algorithm import run_fixed_step
    from orchestrator.core.simulation import start_component
    from orchestrator.core.system import Component

    def current(t):
        return next(mA for start, mA in reversed(PLANT_CURRENT) if t >= start - 1e-12)

    c = Component.load("plant", fmu, "model-exchange")
    start_component(c, {}, PLANT_STOP, 1e-10)
    try:
        outcome = run_fixed_step([c], [], PLANT_STOP, 0.01, input_drivers=[("plant", "i_valve", current),
                                                                             ("plant", "tau_ext", lambda t: 0.0)])
    finally:
        c.free()
    assert outcome.complete, outcome.message
    return {name: outcome.result[f"plant.{name}"][-1] for name in ("theta", "omega", "p1", "p2", "x_spool")}


def test_our_me_host_runs_the_plant_on_x86_64(plant):
    fmu, _unzipped, md, hosts, _args, _folders = plant
    r = _run_plant([str(hosts["x86_64-linux"])], plant, "x86_64-linux")
    _check_plant(r, md)
    reference = _cvode_states(fmu)
    names = [d.variable.derivative.name for d in md.derivatives]  # the states, in the order of the FMU's state vector
    for i, name in enumerate(names):
        if name in reference:
            assert float(r[f"x[{i}]"]) == pytest.approx(reference[name], rel=PLANT_STATES_VS_CVODE_REL, abs=1e-12), name


def test_our_me_host_runs_the_plant_on_aarch64_as_on_x86_64(plant):
    from test_cross_platform import ARM64_LIBPYTHON
    from system_packages import require_file

    qemu = require_program("qemu-aarch64", "qemu-user")
    require_file(ARM64_LIBPYTHON, "libpython3.11:arm64")
    _fmu, _unzipped, md, hosts, _args, _folders = plant
    home = _run_plant([str(hosts["x86_64-linux"])], plant, "x86_64-linux")
    arm = _run_plant([qemu, "-L", "/", str(hosts["aarch64-linux"])], plant, "aarch64-linux", HYDROARM_PYTHON=ARM64_LIBPYTHON)
    _check_plant(arm, md)
    same = ("x[", "vr", "calls", "state_events")
    assert {k: arm[k] for k in home if k.startswith(same)} == {k: home[k] for k in home if k.startswith(same)}
