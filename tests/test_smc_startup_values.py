"""The SMC's start-up blend and reference-acceleration drift against hand-worked values (issue 14).

What tests/test_control_laws.py does not pin already: the quintic blend of docs/controller.md
section 7, q(u) = 1 - 10u^3 + 15u^4 - 6u^5, at its midpoint and its jerk at the start; the
controller's bookkeeping of the blend (the errors of its first sample, held; a restart with the
angle error only where the reference leaves its own one-period extrapolation by more than
REFERENCE_JUMP); and accel_model = reference, whose drift takes the arm on the reference's
acceleration plus the gravity difference, so that on the plant's own equations
ds/dt = -K sw(s) + w1 (omega' - that acceleration). Milliseconds, no FMU.
"""
import math

import pytest

from controller_fmu import sliding_mode_law, startup_profiles
from controller_fmu.controller_interface import extrapolate_reference
from plant_fmu import arm_model
from test_smc_law_values import MEAS, REF, TC, int_e1_for, plant_without_friction, sliding_rate_on_the_plant, smc, switching

T_BLEND = 0.3  # s


def test_startup_offset_midpoint_and_initial_jerk():
    """q(1/2) = 1/2, so delta(t_blend/2) = (e0 + e0_dot t_blend/2) / 2; q'''(0) = -60/t_blend^3."""
    e0, e0_dot = 0.1, -0.4
    middle = startup_profiles.startup_offset(T_BLEND / 2.0, T_BLEND, e0, e0_dot)
    assert middle[0] == pytest.approx(0.5 * (e0 + e0_dot * T_BLEND / 2.0), rel=1e-12)
    # delta''' = 3 e0_dot q'' + a q''' with q''(1/2) = 0 and q'''(1/2) = (-60 + 180 - 90) / t_blend^3
    assert middle[3] == pytest.approx((e0 + e0_dot * T_BLEND / 2.0) * 30.0 / T_BLEND ** 3, rel=1e-12)
    start = startup_profiles.startup_offset(0.0, T_BLEND, e0, e0_dot)
    assert start[3] == pytest.approx(-60.0 * e0 / T_BLEND ** 3, rel=1e-12)


def blending_controller():
    return sliding_mode_law.SlidingModeController(smc(startup="quintic", t_blend=T_BLEND), TC)


def test_blend_starts_from_the_first_samples_errors_and_holds_them():
    ctrl = blending_controller()
    _, out = ctrl.compute(REF, MEAS)
    assert out["e1"] == pytest.approx(0.0, abs=1e-15)  # the law starts on the measured angle
    ctrl.advance(REF, MEAS, 0.0, 0.0)
    e0, e0_dot = MEAS[0] - REF[0], MEAS[1] - REF[1]
    assert (ctrl.state.e0, ctrl.state.e0_dot, ctrl.state.t0) == pytest.approx((e0, e0_dot, 0.0), rel=1e-12, abs=1e-15)
    assert ctrl.state.theta_ref_next == pytest.approx(extrapolate_reference(REF, TC)[0], rel=1e-15)
    # the next sample on the reference's own course: the blend of the first errors at t = Tc
    ref = extrapolate_reference(REF, TC)
    meas = (MEAS[0] + 0.002, MEAS[1], MEAS[2], MEAS[3])
    _, out = ctrl.compute(ref, meas)
    offset = startup_profiles.startup_offset(TC, T_BLEND, e0, e0_dot)
    assert out["e1"] == pytest.approx(meas[0] - (ref[0] + offset[0]), rel=1e-12)
    ctrl.advance(ref, meas, 0.0, 0.0)
    assert (ctrl.state.e0, ctrl.state.e0_dot, ctrl.state.t0) == pytest.approx((e0, e0_dot, 0.0), rel=1e-12, abs=1e-15)  # held


@pytest.mark.parametrize("jump, restarts", [(0.01, True), (-2e-6, True), (0.5e-6, False)])
def test_blend_restarts_where_the_reference_leaves_its_extrapolation(jump, restarts):
    """A jump of the reference's angle by more than REFERENCE_JUMP (1e-6 rad) against the
    previous sample's extrapolation restarts the blend at that sample, with the angle error only."""
    ctrl = blending_controller()
    ctrl.advance(REF, MEAS, 0.0, 0.0)
    ref = extrapolate_reference(REF, TC)
    ref = (ref[0] + jump,) + ref[1:]
    _, out = ctrl.compute(ref, MEAS)
    ctrl.advance(ref, MEAS, 0.0, 0.0)
    if restarts:
        assert out["e1"] == pytest.approx(0.0, abs=1e-15)  # restarted on the measured angle
        assert (ctrl.state.e0, ctrl.state.e0_dot, ctrl.state.t0) == pytest.approx((MEAS[0] - ref[0], 0.0, TC), rel=1e-12, abs=1e-15)
    else:
        assert (ctrl.state.e0, ctrl.state.e0_dot, ctrl.state.t0) == pytest.approx((MEAS[0] - REF[0], MEAS[1] - REF[1], 0.0), rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("s_target", [-250.0, -40.0, 30.0, 150.0])
@pytest.mark.parametrize("tau", [0.0, -150.0])
def test_reference_acceleration_drift_on_the_plant(s_target, tau):
    """accel_model = reference: the drift's arm acceleration is alpha_d + C2 (cos theta_d - cos theta)/C1,
    so on the plant's equations ds/dt + K sw(s) is w1 times the plant's acceleration less that."""
    p = smc(accel_model="reference", Pr=3e5)
    int_e3 = 2e4
    integrals = (int_e1_for(p, REF, MEAS, int_e3, tau, s_target), int_e3)
    i, _, out = sliding_mode_law.make_law(p, TC)(REF, MEAS, integrals, 0.0, False, tau)
    assert out["s"] == pytest.approx(s_target, abs=1e-9)
    C1 = (p["M"] + p["m"] / 3.0) * p["L"] ** 2
    C2 = (p["M"] + p["m"] / 2.0) * p["g"] * p["L"]
    state = tuple(MEAS) + (p["K_I"] * i,)
    omega_dot = arm_model.make_derivatives(plant_without_friction(p))(state, i, tau)[1]
    assumed = REF[2] + C2 * (math.cos(REF[0]) - math.cos(MEAS[0])) / C1
    ds_dt = sliding_rate_on_the_plant(p, REF, MEAS, i, tau)
    assert ds_dt + p["K"] * switching(p, s_target) == pytest.approx(p["w1"] * (omega_dot - assumed), abs=1e-3)
    assert abs(omega_dot - assumed) > 1.0  # the two models differ here: the check has teeth


@pytest.mark.parametrize("name, value, message", [
    ("accel_model", "measured", "accel_model = 'measured': must be one of reference, pressure"),
    ("t_blend", -0.1, "t_blend = -0.1: must not be negative"),
])
def test_new_parameters_are_checked_with_their_message(name, value, message):
    from slave_support.specs import ParameterError

    with pytest.raises(ParameterError) as info:
        sliding_mode_law.validate_parameters(smc(**{name: value}))
    assert str(info.value) == message


def test_a_reference_exactly_at_the_jump_threshold_does_not_restart_the_blend():
    """'More than REFERENCE_JUMP': a reference 1e-6 rad (exactly, in floating point) from the
    previous extrapolation keeps the blend in force."""
    ctrl = blending_controller()
    e0, e0_dot = 0.02, -0.1
    ctrl.state = ctrl.state._replace(samples=1.0, e0=e0, e0_dot=e0_dot)
    ref = (startup_profiles.REFERENCE_JUMP, 0.0, 0.0, 0.0)
    assert ref[0] - ctrl.state.theta_ref_next == startup_profiles.REFERENCE_JUMP
    ctrl.advance(ref, MEAS, 0.0, 0.0)
    assert (ctrl.state.e0, ctrl.state.e0_dot, ctrl.state.t0) == (e0, e0_dot, 0.0)


def test_the_pressure_limited_start_takes_up_the_arms_measured_acceleration():
    """The paper's initial state (15 deg, p1 200 bar, p2 300 bar, at rest) against a reference at
    30 deg that accelerates at 2 rad/s2 (jerk 5 rad/s3): the load pressure already accelerates the
    arm, by hand (A1 = 2e-3, A2 = 1e-3 m2; J = l l0 sin(theta + alpha) / y with
    y^2 = l^2 + l0^2 - 2 l l0 cos(theta + alpha); C1 = (22 + 20/3) 2^2 = 114.667 kg.m2,
    C2 = 32 9.81 2 = 627.84 N.m): (J (A1 p1 - A2 p2) - C2 cos 15 deg) / C1 = 37.33 rad/s2, so the
    offset starts at a0 = 37.33 - 2. The plan starts from it, so that the law does not first take
    away the acceleration it then needs; the law tracks the reference plus that plan's offset on
    the samples after; a later jump of the reference starts from rest in acceleration (a0 = 0),
    as it does in velocity."""
    l, l0, alpha = 0.98, 0.85, math.radians(100.0)
    theta = math.radians(15.0)
    y = math.sqrt(l * l + l0 * l0 - 2.0 * l * l0 * math.cos(theta + alpha))
    J = l * l0 * math.sin(theta + alpha) / y
    arm = (J * (2e-3 * 200e5 - 1e-3 * 300e5) - 627.84 * math.cos(theta)) / ((22.0 + 20.0 / 3.0) * 4.0)
    assert arm == pytest.approx(37.33, abs=0.01)
    a0 = arm - 2.0
    ctrl = sliding_mode_law.SlidingModeController(smc(), TC)
    ref, meas = (math.radians(30.0), 0.0, 2.0, 5.0), (theta, 0.0, 200e5, 300e5)
    ctrl.compute(ref, meas)
    predicted = ctrl.advance(ref, meas, 0.0, 0.0)
    assert ctrl.state.a0 == pytest.approx(a0, rel=1e-9)
    plan = ctrl.startup_move.plan[1]
    assert plan[0][4] == pytest.approx(a0, rel=1e-9)  # the first segment's acceleration starts at a0
    assert startup_profiles.pressure_limited_offset(0.0, plan)[:3] == pytest.approx((theta - ref[0], 0.0, a0), rel=1e-12)
    # The predicted changes of both chambers over the period are kept for the bulk-modulus estimate.
    assert (ctrl.state.dp1_pred, ctrl.state.dp2_pred) == pytest.approx((predicted[2] - meas[2], predicted[3] - meas[3]), rel=1e-12)
    # The next samples track the reference plus the plan's offset, with the a0 held in the state.
    for k in range(1, 5):
        ref_k = extrapolate_reference(ref, k * TC)
        meas_k = (theta + 0.001 * k, 0.01 * k, 150e5, 200e5)
        _, out = ctrl.compute(ref_k, meas_k)
        offset = startup_profiles.pressure_limited_offset(k * TC, plan)
        assert out["e1"] == pytest.approx(meas_k[0] - (ref_k[0] + offset[0]), rel=1e-12)
        ctrl.advance(ref_k, meas_k, 0.0, 0.0)
        assert ctrl.state.a0 == pytest.approx(a0, rel=1e-12)
    jumped = (extrapolate_reference(ref, 5 * TC)[0] + 0.05, 0.0, 0.0, 0.0)
    ctrl.compute(jumped, meas)
    ctrl.advance(jumped, meas, 0.0, 0.0)
    assert ctrl.state.e0_dot == 0.0 and ctrl.state.a0 == 0.0
