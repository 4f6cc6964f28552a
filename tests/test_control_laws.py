"""Pure-module tests of the control laws (no FMI): sliding_mode_law and pid_law."""
import math

import numpy as np
import pytest

from controller_fmu import pid_law, sliding_mode_law
from controller_fmu.controller_interface import SampledController
from orchestrator.core.monolithic import simulate_monolithic

DEG = math.pi / 180.0


def smc(**overrides):
    params = sliding_mode_law.default_parameters()
    params.update(overrides)
    return params


def _equivalent_only(Tc, **controller):
    return simulate_monolithic(0.02, Tc, law="smc", plant={"tau_v": 1e-5, "b1": 0.0, "b2": 0.0},
                               controller=smc(K=0.0, valve_model="static", integrator_init="surface", **controller),
                               trajectory={"shape": "sine"})


def test_equivalent_control_holds_the_surface():
    """Near-continuous sampling, near-ideal valve, static valve model, no friction, K = 0: I_eq
    alone keeps ds/dt ~ 0, so s stays near its initial value 0 (integrator_init = surface).

    What is left is the sampled-data error of holding I_eq over Tc while the fast hydraulics move:
    it vanishes with Tc (measured max |s| 6.4 at Tc = 1e-4 s, 2.2 at 2e-5 s over 0.02 s; 21 with beta_e x2)."""
    scale = smc()["w2"] * 7.5 * DEG  # 82: w2 |e1(0)|, the size of the terms that make up s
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
            ctrl.state = (0.0, 0.0, 0.0, 1.0)
            _, out0 = ctrl.compute(ref, (20.0 * DEG, 0.0, 150e5, 150e5))
            # Shift s by the int_e1 term: s = ... + lam w2 int_e1 (s > 0 side, one flow direction).
            p = ctrl.params
            int_e1 = (target - out0["s"]) / (p["lam"] * p["w2"])
            ctrl.state = (int_e1, 0.0, 0.0, 1.0)
            _, out = ctrl.compute(ref, (20.0 * DEG, 0.0, 150e5, 150e5))
            assert out["s"] == pytest.approx(target)
            ratios.append(out["i_sw"])
        # b is evaluated for the flow direction of v; at these points v < 0 for both.
        assert ratios[0] / ratios[1] == pytest.approx(expected[0] / expected[1], rel=1e-9)
        assert ratios[1] < 0.0  # opposes s


def pid(**overrides):
    params = pid_law.default_parameters()
    params.update(overrides)
    return params


def run_pid_saturated(anti_windup, n=400):
    """A PID driven with a large constant error and a saturation of +-10 mA via SampledController."""
    law = pid_law.PIDController(pid(Kp=100.0, Ki=1000.0, Kd=0.0, anti_windup=anti_windup, Tt=0.05), 0.005)
    ctrl = SampledController(law, 10.0, "measured")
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
        ctrl = SampledController(law, 10.0, "measured")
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
    law = pid_law.PIDController(pid(Kff=36.0), 0.005)
    ref, meas = (0.3, 0.2, 0.0, 0.0), (0.25, 0.1, 0.0, 0.0)
    law.advance(ref, meas, 50.0)
    saved = law.state
    i1, o1 = law.compute(ref, meas)
    i2, o2 = law.compute(ref, meas)
    assert law.state == saved and i1 == i2 and o1 == o2
    assert o1["i_ff"] == pytest.approx(36.0 * 0.2)
    assert i1 == pytest.approx(o1["i_p"] + o1["i_i"] + o1["i_d"] + o1["i_ff"])
    other = pid_law.PIDController(pid(Kff=36.0), 0.005)
    other.state = saved
    assert other.compute(ref, meas) == (i1, o1)
    assert all(isinstance(v, float) for v in saved)


def test_pid_rejects_tracking_time_below_sample_period():
    with pytest.raises(ValueError):
        pid_law.PIDController(pid(Tt=0.001), 0.005)


def test_smc_sine_closed_loop():
    """Defaults, the paper's sine, 2 s: measured max error after 0.5 s is 0.0055 deg (15e9)."""
    r = simulate_monolithic(2.0, 0.005, law="smc", trajectory={"shape": "sine"})
    e = np.abs(r["theta"] - r["theta_ref"]) / DEG
    assert np.max(e[r["time"] > 0.5]) < 0.015
    assert np.max(np.abs(r["i_valve"])) < 100.0


def test_pid_step_closed_loop():
    """PID defaults, the paper's step: no saturation, settles (measured 0.0125 deg after 0.5 s)."""
    r = simulate_monolithic(2.0, 0.005, law="pid", trajectory={"shape": "step"})
    e = np.abs(r["theta"] - r["theta_ref"]) / DEG
    assert np.max(np.abs(r["i_valve"])) < 200.0
    assert np.max(e[r["time"] > 1.5]) < 0.02
