"""Our FMUs through fmpy: validity, agreement with the pure modules, state rollback, bad input.

Every test runs on both builds of each FMU: FMI 2.0 (fmus/) and FMI 3.0 (fmus/fmi3/), through
the same master API (orchestrator.core.system.Component; FMU3MasterSlave gives FMI 3.0 the
FMI 2.0 method names), so the same numbers and statuses are asked of both."""
import math

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from orchestrator.core.system import Component, value_type
from plant_fmu import arm_model
from plant_fmu.arm_integration import ArmIntegrator

FMU_NAMES = ("HydraulicArm", "SlidingModeController", "PIDController", "Trajectory")


@pytest.fixture(params=["fmi2", "fmi3"])
def fmu_dir(request, fmu_dir):
    """The session's FMUs of one FMI version (conftest's fmu_dir holds FMI 2.0, its fmi3/ FMI 3.0)."""
    return fmu_dir if request.param == "fmi2" else fmu_dir / "fmi3"


def started(fmu_dir, name, values=None, instance=None):
    comp = Component.load(instance or name, fmu_dir / f"{name}.fmu")
    comp.instantiate(instance or name)
    comp.slave.setupExperiment(startTime=0.0)
    comp.set_start_values(values or {})
    comp.slave.enterInitializationMode()
    comp.slave.exitInitializationMode()
    return comp


def vr(comp, *names):
    return [comp.variables[n].valueReference for n in names]


@pytest.mark.parametrize("name", FMU_NAMES)
def test_a_built_fmu_has_the_mode_of_a_file_the_user_creates(fmu_dir, name):
    """Built under this process's umask (conftest), each FMU is 0666 less it, 0644 under 022:
    they were 0600, mkstemp's mode, unreadable to the group that shares them."""
    import os
    import stat

    umask = os.umask(0o077)
    os.umask(umask)
    assert stat.S_IMODE((fmu_dir / f"{name}.fmu").stat().st_mode) == 0o666 & ~umask


@pytest.mark.parametrize("name", FMU_NAMES)
def test_fmpy_validate_finds_no_problem(fmu_dir, name):
    assert validate_fmu(str(fmu_dir / f"{name}.fmu")) == []


@pytest.mark.parametrize("name", FMU_NAMES)
def test_model_description_is_complete(fmu_dir, name):
    md = read_model_description(str(fmu_dir / f"{name}.fmu"))
    assert md.unitDefinitions
    for var in md.modelVariables:
        assert var.description, var.name
        if value_type(var) == "Real":
            assert var.unit, var.name
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert len(md.outputs) == len(outputs) and md.initialUnknowns
    assert md.defaultExperiment is not None and float(md.defaultExperiment.stepSize) == 0.005
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    feedthrough = name.endswith("Controller")
    for unknown in md.outputs:
        assert bool(unknown.dependencies) == feedthrough, unknown.variable.name


def test_plant_fmu_matches_pure_module(fmu_dir):
    from plant_fmu import arm_model
    from plant_fmu.arm_integration import ArmIntegrator

    comp = started(fmu_dir, "HydraulicArm")
    arm = ArmIntegrator(arm_model.default_parameters())
    try:
        outs = vr(comp, "theta", "omega", "p1", "p2", "x_spool")
        for k in range(100):
            i = 5.0 * math.sin(0.1 * k)
            comp.slave.setReal(vr(comp, "i_valve"), [i])
            comp.slave.doStep(k * 0.005, 0.005)
            arm.advance(0.005, i, 0.0)
            assert comp.slave.getReal(outs) == list(arm.state)
    finally:
        comp.free()


def test_state_rollback_reproduces_bit_for_bit(fmu_dir):
    comp = started(fmu_dir, "HydraulicArm")
    try:
        s = comp.slave
        outs = vr(comp, "theta", "omega", "p1", "p2", "x_spool", "q1", "cavitation_time")
        s.setReal(vr(comp, "i_valve"), [3.0])
        for k in range(10):
            s.doStep(k * 0.005, 0.005)
        state = s.getFMUstate()
        s.doStep(0.05, 0.005)
        first = s.getReal(outs)
        s.setReal(vr(comp, "i_valve"), [-7.0])
        s.doStep(0.055, 0.005)
        assert s.getReal(outs) != first
        s.setFMUstate(state)
        s.setReal(vr(comp, "i_valve"), [3.0])
        s.doStep(0.05, 0.005)
        assert s.getReal(outs) == first
        # and through serialization
        blob = s.serializeFMUstate(state)
        s.doStep(0.055, 0.005)
        restored = s.deSerializeFMUstate(blob)
        s.setFMUstate(restored)
        s.doStep(0.05, 0.005)
        assert s.getReal(outs) == first
        s.freeFMUstate(state)
        s.freeFMUstate(restored)
    finally:
        comp.free()


def test_controller_state_rollback(fmu_dir):
    comp = started(fmu_dir, "SlidingModeController")
    try:
        s = comp.slave
        ins = vr(comp, "theta_ref", "theta", "p1", "p2")
        out = vr(comp, "i_valve", "s")
        s.setReal(ins, [0.4, 0.3, 2e7, 3e7])
        s.doStep(0.0, 0.005)
        state = s.getFMUstate()
        s.setReal(ins, [0.4, 0.31, 1.9e7, 3e7])
        first = s.getReal(out)
        s.doStep(0.005, 0.005)
        after = s.getReal(out)
        s.setFMUstate(state)
        s.setReal(ins, [0.4, 0.31, 1.9e7, 3e7])
        assert s.getReal(out) == first
        s.doStep(0.005, 0.005)
        assert s.getReal(out) == after
    finally:
        comp.free()


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_fmi2error_and_keeps_value(fmu_dir, value, caplog):
    comp = started(fmu_dir, "HydraulicArm")
    try:
        with pytest.raises(FMICallException) as info:
            comp.slave.setReal(vr(comp, "i_valve"), [value])
        assert info.value.status == 3  # fmi2Error, not fmi2Fatal
        assert "i_valve" in comp.last_error and repr(value) in comp.last_error
        assert comp.slave.getReal(vr(comp, "i_valve")) == [0.0]
        comp.slave.doStep(0.0, 0.005)  # the instance is still usable
        assert all(map(math.isfinite, comp.slave.getReal(vr(comp, "theta", "p1"))))
    finally:
        comp.free()


@pytest.mark.parametrize("name,value", [("m", -1.0), ("L", 0.0), ("A2", -1e-3), ("V0", 0.0), ("beta_e", -1.0),
                                        ("tau_v", 0.0), ("Ps", -5.0), ("theta0", math.radians(-60.0)),
                                        ("air_fraction", 1.5), ("air_polytropic_index", -1.0), ("relief_ratio", -0.5),
                                        ("relief_capacity", -1.0)])
def test_bad_parameter_is_fmi2error_naming_it(fmu_dir, name, value):
    comp = Component.load("bad", fmu_dir / "HydraulicArm.fmu")
    comp.instantiate("bad")
    try:
        comp.slave.setupExperiment(startTime=0.0)
        comp.set_start_values({name: value})
        comp.slave.enterInitializationMode()
        with pytest.raises(FMICallException) as info:
            comp.slave.exitInitializationMode()
        assert info.value.status == 3
        assert name in comp.last_error and repr(value) in comp.last_error
        with pytest.raises(FMICallException) as info:
            comp.slave.doStep(0.0, 0.005)
        assert info.value.status == 3
    finally:
        comp.free()


def test_controller_rejects_wrong_step_size(fmu_dir):
    comp = started(fmu_dir, "PIDController")
    try:
        with pytest.raises(FMICallException) as info:
            comp.slave.doStep(0.0, 0.001)
        assert info.value.status == 3 and "Tc" in comp.last_error
    finally:
        comp.free()


def test_every_controller_runs_its_own_law_in_one_process(fmu_dir):
    """pythonfmu shares sys.modules per process: both controllers loaded side by side must
    still give the currents of their own pure laws."""
    from controller_fmu import pid_law, sliding_mode_law
    from controller_fmu.controller_interface import SampledController

    ref, meas = (0.4, 0.1, 0.0, 0.0), (0.3, 0.0, 2e7, 3e7)
    comps = {name: started(fmu_dir, name) for name in ("SlidingModeController", "PIDController")}
    try:
        got = {}
        for name, comp in comps.items():
            comp.slave.setReal(vr(comp, "theta_ref", "omega_ref", "alpha_ref", "jerk_ref", "theta", "omega", "p1", "p2"), list(ref + meas))
            comp.slave.doStep(0.0, 0.005)  # predictive timing: the current for the next period
            got[name] = comp.slave.getReal(vr(comp, "i_valve"))[0]
        expected = {}
        for name, law in (("SlidingModeController", sliding_mode_law.SlidingModeController), ("PIDController", pid_law.PIDController)):
            params = {spec.name: spec.start for spec in law.PARAMETERS}
            ctrl = SampledController(law(params, 0.005), 200.0, "measured")
            ctrl.advance(ref, *meas)
            expected[name] = ctrl.command(ref, *meas)[0]
        assert got == pytest.approx(expected, rel=1e-12)
        assert got["SlidingModeController"] != pytest.approx(got["PIDController"])
    finally:
        for comp in comps.values():
            comp.free()


def test_trajectory_outputs_are_analytic(fmu_dir):
    from trajectory_fmu import trajectory_shapes

    comp = started(fmu_dir, "Trajectory", {"shape": "septic", "duration": 2.0})
    params = trajectory_shapes.default_parameters()
    params.update(shape="septic", duration=2.0)
    ref = trajectory_shapes.make_reference(params)
    try:
        for k in range(50):
            comp.slave.doStep(k * 0.02, 0.02)
            got = comp.slave.getReal(vr(comp, "theta_ref", "omega_ref", "alpha_ref", "jerk_ref"))
            assert got == pytest.approx(list(ref((k + 1) * 0.02)), rel=1e-12, abs=1e-15)
    finally:
        comp.free()


@pytest.mark.parametrize("name", FMU_NAMES)
def test_reset_returns_to_the_instantiated_state(fmu_dir, name):
    """fmi2Reset, then the same initialization and steps, give the same outputs."""
    comp = Component.load(name, fmu_dir / f"{name}.fmu")
    comp.instantiate(name)
    outs = [v.valueReference for v in comp.outputs if value_type(v) == "Real"]

    def run():
        comp.slave.setupExperiment(startTime=0.0)
        comp.slave.enterInitializationMode()
        comp.slave.exitInitializationMode()
        for k in range(10):
            comp.slave.doStep(k * 0.005, 0.005)
        return comp.slave.getReal(outs)

    try:
        first = run()
        comp.slave.reset()
        assert run() == first
    finally:
        comp.free()


def test_tunable_payload_changes_the_dynamics_and_fixed_parameters_refuse(fmu_dir):
    comps = [started(fmu_dir, "HydraulicArm", instance=f"arm{k}") for k in range(2)]
    try:
        a, b = (c.slave for c in comps)
        b.setReal(vr(comps[1], "M"), [40.0])  # tunable after initialization
        for k in range(20):
            a.doStep(k * 0.005, 0.005)
            b.doStep(k * 0.005, 0.005)
        assert b.getReal(vr(comps[1], "theta")) != a.getReal(vr(comps[0], "theta"))
        with pytest.raises(FMICallException) as info:
            b.setReal(vr(comps[1], "L"), [3.0])
        assert info.value.status == 3 and "fixed" in comps[1].last_error
        with pytest.raises(FMICallException):
            b.setReal(vr(comps[1], "M"), [-1.0])
        assert b.getReal(vr(comps[1], "M", "L")) == [40.0, 2.0]
    finally:
        for c in comps:
            c.free()


def test_relief_flow_and_time_are_published(fmu_dir):
    """A relief setting below the initial rod pressure (relief_ratio = 0.8: 252 bar, p2_0 = 300
    bar) and a slow valve (relief_capacity = 1e-5: k = 1e-5 * 2.587917e-2 m3/s / 25.2e5 Pa =
    1.026951e-13 m3/(s.Pa), V2 / (beta k) = 0.65 s, so p2 stays above the setting): every 5 ms step
    relieves throughout, relief_time counts it, q_relief = k (p2 - 252e5)."""
    comp = started(fmu_dir, "HydraulicArm", {"relief_ratio": 0.8, "relief_capacity": 1e-5})
    try:
        s = comp.slave
        for k in range(3):
            s.doStep(k * 0.005, 0.005)
            p1, p2, q_relief, relief_time = s.getReal(vr(comp, "p1", "p2", "q_relief", "relief_time"))
            assert p1 < 252e5 < p2
            assert q_relief == pytest.approx(1.026951e-13 * (p2 - 252e5), rel=1e-6)
            assert relief_time == pytest.approx(0.005 * (k + 1), rel=1e-12)
    finally:
        comp.free()
    # A relief that opens and closes inside one 5 ms step (p2_0 = 360 bar, the default valve:
    # 13.5e5 Pa over the setting relaxes in V2 / (beta k) = 1e-3 / (15e9 * 7.468737e-9) = 8.9 us, and
    # the arm's motion takes p2 below it before the step ends): the step's relief_time is the part
    # of it spent relieving, as the plant's own integrator located it, neither 0 nor the whole step.
    comp = started(fmu_dir, "HydraulicArm", {"p2_0": 360e5})
    try:
        comp.slave.doStep(0.0, 0.005)
        p2, relief_time = comp.slave.getReal(vr(comp, "p2", "relief_time"))
        assert p2 < 346.5e5 and 0.0 < relief_time < 0.005
        arm = ArmIntegrator({**arm_model.default_parameters(), "p2_0": 360e5})
        arm.advance(0.005, 0.0, 0.0)
        assert relief_time == arm.last_relief_time
    finally:
        comp.free()
    # The defaults on the same start: nothing reaches 346.5 bar, no relief.
    comp = started(fmu_dir, "HydraulicArm")
    try:
        for k in range(3):
            comp.slave.doStep(k * 0.005, 0.005)
        assert comp.slave.getReal(vr(comp, "q_relief", "relief_time")) == [0.0, 0.0]
    finally:
        comp.free()
