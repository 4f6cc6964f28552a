"""HydraulicArmME.fmu, the plant as Model Exchange (FMI 2.0 and 3.0): its description, its
derivatives and event indicators against values worked out by hand, its errors, and its
trajectories against the co-simulation FMU's under the same piecewise-constant current
(docs/interop.md, "Model Exchange"; docs/model.md, "Switches and events")."""
import ctypes
from pathlib import Path
import math
from typing import NamedTuple

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model
from fmpy.validation import validate_fmu

from fmu_build import kernel_codegen
from plant_fmu import arm_model, arm_model_exchange, arm_switches, native_kernel

STEP = 0.005  # s, the co-simulation plant's communication step and the current's hold
DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def me_fmus(fmu_dir):
    return {"2.0": fmu_dir / "HydraulicArmME.fmu", "3.0": fmu_dir / "fmi3" / "HydraulicArmME.fmu"}


# --- the switches: one list, read from the model, in the kernel's order -------------------------
def test_the_kernel_indicators_are_the_switches_read_from_the_model():
    generated = kernel_codegen.generate()
    assert generated.indicator_names == tuple(tuple(s) for s in arm_switches.switches())
    labels = [label for label, _ in generated.indicator_names]
    # every switch the issue names is there: stops and their force clamps, each relief, the
    # cavitation floor and its rate, the volume floors, the air's pressure floor, the laminar
    # band and the valve's sign
    for label in ("x < 0.0", "f_stop > 0.0", "x > L0", "f_stop < 0.0", "inflows(q1, q2, y_dot, p1, p2): p1 > p_relief", "inflows(q1, q2, y_dot, p1, p2): p2 > p_relief",
                  "pressure_rate(beta1, V1, inflow1, p1): p <= p_vapor", "pressure_rate(beta1, V1, inflow1, p1): rate < 0.0", "pressure_rate(beta2, V2, inflow2, p2): p <= p_vapor", "pressure_rate(beta2, V2, inflow2, p2): rate < 0.0", "volumes(x): V1 > V_floor", "volumes(x): V2 > V_floor",
                  "bulk_modulus(p1): p > p_floor", "bulk_modulus(p2): p > p_floor", "orifice(dp1): dp >= p_lam", "orifice(dp1): dp <= -p_lam",
                  "xv >= 0.0"):
        assert label in labels


def test_a_model_whose_walks_disagree_stops_the_build():
    source = kernel_codegen.MODEL_SOURCE.read_text()
    # a comparison the walker of arm_switches reads but whose operand is no name cannot be scaled
    broken = source.replace("if x < 0.0:", "if x + 0.0 < 0.0:")
    with pytest.raises(Exception, match="left side is not a name|'BinOp' object has no attribute 'id'"):
        kernel_codegen.generate(broken)


def test_raw_indicators_are_left_minus_right_worked_out_by_hand():
    """At a state inside the low stop (x < 0) with the spool open negative, the kernel's
    indicators are the differences computed here from eq. (6) and eq. (12) directly."""
    params = arm_model.default_parameters()
    kernel = native_kernel.load()
    derivatives = arm_model.make_derivatives(params)
    P = kernel.parameters(derivatives)
    l, l0, alpha = params["l"], params["l0"], params["alpha"]
    y_min = arm_model.retracted_length(params)
    # theta where y = y_min - 1 mm (the piston 1 mm past the retracted end): bisection on
    # y(theta), which increases with theta over [-1, 1] rad
    lo, hi = -1.0, 1.0
    target = y_min - 1e-3
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if math.sqrt(l * l + l0 * l0 - 2 * l * l0 * math.cos(mid + alpha)) < target:
            lo = mid
        else:
            hi = mid
    theta = 0.5 * (lo + hi)
    state = (theta, -0.01, 2e6, 3e7, -1e-3)
    rates, raw = kernel.indicators(P, state, -2.0, 0.0)
    labels = [s.label for s in arm_switches.switches()]
    z = dict(zip(labels, raw))
    assert z["x < 0.0"] == pytest.approx(-1e-3, rel=1e-6)
    assert math.isnan(z["x > L0"])  # the elif branch is not reached inside the low stop
    assert z["xv >= 0.0"] == -1e-3
    # xv < 0: dp1 = p1 - Pr, dp2 = Ps - p2
    assert z["orifice(dp1): dp >= p_lam"] == pytest.approx(2e6 - 0.0 - 1e4)
    assert z["orifice(dp2): dp >= p_lam"] == pytest.approx(315e5 - 3e7 - 1e4)
    assert z["inflows(q1, q2, y_dot, p1, p2): p2 > p_relief"] == pytest.approx(3e7 - 1.1 * 315e5)
    assert z["pressure_rate(beta1, V1, inflow1, p1): p <= p_vapor"] == pytest.approx(2e6 + 1e5)
    assert math.isnan(z["pressure_rate(beta1, V1, inflow1, p1): rate < 0.0"])  # the `and`'s right side: p1 is above the floor
    assert z["volumes(x): V1 > V_floor"] == pytest.approx(5e-4 + 0.002 * -1e-3 - 5e-5, rel=1e-9)
    assert rates == kernel.details(P, state, -2.0, 0.0)[0]  # the rates of the same call: hk_rates's


def test_scales_make_each_indicator_about_one():
    params = arm_model.default_parameters()
    scales, floors, rates = arm_model_exchange.indicator_layout(arm_switches.switches(), params)
    by_key = arm_switches.switch_scales(params)
    assert by_key["x"] == 1.0 and by_key["p1"] == 315e5 and by_key["f_stop"] == pytest.approx(315e5 * 0.002)
    assert by_key["p1_dot"] == pytest.approx(315e5 / 0.0025)
    assert [arm_switches.switches()[k].label for k in floors] == ["pressure_rate(beta1, V1, inflow1, p1): p <= p_vapor", "pressure_rate(beta2, V2, inflow2, p2): p <= p_vapor"]
    assert [arm_switches.switches()[k].label for k in rates] == ["pressure_rate(beta1, V1, inflow1, p1): rate < 0.0", "pressure_rate(beta2, V2, inflow2, p2): rate < 0.0"]


# --- the cavitation mode (pure) ----------------------------------------------------------------
def _raw_with_rates(p1_dot, p2_dot):
    labels = [s.label for s in arm_switches.switches()]

    def raw_at(state):
        raw = [math.nan] * len(labels)
        raw[labels.index("pressure_rate(beta1, V1, inflow1, p1): rate < 0.0")] = p1_dot
        raw[labels.index("pressure_rate(beta2, V2, inflow2, p2): rate < 0.0")] = p2_dot
        return None, raw
    return raw_at


def test_a_chamber_below_the_floor_is_set_on_it_and_held_while_it_would_fall():
    params = arm_model.default_parameters()
    _, _, slots = arm_model_exchange.indicator_layout(arm_switches.switches(), params)
    state, held = [0.3, 0.0, -1.0001e5, 2e7, 0.0, 0.0, 0.0], [False, False]
    changed = arm_model_exchange.settle_cavitation(params, state, held, _raw_with_rates(-5.0, 3.0), slots, (10.0, 10.0))
    assert changed and state[2] == params["p_vapor"] and held == [True, False]
    # held, a rate up to the release rate keeps it held; above it, it is released
    assert not arm_model_exchange.settle_cavitation(params, state, held, _raw_with_rates(9.0, 3.0), slots, (10.0, 10.0))
    assert held == [True, False]
    arm_model_exchange.settle_cavitation(params, state, held, _raw_with_rates(11.0, 3.0), slots, (10.0, 10.0))
    assert held == [False, False] and state[2] == params["p_vapor"]


def test_counters_count_the_floor_and_the_relief():
    params = arm_model.default_parameters()
    rules = arm_model_exchange.counter_rules(params)
    setting = arm_model.relief_setting(params)
    assert arm_model_exchange.counter_rates(rules, [0, 0, -1e5, 2e7, 0, 0, 0]) == (1.0, 0.0)
    assert arm_model_exchange.counter_rates(rules, [0, 0, 1e6, setting, 0, 0, 0]) == (0.0, 1.0)
    assert arm_model_exchange.counter_rates(rules, [0, 0, 1e6, 2e7, 0, 0, 0]) == (0.0, 0.0)


# --- the FMUs ------------------------------------------------------------------------------------
@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_validates_clean_and_declares_model_exchange_only(me_fmus, version):
    assert validate_fmu(str(me_fmus[version])) == []
    md = read_model_description(me_fmus[version])
    assert md.modelExchange is not None and md.coSimulation is None
    assert [u.variable.name for u in md.derivatives] == [f"der({name})" for name in arm_model_exchange.STATE_NAMES]
    assert [u.variable.derivative.name for u in md.derivatives] == list(arm_model_exchange.STATE_NAMES)
    assert md.numberOfEventIndicators == len(arm_switches.switches())
    if version == "3.0":
        assert [u.variable.name for u in md.eventIndicators] == [
            v.name for v in md.modelVariables if v.name.startswith("switch.")]


def _me_instance(fmu, version="2.0", name="me"):
    md = read_model_description(fmu)
    unzipped = extract(fmu)
    messages = []
    if version == "2.0":
        model = FMU2Model(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.modelExchange.modelIdentifier,
                          instanceName=name)
        model.instantiate(loggingOn=True, callbacks=None)
    else:
        model = FMU3Model(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.modelExchange.modelIdentifier,
                          instanceName=name)
        model.instantiate(loggingOn=True, logMessage=None)
    return md, model, {v.name: v.valueReference for v in md.modelVariables}, messages


def _get(model, method, n=7):
    values = (ctypes.c_double * n)()
    getattr(model, method)(values, n)
    return list(values)


def test_derivatives_at_the_start_worked_out_by_hand(me_fmus):
    """At theta0 = 15 deg, at rest, spool at 0, 2 mA: der(theta) = omega = 0; der(x_spool) =
    (K_I i - x_v) / tau_v = 5e-4 * 2 / 0.0025 = 0.4 m/s; der(omega) from eq. (14b) with the
    valve closed: ((p1 A1 - p2 A2) J - C2 cos theta) / C1; the two counters 0."""
    md, model, vr, _ = _me_instance(me_fmus["2.0"])
    model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    model.setReal([vr["i_valve"]], [2.0])
    model.exitInitializationMode()
    model.newDiscreteStates()
    model.enterContinuousTimeMode()
    dx = _get(model, "getDerivatives")
    theta = 15 * DEG
    l, l0, alpha = 0.98, 0.85, 100 * DEG
    y = math.sqrt(l * l + l0 * l0 - 2 * l * l0 * math.cos(theta + alpha))
    lever = l * l0 * math.sin(theta + alpha) / y
    C1, C2 = (22 + 20 / 3) * 4.0, (22 + 10) * 9.81 * 2.0
    omega_dot = ((200e5 * 0.002 - 300e5 * 0.001) * lever - C2 * math.cos(theta)) / C1
    assert dx[0] == 0.0
    assert dx[1] == pytest.approx(omega_dot, rel=1e-12)
    assert dx[4] == pytest.approx(0.4, rel=1e-12)
    assert dx[5] == 0.0 and dx[6] == 0.0
    assert model.getReal([vr["der(x_spool)"]])[0] == pytest.approx(0.4, rel=1e-12)
    assert _get(model, "getNominalsOfContinuousStates") == list(arm_model_exchange.NOMINALS)
    # a tunable parameter changes the derivatives at once; an FMU state brings states and it back
    saved = model.getFMUstate()
    model.setReal([vr["M"]], [30.0])
    C1_30 = (30 + 20 / 3) * 4.0
    heavier = ((200e5 * 0.002 - 300e5 * 0.001) * lever - (30 + 10) * 9.81 * 2.0 * math.cos(theta)) / C1_30
    assert _get(model, "getDerivatives")[1] == pytest.approx(heavier, rel=1e-12)
    x = _get(model, "getContinuousStates")
    model.setContinuousStates((ctypes.c_double * 7)(x[0] + 0.01, *x[1:]), 7)
    assert model.getReal([vr["theta"]])[0] == x[0] + 0.01
    model.setFMUstate(saved)
    assert _get(model, "getContinuousStates") == x and model.getReal([vr["theta"]])[0] == x[0]
    assert _get(model, "getDerivatives")[1] == pytest.approx(omega_dot, rel=1e-12)
    model.freeFMUstate(saved)
    model.terminate()
    model.freeInstance()


def test_a_nan_state_or_input_or_bad_parameter_is_an_error_naming_it(me_fmus, capfd):
    from fmpy.fmi1 import FMICallException
    md, model, vr, _ = _me_instance(me_fmus["2.0"])
    model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    model.exitInitializationMode()
    model.newDiscreteStates()
    model.enterContinuousTimeMode()
    x = _get(model, "getContinuousStates")
    with pytest.raises(FMICallException):
        model.setContinuousStates((ctypes.c_double * 7)(x[0], x[1], math.nan, *x[3:]), 7)
    with pytest.raises(FMICallException):
        model.setReal([vr["i_valve"]], [math.nan])
    assert _get(model, "getContinuousStates") == x  # nothing lost
    model.freeInstance()
    md, model, vr, _ = _me_instance(me_fmus["2.0"], name="bad")
    model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    model.setReal([vr["beta_e"]], [-1.0])
    with pytest.raises(FMICallException):
        model.exitInitializationMode()
    model.freeInstance()
    out = capfd.readouterr()
    text = out.out + out.err
    assert "state p1 = nan rejected" in text
    assert "input i_valve = nan rejected" in text
    assert "beta_e" in text


def test_each_fmu_refuses_the_interface_it_does_not_declare(fmu_dir, me_fmus, capfd):
    md = read_model_description(me_fmus["2.0"])
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(me_fmus["2.0"]), modelIdentifier="HydraulicArmME",
                      instanceName="cs")
    with pytest.raises(Exception):
        slave.instantiate()
    cs = fmu_dir / "HydraulicArm.fmu"
    md = read_model_description(cs)
    model = FMU2Model(guid=md.guid, unzipDirectory=extract(cs), modelIdentifier="HydraulicArm", instanceName="me")
    with pytest.raises(Exception):
        model.instantiate()
    text = "".join(capfd.readouterr())
    assert "Model Exchange only" in text and "fmi2Instantiate: this FMU supports co-simulation only" in text


# --- ME against CS under the same current ---------------------------------------------------------
def cs_theta(fmu, current):
    """theta (rad) at every communication point of the co-simulation plant at its defaults
    (dopri5, rtol 1e-6), current[k] (mA) held over the k-th 5 ms step."""
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="cs")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    theta = [slave.getReal([vr["theta"]])[0]]
    for k, i in enumerate(current):
        slave.setReal([vr["i_valve"]], [float(i)])
        slave.doStep(k * STEP, STEP)
        theta.append(slave.getReal([vr["theta"]])[0])
    slave.terminate()
    slave.freeInstance()
    return np.array(theta)


def _recording(model_class):
    """fmpy's ME model class that counts its event entries (fmi2EnterEventMode / fmi3EnterEventMode)
    and records the event indicators each time it enters Continuous-Time Mode (after
    initialization and after each event iteration: on the side each indicator then is)."""

    class Recording(model_class):
        def __init__(self, nz, **kwargs):
            super().__init__(**kwargs)
            self.nz, self.event_entries, self.indicators = nz, 0, []

        def enterEventMode(self):
            self.event_entries += 1
            return super().enterEventMode()

        def enterContinuousTimeMode(self):
            status = super().enterContinuousTimeMode()
            z = (ctypes.c_double * self.nz)()
            self.getEventIndicators(z, self.nz)
            self.indicators.append(list(z))
            return status

    Recording.__name__ = model_class.__name__ + "Recording"  # fmpy binds fmi2* / fmi3* by the class name's prefix
    return Recording


class MeRun(NamedTuple):
    theta: np.ndarray  # rad, at each communication point
    event_entries: int  # fmpy's enterEventMode calls
    indicators: np.ndarray  # (entries into Continuous-Time Mode, indicators): each row at one entry


def me_run(fmu, current) -> MeRun:
    """theta at the same points from fmpy's CVode at relative tolerance 1e-8 over the Model
    Exchange FMU, the current held over each step (a time event at each step's start), with
    the event entries and the indicators after each event."""
    n = len(current)
    rows = [(0.0, current[0])]
    for k in range(1, n):
        rows += [(k * STEP, current[k - 1]), (k * STEP, current[k])]
    rows.append((n * STEP, current[-1]))
    signal = np.array(rows, dtype=[("time", float), ("i_valve", float)])
    md = read_model_description(fmu)
    model_class = FMU2Model if md.fmiVersion == "2.0" else FMU3Model
    model = _recording(model_class)(md.numberOfEventIndicators, guid=md.guid, unzipDirectory=extract(fmu),
                                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="me")
    model.instantiate()
    result = simulate_fmu(fmu, fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-8, stop_time=n * STEP,
                          output_interval=STEP, input=signal, output=["theta"], apply_default_start_values=False,
                          start_values={"tau_ext": 0.0}, fmu_instance=model, model_description=md)
    model.freeInstance()
    points = np.arange(n + 1) * STEP
    # the last row at each point: after the time event there
    last = [np.nonzero(np.abs(result["time"] - t) < 1e-12)[0][-1] for t in points]
    return MeRun(result["theta"][last], model.event_entries, np.array(model.indicators))


def me_theta(fmu, current):
    """theta at the communication points of me_run."""
    return me_run(fmu, current).theta


def crossed(run: MeRun) -> set:
    """The labels of the switches whose indicator was seen on both sides over the run."""
    labels = [s.label for s in arm_switches.switches()]
    return {labels[k] for k in range(len(labels))
            if np.any(run.indicators[:, k] > 0.0) and np.any(run.indicators[:, k] < 0.0)}


def held(levels, n):
    """A current of n steps from {start time s: mA} (each level held from its time on)."""
    times = sorted(levels)
    return [next((levels[t] for t in reversed(times) if k * STEP >= t - 1e-12), 0.0) for k in range(n)]


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_me_follows_cs_on_small_pulses(fmu_dir, me_fmus, version):
    current = held({0.0: 0.0, 0.5: 2.0, 0.7: -2.0, 0.9: 0.0}, 400)
    gap = np.max(np.abs(me_theta(me_fmus[version], current) - cs_theta(fmu_dir / "HydraulicArm.fmu", current)))
    assert gap <= 1e-6  # measured 2.2e-8 rad (both versions)


@pytest.mark.slow
@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("scenario", ["sine", "step"])
def test_me_follows_cs_on_the_recorded_current_of_a_paper_scenario(fmu_dir, me_fmus, scenarios_dir, scenario, version):
    from orchestrator.core.simulation import simulate
    run = simulate(scenarios_dir / f"{scenario}.toml", fmu_dir=fmu_dir)
    current = list(run.result["controller.i_valve"][:-1])
    cs = cs_theta(fmu_dir / "HydraulicArm.fmu", current)
    assert np.array_equal(cs, run.result["plant.theta"])  # the open loop replays the closed loop's plant
    assert np.max(np.abs(me_theta(me_fmus[version], current) - cs)) <= 1e-6  # measured 1.4e-8 (sine), 5.0e-9 (step)


RELIEF_P1 = "inflows(q1, q2, y_dot, p1, p2): p1 > p_relief"
FLOOR_P1 = "pressure_rate(beta1, V1, inflow1, p1): p <= p_vapor"
FLOOR_P2 = "pressure_rate(beta2, V2, inflow2, p2): p <= p_vapor"


# Each run: the switches it must cross (an indicator that never changes sign there means the
# FMU does not report that switch), and a bound on fmpy's event entries: 199 are the current's
# time events; measured 223 (+40 mA), 215 (-60 mA), 248 (+-200 mA) with CVode at 1e-8, in both
# versions (tests/test_model_exchange.py's me_run). A chattering mode (the cavitation floor
# without its hold: 122 745 entries on +-200 mA) goes far past it.
@pytest.mark.slow
@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("levels, what, must_cross, max_entries", [
    ({0.2: 40.0}, "relief", {RELIEF_P1, FLOOR_P2}, 300),
    ({0.2: -60.0}, "the low end stop", {"x < 0.0", FLOOR_P1}, 300),
    ({0.2: 200.0, 0.6: -200.0}, "stops, relief and the cavitation floor",
     {"x < 0.0", "x > L0", "f_stop > 0.0", RELIEF_P1, FLOOR_P1, FLOOR_P2}, 300)])
def test_me_follows_cs_through_the_switches(fmu_dir, me_fmus, levels, what, must_cross, max_entries, version):
    current = held({0.0: 0.0, **levels}, 200)
    run = me_run(me_fmus[version], current)
    gap = np.max(np.abs(run.theta - cs_theta(fmu_dir / "HydraulicArm.fmu", current)))
    assert gap <= 1e-5, what  # measured 2.3e-6, 1.4e-6, 1.5e-6 rad
    assert must_cross <= crossed(run), f"{what}: never crossed {sorted(must_cross - crossed(run))}"
    assert run.event_entries <= max_entries, what


@pytest.mark.parametrize("version, folders", [("2.0", ("linux64", "aarch64-linux", "win64")),
                                              ("3.0", ("x86_64-linux", "aarch64-linux", "x86_64-windows"))])
def test_carries_the_binaries_and_kernels_of_every_platform(fmu_dir, me_fmus, version, folders):
    import zipfile
    with zipfile.ZipFile(me_fmus[version]) as me, zipfile.ZipFile(
            fmu_dir / ("fmi3" if version == "3.0" else "") / "HydraulicArm.fmu") as cs:
        binaries = {n.split("/")[1] for n in me.namelist() if n.startswith("binaries/") and n.count("/") == 2}
        kernels = {n.split("/")[-2] for n in me.namelist() if "/kernel/" in n}
        assert binaries == set(folders) == {n.split("/")[1] for n in cs.namelist() if n.startswith("binaries/") and n.count("/") == 2}
        assert kernels == {"x86_64-linux", "aarch64-linux", "x86_64-windows"}


def test_the_switches_still_answer_once_the_folder_they_were_imported_from_is_gone(tmp_path):
    """An FMU's packed plant_fmu, imported into this process from its extracted resources, stays
    in sys.modules after the extraction folder is removed (the store's clean-up): a later build
    that imports the ME slave in the same process (pythonfmu reads its variables that way) gets
    that copy, whose switches must not need its source file any more."""
    import importlib
    import shutil
    import sys

    package = tmp_path / "_vendored_switch_probe"
    shutil.copytree(Path(arm_switches.__file__).parent, package / "plant_fmu")
    (package / "__init__.py").write_text("")
    sys.path.insert(0, str(tmp_path))
    try:
        for name in ("plant_fmu.arm_model", "plant_fmu.arm_switches"):
            text = (package / (name.replace(".", "/") + ".py")).read_text()
            (package / (name.replace(".", "/") + ".py")).write_text(text.replace("from plant_fmu import", "from _vendored_switch_probe.plant_fmu import"))
        vendored = importlib.import_module("_vendored_switch_probe.plant_fmu.arm_switches")
        shutil.rmtree(package)
        assert vendored.switches() == arm_switches.switches()
    finally:
        sys.path.remove(str(tmp_path))
        for name in [n for n in sys.modules if n.startswith("_vendored_switch_probe")]:
            del sys.modules[name]


# --- the calls in the wrong state (docs/interop.md, "Model Exchange") ----------------------------
def test_calls_in_the_wrong_state_are_refused_and_the_getters_the_standard_allows_answer(me_fmus, capfd):
    """FMI 2.0 section 3.2.3's table: NewDiscreteStates only in Event Mode, CompletedIntegratorStep
    only in Continuous-Time Mode, the ME calls not before initialization; after fmi2Terminate the
    states, nominals, derivatives and event indicators may still be read, nothing else."""
    from fmpy.fmi1 import FMICallException
    md, model, vr, _ = _me_instance(me_fmus["2.0"], name="order")
    with pytest.raises(FMICallException):
        _get(model, "getDerivatives")  # Instantiated
    model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    model.exitInitializationMode()
    with pytest.raises(FMICallException):
        model.completedIntegratorStep()  # Event Mode
    model.newDiscreteStates()
    model.enterContinuousTimeMode()
    with pytest.raises(FMICallException):
        model.newDiscreteStates()  # Continuous-Time Mode
    x, dx = _get(model, "getContinuousStates"), _get(model, "getDerivatives")
    z = _get(model, "getEventIndicators", md.numberOfEventIndicators)
    model.terminate()
    assert _get(model, "getContinuousStates") == x and _get(model, "getDerivatives") == dx
    assert _get(model, "getEventIndicators", md.numberOfEventIndicators) == z
    assert _get(model, "getNominalsOfContinuousStates") == list(arm_model_exchange.NOMINALS)
    assert model.getReal([vr["theta"]])[0] == x[0]
    with pytest.raises(FMICallException):
        model.setContinuousStates((ctypes.c_double * 7)(*x), 7)  # not after terminate
    with pytest.raises(FMICallException):
        model.enterEventMode()
    model.freeInstance()
    text = "".join(capfd.readouterr())
    assert "fmi2GetDerivatives is not allowed now: the instance is not initialized" in text
    assert "fmi2CompletedIntegratorStep is not allowed now: the instance is in event mode" in text
    assert "fmi2NewDiscreteStates is not allowed now: the instance is in continuous-time mode" in text
    assert "fmi2SetContinuousStates is not allowed now: the instance is terminated" in text
    assert "fmi2EnterEventMode is not allowed now: the instance is terminated" in text


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_a_local_is_not_settable_and_the_message_says_so(me_fmus, version, capfd):
    md, model, vr, _ = _me_instance(me_fmus[version], version=version, name="local")
    from fmpy.fmi1 import FMICallException
    setter = model.setReal if version == "2.0" else model.setFloat64
    if version == "2.0":
        model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    with pytest.raises(FMICallException):
        setter([vr["der(theta)"]], [1.0])
    model.freeInstance()
    assert "der(theta) is a local: it cannot be set (1.0 rejected)" in "".join(capfd.readouterr())


def test_a_bad_parameter_fails_the_fmi3_exit_of_initialization_naming_it(me_fmus, capfd):
    from fmpy.fmi1 import FMICallException
    md, model, vr, _ = _me_instance(me_fmus["3.0"], version="3.0", name="bad3")
    model.enterInitializationMode()
    model.setFloat64([vr["beta_e"]], [-1.0])
    with pytest.raises(FMICallException):
        model.exitInitializationMode()
    model.freeInstance()
    assert "initialization failed: beta_e = -1.0: must be positive" in "".join(capfd.readouterr())


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_hydroarm_validate_smoke_tests_the_plant_as_model_exchange(me_fmus, version, monkeypatch):
    """`hydroarm validate` integrates one step of the ME plant through the master's integrator
    (orchestrator/exchange/validation.py): clean as built, and a failing step is its finding."""
    from orchestrator.core import model_exchange
    from orchestrator.exchange.validation import smoke_test_problems
    assert smoke_test_problems(me_fmus[version], "model-exchange") == []

    def failing(self, time_ref, step):
        raise model_exchange.IntegrationFailed("probe")
    monkeypatch.setattr(model_exchange.ModelExchangeIntegrator, "advance", failing)
    problems = smoke_test_problems(me_fmus[version], "model-exchange")
    assert len(problems) == 1 and problems[0].startswith("simulation smoke test failed (model-exchange): probe"), problems


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_states_indicators_and_nominals_answer_before_the_exit_of_initialization(me_fmus, version):
    """FMI 2.0 section 3.2.3 (and FMI 3.0's state machine): the nominals in Instantiated, the
    states and event indicators in Initialization Mode, equal to those right after the exit."""
    md, model, vr, _ = _me_instance(me_fmus[version], version=version, name="early")
    nz = md.numberOfEventIndicators
    get_dx = "getDerivatives" if version == "2.0" else "getContinuousStateDerivatives"
    get_x = "getContinuousStates"
    assert _get(model, "getNominalsOfContinuousStates") == list(arm_model_exchange.NOMINALS)
    if version == "2.0":
        model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    setter = model.setReal if version == "2.0" else model.setFloat64
    setter([vr["i_valve"], vr["theta0"]], [2.0, 20 * DEG])
    x_init, z_init = _get(model, get_x), _get(model, "getEventIndicators", nz)
    assert x_init[0] == pytest.approx(20 * DEG, rel=1e-15) and x_init[5:] == [0.0, 0.0]
    model.exitInitializationMode()
    assert _get(model, get_x) == x_init
    assert _get(model, "getEventIndicators", nz) == z_init
    assert len(_get(model, get_dx)) == 7
    model.terminate()
    model.freeInstance()
