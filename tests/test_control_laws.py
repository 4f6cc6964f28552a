"""Pure-module tests of the control laws (no FMI): sliding_mode_law and pid_law."""
import functools
import math

import numpy as np
import pytest

from controller_fmu import pid_law, sliding_mode_law, smc_gain_rule, startup_profiles
from controller_fmu.controller_interface import SampledController
from bench.monolithic import simulate_monolithic
from known_losses import known_loss
from plant_fmu import arm_model

DEG = math.pi / 180.0


def smc(**overrides):
    """The SMC's defaults with the gains the rule gives at the model's beta_e written out (the
    value tests check the law for given gains; tests/test_smc_gain_rule.py checks the rule)."""
    params = sliding_mode_law.default_parameters()
    params.update(overrides)
    return smc_gain_rule.resolve_gains(params, params["beta_e"], 0.005)


def _equivalent_only(Tc, **controller):
    """The paper's law alone: same-instant timing, no torque estimate, its acceleration model (the
    measured load pressure), no start-up blend."""
    return simulate_monolithic(0.02, Tc, law="smc", plant={"tau_v": 1e-5, "b1": 0.0, "b2": 0.0},
                               controller=smc(**dict(sliding_mode_law.PAPER_GAINS, K=1e-12, valve_model="static",
                                                     integrator_init="surface", tau_obs=0.0, beta_adaptation=0.0,
                                                     accel_model="pressure", startup="none", **controller)),
                               trajectory={"shape": "sine"}, timing="same_instant")


def test_equivalent_control_holds_the_surface():
    """Near-continuous sampling, near-ideal valve, static valve model, no friction, K = 0: I_eq
    alone keeps ds/dt ~ 0, so s stays near its initial value 0 (integrator_init = surface).

    What is left is the sampled-data error of holding I_eq over Tc while the fast hydraulics move:
    it vanishes with Tc (measured max |s| 6.4 at Tc = 1e-4 s, 2.2 at 2e-5 s over 0.02 s; 21 with beta_e x2)."""
    scale = sliding_mode_law.PAPER_GAINS["w2"] * 7.5 * DEG  # 82: w2 |e1(0)|, the size of the terms that make up s
    coarse = np.max(np.abs(_equivalent_only(1e-4)["s"]))
    fine = np.max(np.abs(_equivalent_only(2e-5)["s"]))
    assert _equivalent_only(1e-4)["s"][0] == pytest.approx(0.0, abs=1e-9)
    assert coarse < 0.08 * scale
    assert fine < 0.03 * scale
    assert fine < 0.5 * coarse  # converges with the sample period
    # A wrong equivalent control (controller beta_e x2) does not hold the surface.
    bad = np.max(np.abs(_equivalent_only(2e-5, beta_e=30e9)["s"]))
    assert bad > 5 * fine


def test_switching_function_values():
    """The switching functions at s = phi/2 and 3 phi: sat 0.5 then 1, tanh(0.5) then tanh(3)."""
    for name, expected in (("sat", (0.5, 1.0)), ("tanh", (math.tanh(0.5), math.tanh(3.0))), ("sign", (1.0, 1.0))):
        ctrl = sliding_mode_law.SlidingModeController(smc(switching=name, K=1e4, phi=100.0), 0.005)
        ref = (20.0 * DEG, 0.0, 0.0, 0.0)
        ratios = []
        for target in (50.0, 300.0):
            ctrl.state = ctrl.state._replace(int_e1=0.0, samples=1.0, theta_ref_next=20.0 * DEG)
            _, out0 = ctrl.compute(ref, (20.0 * DEG, 0.0, 150e5, 150e5))
            # Shift s by the int_e1 term: s = ... + lam w2 int_e1 (s > 0 side, one flow direction).
            p = ctrl.params
            int_e1 = (target - out0["s"]) / (p["lam"] * p["w2"])
            ctrl.state = ctrl.state._replace(int_e1=int_e1, samples=1.0, theta_ref_next=20.0 * DEG)
            _, out = ctrl.compute(ref, (20.0 * DEG, 0.0, 150e5, 150e5))
            assert out["s"] == pytest.approx(target)
            ratios.append(out["i_sw"])
        # b is evaluated for the flow direction of v; at these points v < 0 for both.
        assert ratios[0] / ratios[1] == pytest.approx(expected[0] / expected[1], rel=1e-9)
        assert ratios[1] < 0.0  # opposes s


def pid(**overrides):
    """The PID's defaults with its gains given (gain_rule = given): the value tests check the law
    for the gains it is handed; tests/test_gain_rules.py checks the rule."""
    params = pid_law.default_parameters()
    params.update(gain_rule="given", Kp=700.0, Ki=5600.0)
    params.update(overrides)
    return params


def run_pid_saturated(anti_windup, n=400):
    """A PID driven with a large constant error and a saturation of +-10 mA via SampledController."""
    law = pid_law.PIDController(pid(Kp=100.0, Ki=1000.0, Kd=0.0, anti_windup=anti_windup, Tt=0.05), 0.005)
    ctrl = SampledController(law, 10.0, "measured", "same_instant")
    ref = (30.0 * DEG, 0.0, 0.0, 0.0)
    for _ in range(n):
        ctrl.advance(ref, 15.0 * DEG, 0.0, 150e5, 150e5)
    return law.state[0]


def test_pid_anti_windup():
    wound = run_pid_saturated("none")
    back = run_pid_saturated("back_calculation")
    clamp = run_pid_saturated("clamping")
    # Without anti-windup the integral grows as Ki e t = 1000 * 0.26 * 2 s = 524 mA.
    assert wound == pytest.approx(1000.0 * 15.0 * DEG * 400 * 0.005, rel=1e-9)
    # Back-calculation settles where Ki e = (i - i_sat) / Tt: i_i = 10 - Kp e + Tt Ki e.
    e = 15.0 * DEG
    assert back == pytest.approx(10.0 - 100.0 * e + 0.05 * 1000.0 * e, rel=1e-3)
    assert abs(back) < 0.05 * wound
    # Clamping freezes the integral at the first saturated sample (here zero).
    assert clamp == 0.0


def test_pid_anti_windup_recovers_faster():
    """After a saturated phase the error changes sign: the wound-up PID keeps pushing longer."""
    def push_then_reverse(mode):
        law = pid_law.PIDController(pid(Kp=100.0, Ki=1000.0, Kd=0.0, anti_windup=mode), 0.005)
        ctrl = SampledController(law, 10.0, "measured", "same_instant")
        for _ in range(200):
            ctrl.advance((30.0 * DEG, 0.0, 0.0, 0.0), 15.0 * DEG, 0.0, 150e5, 150e5)
        i, _ = ctrl.command((30.0 * DEG, 0.0, 0.0, 0.0), 30.5 * DEG, 0.0, 150e5, 150e5)
        return i
    assert push_then_reverse("back_calculation") < 5.0
    assert push_then_reverse("none") == 10.0


def test_pid_derivative_filter():
    """A unit ramp of -theta: the filtered derivative approaches the slope as 1 - a^k."""
    Tc, tau = 0.005, 0.02
    law = pid_law.PIDController(pid(Kp=0.0, Ki=0.0, Kd=1.0, tau_d=tau, derivative_on="measurement"), Tc)
    a = tau / (tau + Tc)
    slope = -1.0  # theta decreasing at 1 rad/s, so -theta rises at +1 rad/s
    ds = []
    for k in range(30):
        meas = (slope * k * Tc, 0.0, 0.0, 0.0)
        i, out = law.compute((0.0, 0.0, 0.0, 0.0), meas)
        ds.append(out["i_d"])
        law.advance((0.0, 0.0, 0.0, 0.0), meas, i)
    assert ds[0] == 0.0  # no derivative on the first sample
    for k in range(1, 30):
        assert ds[k] == pytest.approx(1.0 - a ** k, rel=1e-9)
    # tau_d = 0: the plain backward difference
    law0 = pid_law.PIDController(pid(Kp=0.0, Ki=0.0, Kd=1.0, tau_d=0.0), Tc)
    law0.advance((0.0,) * 4, (0.0, 0.0, 0.0, 0.0), 0.0)
    _, out = law0.compute((0.0,) * 4, (-Tc, 0.0, 0.0, 0.0))
    assert out["i_d"] == pytest.approx(1.0)


def test_pid_derivative_on_measurement_has_no_kick():
    Tc = 0.005
    for on, kicks in (("measurement", False), ("error", True)):
        law = pid_law.PIDController(pid(Kp=0.0, Ki=0.0, Kd=1.0, tau_d=0.01, derivative_on=on), Tc)
        law.advance((0.0,) * 4, (0.0, 0.0, 0.0, 0.0), 0.0)
        _, out = law.compute((0.1, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))  # reference step
        assert (abs(out["i_d"]) > 1.0) == kicks


def test_pid_compute_changes_nothing_and_state_roundtrip():
    law = pid_law.PIDController(pid(Kpf=1e-6, tau_hp=0.05, t_lead=0.0075), 0.005)
    ref, meas = (0.3, 0.2, 0.0, 0.0), (0.25, 0.1, 100e5, 150e5)
    law.advance(ref, meas, 50.0)
    saved = law.state
    meas = (0.26, 0.1, 105e5, 150e5)
    i1, o1 = law.compute(ref, meas)
    i2, o2 = law.compute(ref, meas)
    assert law.state == saved and i1 == i2 and o1 == o2
    assert o1["i_ff"] > 0.0 and o1["i_pf"] != 0.0  # every term is in play (tests/test_pid_and_interface_values.py has their values)
    assert i1 == pytest.approx(o1["i_p"] + o1["i_i"] + o1["i_d"] + o1["i_ff"] + o1["i_pf"])
    other = pid_law.PIDController(pid(Kpf=1e-6, tau_hp=0.05, t_lead=0.0075), 0.005)
    other.state = saved
    assert other.compute(ref, meas) == (i1, o1)
    assert all(isinstance(v, float) for v in saved)


def test_pid_rejects_tracking_time_below_sample_period():
    with pytest.raises(ValueError):
        pid_law.PIDController(pid(Tt=0.001), 0.005)


def test_smc_sine_closed_loop():
    """Defaults, the paper's sine, 2 s: max error after 0.5 s 0.00125 deg, peak current 25.6 mA
    (15e9; measured on commit f516e76 with this very simulate_monolithic call)."""
    r = simulate_monolithic(2.0, 0.005, law="smc", trajectory={"shape": "sine"})
    e = np.abs(r["theta"] - r["theta_ref"]) / DEG
    assert np.max(e[r["time"] > 0.5]) < 0.015
    assert np.max(np.abs(r["i_valve"])) < 100.0


def test_pid_step_closed_loop():
    """PID defaults with its gains fixed (beta_adaptation 0: its rule for the soft end of oil,
    K_v = 5 1/s, Kp 108.7 mA/rad), the paper's
    step on the nominal plant. The P loop closes the 15 deg as e0 exp(-K_v t): by 1 s the error is
    inside the integral's window, 0.825 deg (measured 0.105 deg over [1, 1.5] s), and it keeps
    settling (measured 0.0317 deg over [2.5, 3] s, against 0.105). The current stays below
    Kp e0 = 108.7 x 0.2618 = 28.5 mA (measured 27.6; the rate limit and braking curve are not
    reached at this gain), no chamber below 10 bar (measured 20.0 bar), no relief."""
    r = simulate_monolithic(3.0, 0.005, law="pid", controller={"beta_adaptation": 0.0}, trajectory={"shape": "step"})
    t, e = r["time"], np.abs(r["theta"] - r["theta_ref"]) / DEG
    assert np.max(np.abs(r["i_valve"])) < 108.7 * 15.0 * DEG
    assert np.max(e[t >= 1.0]) < 0.825
    assert np.max(e[t >= 2.5]) < 0.5 * np.max(e[(t >= 1.0) & (t < 1.5)])
    assert min(r["p1"].min(), r["p2"].min()) > 10e5
    assert max(r["p1"].max(), r["p2"].max()) < 346.5e5


UNSEEN_POINTS = (0, 2)  # of bench.real_oil_envelope.latin_hypercube(30, 1812): no PID choice was made on them


@functools.lru_cache(maxsize=None)
def _pid_on_unseen_point(point, shape):
    from bench.real_oil_envelope import latin_hypercube

    plant = latin_hypercube(30, 1812)[point]
    stop = 10.0 if shape == "sine" else 5.0
    return simulate_monolithic(stop, 0.005, law="pid", plant=plant, trajectory={"shape": shape})


def _lowest_pressure(r):
    return min(r["p1"].min(), r["p2"].min())


@pytest.mark.parametrize("point", UNSEEN_POINTS)
@pytest.mark.parametrize("shape", ["sine", "step"])
def test_pid_defaults_on_real_oil_points_nobody_tuned_on(point, shape):
    """Issue 26: the PID at its defaults (gains scheduled on its bulk-modulus estimate) stable, no
    cavitation, no relief, on two points of the test's own draw (docs/controller.md 7.4 names the
    points the rule's choices were made on): point 0 (beta_e 9.51e9, M 31.9 kg, b1 3.31, air
    0.80 %), point 2 (1.04e9, M 12.0 kg, b1 0.24, air 0.20 %). Stable: max |e| over the last period
    at most 1.2x the one from 2 s (a period: the sine's 4 s; the step's hold, 1 s); measured ratios
    sine 1.000 / 0.998, step 0.000 / 0.252. Lowest chamber pressure measured 12.7 / 34.3 bar (sine),
    6.2 / 29.9 bar (step: above the vapour floor, -1 bar; the 10 bar margin is the test below);
    highest 304.7 bar."""
    r = _pid_on_unseen_point(point, shape)
    t, e = r["time"], np.abs(r["theta"] - r["theta_ref"])
    stop = t[-1]
    period = 4.0 if shape == "sine" else 1.0
    assert np.max(e[t >= stop - period - 1e-9]) <= 1.2 * np.max(e[(t >= 2.0) & (t <= 2.0 + period)])
    assert _lowest_pressure(r) > arm_model.default_parameters()["p_vapor"]
    assert max(r["p1"].max(), r["p2"].max()) < 346.5e5  # below the relief setting


@pytest.mark.parametrize("point, shape", [(0, "sine"), (2, "sine"), (2, "step")])
def test_pid_defaults_keep_10_bar_on_real_oil_points_nobody_tuned_on(point, shape):
    """The 10 bar of test_closed_loop_claims' test_no_cavitation_*: measured 12.7 / 34.3 bar (sine), 29.9 bar (point 2's step)."""
    assert _lowest_pressure(_pid_on_unseen_point(point, shape)) > 10e5


@known_loss("tests/test_control_laws.py::test_pid_defaults_keep_10_bar_on_the_heavy_aerated_unseen_step")
def test_pid_defaults_keep_10_bar_on_the_heavy_aerated_unseen_step():
    """Point 0's step (9.51e9, M 31.9 kg, 0.8 % air): measured 6.2 bar in the head side at 0.205 s,
    where the arm stops 1.6 deg past the target: the gains scheduled on the estimate (4.1e9 there,
    K_v 20 1/s, the braking curve from 2.3 deg) decelerate the heavy arm with p1 low, where the air
    makes the oil softer than the estimate. Fixed at 1e9 (K_v 5 1/s) the loop never reaches its
    braking curve on this move."""
    assert _lowest_pressure(_pid_on_unseen_point(0, "step")) > 10e5


def test_pid_defaults_on_the_heavy_aerated_unseen_step_stays_within_its_floor():
    """The known loss's floor: at least 5 bar (measured 6.2), six above the vapour floor."""
    assert _lowest_pressure(_pid_on_unseen_point(0, "step")) > 5e5


# --- timing, one-period prediction, torque estimate (issue 10, docs/controller.md sections 1 and 7)

def test_reference_extrapolation_is_exact_for_a_cubic():
    from controller_fmu.controller_interface import extrapolate_reference

    c0, c1, c2, c3, t, Tc = 0.3, 0.2, -0.5, 0.7, 0.4, 0.005

    def cubic(t):
        return (c0 + c1 * t + c2 * t ** 2 + c3 * t ** 3, c1 + 2 * c2 * t + 3 * c3 * t ** 2, 2 * c2 + 6 * c3 * t, 6 * c3)

    assert extrapolate_reference(cubic(t), Tc) == pytest.approx(cubic(t + Tc), rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("law_cls, params", [(sliding_mode_law.SlidingModeController, smc()),
                                             (pid_law.PIDController, pid())])
def test_predictive_command_does_not_depend_on_the_inputs_of_the_same_instant(law_cls, params):
    """The predictive timing: 0 mA over the first period, then the command read at t_k is the one
    computed in the step from t_k-1, whatever inputs are set at t_k (what makes every master agree)."""
    ctrl = SampledController(law_cls(params, 0.005), 200.0, "measured", "predictive")
    ref = (20.0 * DEG, 0.1, 0.0, 0.0)
    assert ctrl.command(ref, 15.0 * DEG, 0.0, 200e5, 300e5)[0] == 0.0
    ctrl.advance(ref, 15.0 * DEG, 0.0, 200e5, 300e5)
    held = ctrl.command(ref, 15.0 * DEG, 0.0, 200e5, 300e5)
    assert held[0] != 0.0
    assert ctrl.command((25.0 * DEG, 0.0, 0.0, 0.0), 10.0 * DEG, 1.0, 100e5, 100e5) == held
    same = SampledController(law_cls(params, 0.005), 200.0, "measured", "same_instant")
    assert same.command(ref, 15.0 * DEG, 0.0, 200e5, 300e5)[0] != same.command(ref, 10.0 * DEG, 0.0, 200e5, 300e5)[0]


def test_sampled_controller_rejects_an_unknown_timing():
    with pytest.raises(ValueError, match="timing"):
        SampledController(pid_law.PIDController(pid(), 0.005), 200.0, "measured", "late")


def test_smc_prediction_is_the_nominal_plant_one_period_ahead():
    """The law's prediction integrates the plant's own equations (controller model, friction left
    to the torque estimate) with RK4: against the plant integrator (b1 = b2 = 0, same torque) the
    difference is RK4's error (measured with 4 steps: 2.3e-8 rad, 3.5e-5 rad/s, 365 Pa on a 1e6 Pa
    change), and it falls as h^4 with the number of steps (8 steps: 13x to 17x smaller). A wrong
    term in the model (a missing torque, a wrong area) would not converge."""
    from plant_fmu import arm_model
    from plant_fmu.arm_integration import ArmIntegrator

    meas, x_spool, i, tau = (20.0 * DEG, 0.05, 120e5, 220e5), 1e-3, 3.0, -40.0
    plant = arm_model.default_parameters()
    plant.update(b1=0.0, b2=0.0)
    arm = ArmIntegrator(plant, rtol=1e-10)
    arm.state = meas + (x_spool,)
    exact = arm.advance(0.005, i, tau)
    errors = {}
    for substeps in (4, 8):
        law = sliding_mode_law.SlidingModeController(smc(predictor_substeps=substeps), 0.005)
        errors[substeps] = np.abs(np.subtract(law.predict(meas, x_spool, i, tau), exact))
    assert np.all(errors[4][:4] < (5e-8, 1e-4, 1e3, 1e3))
    assert np.all(errors[8][:4] < errors[4][:4] / 8.0)
    assert abs(exact[2] - meas[2]) > 1e5  # the pressures do move over the period: the check has teeth


def test_smc_torque_estimate_finds_a_constant_torque():
    """A constant 200 N.m on the arm (plant tau_ext), nominal plant otherwise: tau_est converges to
    it plus the friction it also carries (b2 omega + b1 sign omega, a few N.m), and the angle error
    goes back to the nominal level; without the estimate (tau_obs = 0) the error is the one the
    paper's surface leaves, e1 = -w3 dp_L / w2 with dp_L = -200 N.m / (A1 J(theta)): 0.041 deg
    with the default gains (measured within 3 % of it)."""
    from plant_fmu import arm_model

    # The bulk-modulus estimate held, so that the gains are the rule's at beta_e (smc()).
    on = simulate_monolithic(3.0, 0.005, law="smc", controller={"beta_adaptation": 0.0}, tau_ext=lambda t: 200.0)
    off = simulate_monolithic(3.0, 0.005, law="smc", controller={"tau_obs": 0.0, "beta_adaptation": 0.0}, tau_ext=lambda t: 200.0)
    late = on["time"] > 2.0
    assert np.abs(on["tau_est"][late] - 200.0).max() < 10.0
    assert np.max(np.abs(on["theta"] - on["theta_ref"])[late]) / DEG < 0.01
    p = smc()
    lever = np.array([arm_model.cylinder_lever(p, th) for th in off["theta"][late]])
    predicted = p["w3"] * 200.0 / (p["A1"] * lever) / p["w2"]
    assert np.allclose(off["theta"][late] - off["theta_ref"][late], predicted, rtol=0.1)


def test_smc_state_roundtrip_and_compute_changes_nothing():
    law = sliding_mode_law.SlidingModeController(smc(), 0.005)
    ref, meas = (0.4, 0.1, 0.0, 0.0), (0.39, 0.08, 120e5, 220e5)
    law.advance(ref, meas, 5.0, 5.0)
    law.advance(ref, (0.392, 0.09, 121e5, 219e5), 6.0, 6.0)
    saved = law.state
    first = law.compute(ref, meas)
    assert law.compute(ref, meas) == first and law.state == saved
    other = sliding_mode_law.SlidingModeController(smc(), 0.005)
    other.state = saved
    assert other.compute(ref, meas) == first
    assert all(isinstance(v, float) for v in saved)


@pytest.mark.parametrize("name, value", [("tau_obs", -0.01), ("tau_est_max", -1.0), ("pressure_gain", 1.5),
                                         ("pressure_gain", 0.0), ("predictor_substeps", 0), ("predictor_substeps", 2.5),
                                         ("t_blend", -0.1), ("t_blend", math.inf), ("accel_model", "measured"),
                                         ("w1", -1.0), ("phi", math.inf), ("beta_adaptation", 1.5), ("beta_e_min", 0.0),
                                         ("beta_e_min", 6e10), ("beta_e", 1e11), ("dp_excitation", 0.0), ("startup", "fast"),
                                         ("startup_derating", 0.0), ("startup_derating", 1.5), ("p_margin", -1.0),
                                         ("payload_margin", -0.5), ("preset", "book"), ("beta_memory", 0.0), ("beta_memory", math.inf)])
def test_smc_rejects_bad_new_parameters(name, value):
    from slave_support.specs import ParameterError

    with pytest.raises(ParameterError) as info:
        sliding_mode_law.SlidingModeController(smc(**{name: value}), 0.005)
    assert info.value.name == name and info.value.value == value


def test_startup_offset_starts_at_the_initial_errors_and_joins_the_reference():
    """delta(0) = e0, delta'(0) = e0_dot; delta and its first two derivatives vanish at t_blend;
    the derivatives are those of the value (central differences)."""
    e0, e0_dot, t_blend = -0.2, 0.3, 0.3
    assert startup_profiles.startup_offset(0.0, t_blend, e0, e0_dot)[:3] == pytest.approx((e0, e0_dot, 0.0), abs=1e-12)
    assert startup_profiles.startup_offset(t_blend * (1 - 1e-9), t_blend, e0, e0_dot)[:3] == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    assert startup_profiles.startup_offset(t_blend, t_blend, e0, e0_dot) == (0.0, 0.0, 0.0, 0.0)
    assert startup_profiles.startup_offset(0.1, 0.0, e0, e0_dot) == (0.0, 0.0, 0.0, 0.0)
    h = 1e-6
    for t in (0.05, 0.15, 0.25):
        value = [startup_profiles.startup_offset(t + d, t_blend, e0, e0_dot) for d in (-h, 0.0, h)]
        for order in range(3):
            assert (value[2][order] - value[0][order]) / (2 * h) == pytest.approx(value[1][order + 1], rel=1e-5, abs=1e-6)


def test_startup_blend_is_against_the_users_reference():
    """The start-up move changes only the law's start: the plant ends on the user's reference (the
    error is measured against it), and with startup = none the law sees the reference from the
    first sample."""
    for startup in ("none", "quintic", "pressure_limited"):
        r = simulate_monolithic(1.0, 0.005, law="smc", controller={"startup": startup}, trajectory={"shape": "step"})
        assert np.max(np.abs(r["theta"] - r["theta_ref"])[r["time"] > 0.5]) < 0.01 * DEG
    for startup in ("quintic", "pressure_limited"):
        blended = simulate_monolithic(0.1, 0.005, law="smc", controller={"startup": startup}, trajectory={"shape": "step"})
        assert abs(blended["e1"][2]) < 0.1 * DEG  # the law's own error is small at the start...
        assert abs(blended["theta"][2] - blended["theta_ref"][2]) > 10 * DEG  # ...the user's is 15 deg


def test_blend_restarts_at_a_step_of_the_reference():
    """A 15 deg step at 1 s, not at the start: the blend restarts there (the reference leaves its
    own extrapolation), so the move needs no saturated current and empties no chamber; measured
    0.0013 deg from 1.5 s on, max 37 mA, lowest pressure 18 bar (PID: 0.017 deg, 199 mA, floor)."""
    traj = {"shape": "step", "theta_start": 15.0 * DEG, "theta_end": 30.0 * DEG, "t_start": 1.0}
    r = simulate_monolithic(2.0, 0.005, law="smc", trajectory=traj)
    assert np.max(np.abs(r["theta"] - r["theta_ref"])[r["time"] > 1.5]) < 0.005 * DEG
    assert np.max(np.abs(r["i_valve"])) < 60.0
    assert min(r["p1"].min(), r["p2"].min()) > 10e5


def test_pid_prediction_extrapolates_the_angle():
    law = pid_law.PIDController(pid(), 0.005)
    assert law.advance((0.3, 0.0, 0.0, 0.0), (0.25, 0.2, 1e7, 2e7), 10.0, 10.0) == pytest.approx((0.251, 0.2, 1e7, 2e7))


def test_smc_tracks_a_users_point_to_point_move():
    """A move that is not one of the paper's: quintic 15 -> 30 deg in 1 s from t = 0.5 s (monolithic
    loop, defaults). Measured max error 0.0030 deg from 0.5 s on (the PID at its defaults, gains
    scheduled on its bulk-modulus estimate, 0.0138: 4.54x, asserted 4x; with its gains fixed at 1e9,
    0.334); the bound 0.015 deg catches a predictive controller that does not extrapolate the reference (measured 0.030)
    or extrapolates it without alpha_ref and jerk_ref (0.019). docs/controller.md section 9 has the
    faster moves, which do not hold 0.02 deg."""
    traj = {"shape": "quintic", "theta_start": 15.0 * DEG, "theta_end": 30.0 * DEG, "duration": 1.0, "t_start": 0.5}
    errors = {}
    for law in ("smc", "pid"):
        r = simulate_monolithic(3.0, 0.005, law=law, trajectory=traj)
        errors[law] = np.max(np.abs(r["theta"] - r["theta_ref"])[r["time"] > 0.5]) / DEG
    assert errors["smc"] < 0.015
    assert errors["pid"] > 4.0 * errors["smc"]
