"""The PID law and the shared controller interface against values worked out by hand (issue 14).

The PID: each term of the law in pid_law's docstring (P, I with each anti-windup, D with its
filter, feed-forward) at chosen samples, the bookkeeping of its state, its one-period
prediction and each parameter check. The interface (controller_interface.SampledController):
the symmetric saturation, the backward-difference velocity, the predictive timing's sequence
(commit, predict, extrapolate, evaluate, hold) and its state. Plain arithmetic, milliseconds.
"""
import math

import pytest

from controller_fmu import pid_law
from controller_fmu.controller_interface import SampledController, extrapolate_reference
from slave_support.specs import ParameterError

TC = 0.005  # s


def pid(**overrides):
    """The PID's defaults with its gains given (gain_rule = given: no pressure feedback, no braking
    curve, no rate limit unless set) and no feed-forward: the value tests check each term for the
    gains it is handed; tests/test_gain_rules.py checks the rule."""
    params = pid_law.default_parameters()
    params.update(gain_rule="given", Kp=700.0, Ki=5600.0, feed_forward="none")
    params.update(overrides)
    return params


def law(**overrides):
    return pid_law.PIDController(pid(**overrides), TC)


# --- the terms ---------------------------------------------------------------------------------

def test_proportional_part_and_the_error_output():
    ctrl = law(Kp=300.0, Ki=0.0, Kd=0.0)
    i, out = ctrl.compute((0.5, 0.3, 0.0, 0.0), (0.4, -0.2, 1e7, 2e7))
    assert out["i_p"] == pytest.approx(300.0 * 0.1, rel=1e-12)
    assert out["i_i"] == 0.0 and out["i_d"] == 0.0 and out["i_ff"] == 0.0 and out["i_pf"] == 0.0
    assert out["e1"] == pytest.approx(-0.1, rel=1e-12)  # theta - theta_ref, as the SMC
    assert i == pytest.approx(30.0, rel=1e-12)


# The flow feed-forward by hand, nominal model (M 22 kg): at theta_ref = 22.5 deg (mid-stroke)
# J = 0.43755 m, C1 = 114.667 kg.m2, C2 = (22 + 10) 9.81 2 = 627.84 N.m; omega_ref 0.2 rad/s,
# alpha_ref 0.5 rad/s2: p_L,ref = (57.333 + 580.05) / 8.7511e-4 = 728,350 Pa.
# Extending: dp = Ps - r Pr - p_L = 315e5 - 728,350 = 30,771,650 Pa; with t_lead = 0.01 s the
# flow is A1 J (0.2 + 0.01 0.5) + Clm (p1 - p2) = 0.002 J 0.205 - 2e-12 1e7 m3/s;
# x_v = flow sqrt(1 + 0.125) / (kq sqrt(dp)); i_ff = x_v / 5e-4.
J_MID = 0.98 * 0.85 * math.sin(math.radians(122.5)) / math.sqrt(0.98 ** 2 + 0.85 ** 2 - 2 * 0.98 * 0.85 * math.cos(math.radians(122.5)))
P_LOAD_REF = ((22.0 + 20.0 / 3.0) * 4.0 * 0.5 + 32.0 * 9.81 * 2.0 * math.cos(math.radians(22.5))) / (0.002 * J_MID)


def test_hand_value_of_the_reference_load_pressure():
    assert P_LOAD_REF == pytest.approx(728350.0, rel=1e-5)


def test_flow_feed_forward_by_hand():
    ctrl = law(Kp=0.0, Ki=0.0, feed_forward="flow", t_lead=0.01)
    theta_ref = math.radians(22.5)
    _, out = ctrl.compute((theta_ref, 0.2, 0.5, 0.0), (theta_ref, 0.0, 1e7, 2e7))
    flow = 0.002 * J_MID * 0.205 - 2e-12 * 1e7
    expected = flow * math.sqrt(1.125) / (1.5370e-5 * math.sqrt(315e5 - P_LOAD_REF)) / 5e-4
    assert out["i_ff"] == pytest.approx(expected, rel=1e-9)
    # Retracting (omega_ref < 0): dp = p_L + r Ps - Pr = 728,350 + 157.5e5 Pa, the same flow formula.
    _, down = ctrl.compute((theta_ref, -0.2, 0.5, 0.0), (theta_ref, 0.0, 1e7, 2e7))
    flow_down = 0.002 * J_MID * (-0.195) - 2e-12 * 1e7
    assert down["i_ff"] == pytest.approx(flow_down * math.sqrt(1.125) / (1.5370e-5 * math.sqrt(P_LOAD_REF + 157.5e5)) / 5e-4, rel=1e-9)


def test_pressure_feedback_is_the_high_passed_deviation_from_the_reference_load_pressure():
    """h_0 = 0 (the filter starts at rest), h_k = b (h_k-1 + q_k - q_k-1), b = tau_hp/(tau_hp + Tc),
    q = p1 - 0.5 p2 - p_L,ref; i_pf = -Kpf h. Reference at rest at 22.5 deg (alpha 0):
    p_L,ref = 580.05 / 8.7511e-4 = 662,834 Pa."""
    Kpf, tau_hp = 2e-6, 0.02
    b = tau_hp / (tau_hp + TC)
    ctrl = law(Kp=0.0, Ki=0.0, Kpf=Kpf, tau_hp=tau_hp)
    theta_ref = math.radians(22.5)
    p_hold = 32.0 * 9.81 * 2.0 * math.cos(theta_ref) / (0.002 * J_MID)
    assert p_hold == pytest.approx(662834.0, rel=1e-5)
    ref = (theta_ref, 0.0, 0.0, 0.0)
    pressures = ((100e5, 150e5), (110e5, 150e5), (110e5, 140e5))
    q = [p1 - 0.5 * p2 - p_hold for p1, p2 in pressures]
    h = [0.0]
    for k in (1, 2):
        h.append(b * (h[-1] + q[k] - q[k - 1]))
    for k, (p1, p2) in enumerate(pressures):
        i, out = ctrl.compute(ref, (theta_ref, 0.0, p1, p2))
        assert out["i_pf"] == pytest.approx(-Kpf * h[k], rel=1e-9, abs=1e-12)
        assert i == out["i_pf"]
        ctrl.advance(ref, (theta_ref, 0.0, p1, p2), i, i)
    assert h[2] == pytest.approx(b * (b * 10e5 + 5e5), rel=1e-12)  # 10 bar up in p1, then 10 bar down in p2


def test_the_pressure_feedback_follows_the_reference_load_pressure():
    """A reference acceleration of 1 rad/s2 raises p_L,ref by C1 / (A1 J) = 114.667 / 8.7510e-4 =
    131,033 Pa: with the chambers held, q falls by that much and h_1 = -b 131,033 Pa."""
    Kpf, tau_hp = 2e-6, 0.02
    b = tau_hp / (tau_hp + TC)
    ctrl = law(Kp=0.0, Ki=0.0, Kpf=Kpf, tau_hp=tau_hp)
    theta_ref = math.radians(22.5)
    meas = (theta_ref, 0.0, 100e5, 150e5)
    ctrl.advance((theta_ref, 0.0, 0.0, 0.0), meas, 0.0, 0.0)
    _, out = ctrl.compute((theta_ref, 0.0, 1.0, 0.0), meas)
    rise = (22.0 + 20.0 / 3.0) * 4.0 / (0.002 * J_MID)
    assert rise == pytest.approx(131033.0, rel=1e-4)
    assert out["i_pf"] == pytest.approx(Kpf * b * rise, rel=1e-9)


def test_braking_curve_by_hand():
    """K_v = Kp G_v; beyond |e| = D / K_v^2 the error is sqrt(2 D (|e| - D / (2 K_v^2))) / K_v, and the
    integral stops. G_v from pid_law.velocity_gain; D = 20 rad/s2 up, 80 down; Kp 500 mA/rad."""
    ctrl = law(Kp=500.0, Ki=1000.0, decel_up=20.0, decel_down=80.0, anti_windup="none")
    k_v = 500.0 * pid_law.velocity_gain(pid_law.plant_model({"M": 22.0, "beta_e": 1e9}))
    end_up = 20.0 / k_v ** 2
    inside, outside = 0.5 * end_up, 3.0 * end_up
    assert ctrl.compute((inside, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))[1]["i_p"] == pytest.approx(500.0 * inside, rel=1e-12)
    braked = math.sqrt(2.0 * 20.0 * (outside - 0.5 * end_up)) / k_v
    assert ctrl.compute((outside, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))[1]["i_p"] == pytest.approx(500.0 * braked, rel=1e-12)
    down = -3.0 * 80.0 / k_v ** 2
    assert ctrl.compute((down, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))[1]["i_p"] == pytest.approx(
        -500.0 * math.sqrt(2.0 * 80.0 * (-down - 0.5 * 80.0 / k_v ** 2)) / k_v, rel=1e-12)
    # A gentle curve and a low gain brake too (no threshold but 0): D 0.5 rad/s2, Kp 10 mA/rad.
    gentle = law(Kp=10.0, Ki=0.0, decel_up=0.5)
    k_gentle = 10.0 * pid_law.velocity_gain(pid_law.plant_model({"M": 22.0, "beta_e": 1e9}))
    assert k_gentle < 1.0
    far = 10.0 * 0.5 / k_gentle ** 2
    assert gentle.compute((far, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))[1]["i_p"] == pytest.approx(
        10.0 * math.sqrt(2.0 * 0.5 * (far - 0.25 / k_gentle ** 2)) / k_gentle, rel=1e-12)
    # Kp 0: no loop gain, no curve (and no division by it); the integral still runs.
    idle = law(Kp=0.0, Ki=1000.0, decel_up=20.0, anti_windup="none")
    assert idle.compute((0.3, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))[1]["i_p"] == 0.0
    idle.advance((0.3, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), 0.0, 0.0)
    assert idle.state[0] == pytest.approx(1000.0 * TC * 0.3, rel=1e-12)
    ctrl.advance((outside, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), 0.0, 0.0)
    assert ctrl.state[0] == 0.0  # on the braking curve: no integration
    ctrl.advance((inside, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), 0.0, 0.0)
    assert ctrl.state[0] == pytest.approx(1000.0 * TC * inside, rel=1e-12)
    # Each direction's own curve stops the integral: -0.5 (80 / K_v^2) is inside the move down's
    # linear range; -2 (20 / K_v^2), beyond the move up's end but inside the move down's, integrates.
    down = law(Kp=500.0, Ki=1000.0, decel_up=20.0, decel_down=80.0, anti_windup="none")
    e_down = -2.0 * end_up
    down.advance((e_down, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), 0.0, 0.0)
    assert down.state[0] == pytest.approx(1000.0 * TC * e_down, rel=1e-12)
    beyond = law(Kp=500.0, Ki=1000.0, decel_up=80.0, decel_down=20.0, anti_windup="none")
    beyond.advance((e_down, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), 0.0, 0.0)
    assert beyond.state[0] == 0.0
    # A gentle curve stops it too (D 0.5: 0.3 rad is beyond 0.5 / 23.0^2 = 9.4e-4 rad), and so does
    # a low gain (K_v = 0.46 1/s, D 0.01: beyond 0.01 / 0.46^2 = 0.047 rad).
    for kp, decel in ((500.0, 0.5), (10.0, 0.01)):
        stopped = law(Kp=kp, Ki=1000.0, decel_up=decel, anti_windup="none")
        stopped.advance((0.3, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), 0.0, 0.0)
        assert stopped.state[0] == 0.0, (kp, decel)


def test_integral_window():
    """With integral_window w the integral takes a sample only where |e| <= w (0: everywhere)."""
    ctrl = law(Kp=0.0, Ki=1000.0, integral_window=0.01, anti_windup="none")
    for e in (0.02, -0.005, -0.011, 0.01):
        ctrl.advance((e, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), 0.0, 0.0)
    assert ctrl.state[0] == pytest.approx(1000.0 * TC * (-0.005 + 0.01), rel=1e-12)


def test_rate_limit_by_hand():
    """|i_k - i_k-1| <= a Tc / G_v, a = accel_up while a command up grows, decel_up while it shrinks."""
    ctrl = law(Kp=1e4, Ki=0.0, accel_up=100.0, decel_up=20.0, accel_down=60.0, decel_down=40.0)
    per_sample = TC / pid_law.velocity_gain(pid_law.plant_model({"M": 22.0, "beta_e": 1e9}))
    ref, meas = (0.1, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)
    assert ctrl.compute(ref, meas)[0] == pytest.approx(100.0 * per_sample, rel=1e-12)  # from 0, up: accel_up
    ctrl.advance(ref, meas, 30.0, 30.0)  # 30 mA were applied over the last period
    assert ctrl.compute((-0.1, 0.0, 0.0, 0.0), meas)[0] == pytest.approx(30.0 - 20.0 * per_sample, rel=1e-12)
    ctrl.advance(ref, meas, -30.0, -30.0)
    assert ctrl.compute((-0.1, 0.0, 0.0, 0.0), meas)[0] == pytest.approx(-30.0 - 60.0 * per_sample, rel=1e-12)
    assert ctrl.compute((0.1, 0.0, 0.0, 0.0), meas)[0] == pytest.approx(-30.0 + 40.0 * per_sample, rel=1e-12)
    fresh = law(Kp=1e4, Ki=0.0, accel_up=100.0, decel_up=20.0, accel_down=60.0, decel_down=40.0)
    assert fresh.compute((-0.1, 0.0, 0.0, 0.0), meas)[0] == pytest.approx(-60.0 * per_sample, rel=1e-12)  # from 0, down: accel_down
    # A command from 0 up by less than 1 mA is a command up: accel_up limits it, not decel_down.
    up_small = law(Kp=0.5 / 0.1, Ki=0.0, accel_up=1.0, decel_up=1.0, accel_down=1.0, decel_down=50.0)
    assert up_small.compute((0.1, 0.0, 0.0, 0.0), meas)[0] == pytest.approx(1.0 * per_sample, rel=1e-12)
    # Limits below 1 mA per sample, and a command below 1 mA, are limited as any other.
    small = law(Kp=0.5 / 0.1, Ki=0.0, accel_up=1.0, decel_up=1.0, accel_down=1.0, decel_down=1.0)
    assert 1.0 * per_sample < 0.2
    assert small.compute((0.1, 0.0, 0.0, 0.0), meas)[0] == pytest.approx(1.0 * per_sample, rel=1e-12)  # asks 0.5 mA
    small.advance((0.1, 0.0, 0.0, 0.0), meas, 0.5, 0.5)  # 0.5 mA applied, a command up
    assert small.compute((0.0, 0.0, 0.0, 0.0), meas)[0] == pytest.approx(0.5 - 1.0 * per_sample, rel=1e-12)
    slow = law(Kp=0.5 / 0.1, Ki=0.0, accel_up=1.0, decel_up=50.0, accel_down=1.0, decel_down=1.0)
    slow.advance((0.1, 0.0, 0.0, 0.0), meas, 0.5, 0.5)
    assert slow.compute((-10.0, 0.0, 0.0, 0.0), meas)[0] == pytest.approx(0.5 - 50.0 * per_sample, rel=1e-12)  # 0.5 mA up: slowing it is decel_up


def test_integral_is_the_sum_of_the_past_errors_without_anti_windup():
    """i_i in force at sample k = Ki Tc sum_{j<k} e_j (forward: this sample's error counts from
    the next one)."""
    ctrl = law(Kp=0.0, Ki=2000.0, Kd=0.0, anti_windup="none")
    errors = (0.1, -0.04, 0.25)
    for e in errors:
        ctrl.advance((e, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), 1e6)  # applied far from requested: ignored
    i, out = ctrl.compute((0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
    assert out["i_i"] == pytest.approx(2000.0 * TC * sum(errors), rel=1e-12)
    assert i == out["i_i"]


def test_back_calculation_one_step_by_hand():
    """i_i += Ki Tc e + (Tc/Tt)(i_applied - i_requested); i_requested defaults to the sample's own
    command."""
    ctrl = law(Kp=100.0, Ki=1000.0, Kd=0.0, anti_windup="back_calculation", Tt=0.02)
    ref, meas = (0.3, 0.0, 0.0, 0.0), (0.1, 0.0, 0.0, 0.0)
    ctrl.advance(ref, meas, 12.0, 25.0)
    assert ctrl.state[0] == pytest.approx(1000.0 * TC * 0.2 + TC / 0.02 * (12.0 - 25.0), rel=1e-12)
    own = law(Kp=100.0, Ki=1000.0, Kd=0.0, anti_windup="back_calculation", Tt=0.02)
    own.advance(ref, meas, 12.0)  # requested = its own 100 * 0.2 = 20 mA
    assert own.state[0] == pytest.approx(1000.0 * TC * 0.2 + TC / 0.02 * (12.0 - 20.0), rel=1e-12)


@pytest.mark.parametrize("applied, requested, e, integrates", [
    (10.0, 20.0, 0.2, False),   # saturated and the error drives further into the saturation
    (-10.0, -20.0, -0.2, False),
    (10.0, 20.0, -0.2, True),   # saturated, but the error pulls back out of it
    (-10.0, -20.0, 0.2, True),
    (20.0, 20.0, 0.2, True),    # not saturated
    (10.0, 20.0, 0.0, True),    # saturated with no error: nothing to add, and no failure
    (10.0, 5.0, 0.2, True),     # applied above the request (a lower limit): e raises the request towards it
    (-10.0, -5.0, -0.2, True),
    (10.0, 10.5, 0.1, False),   # barely saturated, small step: (i - i_applied) * step = 0.25 > 0 still freezes
])
def test_clamping_integrates_unless_saturated_and_winding_further(applied, requested, e, integrates):
    ctrl = law(Kp=0.0, Ki=1000.0, Kd=0.0, anti_windup="clamping")
    ctrl.state = (3.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0) + ctrl.state[7:]
    ctrl.advance((e, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), applied, requested)
    assert ctrl.state[0] == pytest.approx(3.0 + (1000.0 * TC * e if integrates else 0.0), rel=1e-12)


def test_clamping_uses_the_own_command_when_none_is_given():
    ctrl = law(Kp=100.0, Ki=1000.0, Kd=0.0, anti_windup="clamping")
    ctrl.advance((0.2, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), 10.0)  # own command 20 mA: saturated
    assert ctrl.state[0] == 0.0
    ctrl.advance((0.2, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), 20.0)  # applied as requested
    assert ctrl.state[0] == pytest.approx(1000.0 * TC * 0.2, rel=1e-12)


@pytest.mark.parametrize("on", ["error", "measurement"])
def test_filtered_derivative_two_samples_by_hand(on):
    """d_k = a d_k-1 + (1 - a)(y_k - y_k-1)/Tc, a = tau_d/(tau_d + Tc), y = e or -theta; the state
    keeps (d, y) of the last committed sample and counts the samples."""
    tau_d = 0.015
    a = tau_d / (tau_d + TC)
    ctrl = law(Kp=0.0, Ki=0.0, Kd=2.0, tau_d=tau_d, derivative_on=on)
    samples = [((0.2, 0.0, 0.0, 0.0), (0.1, 0.0, 0.0, 0.0)), ((0.25, 0.0, 0.0, 0.0), (0.12, 0.0, 0.0, 0.0)),
               ((0.27, 0.0, 0.0, 0.0), (0.11, 0.0, 0.0, 0.0))]
    y = [(r[0] - m[0]) if on == "error" else -m[0] for r, m in samples]
    d = [0.0]
    for k in (1, 2):
        d.append(a * d[-1] + (1.0 - a) * (y[k] - y[k - 1]) / TC)
    for k, (ref, meas) in enumerate(samples):
        i, out = ctrl.compute(ref, meas)
        assert out["i_d"] == pytest.approx(2.0 * d[k], rel=1e-12, abs=1e-15)
        assert i == out["i_d"]  # Kp = Ki = 0: the command is the derivative part, with its sign
        ctrl.advance(ref, meas, 0.0, 0.0)
        assert ctrl.state[1:4] == pytest.approx((d[k], y[k], k + 1.0), rel=1e-12, abs=1e-15)


def test_prediction_extrapolates_the_angle_and_keeps_the_rest():
    ctrl = law()
    assert ctrl.advance((0.0,) * 4, (0.3, -0.4, 5e6, 7e6), 0.0, 0.0) == pytest.approx((0.3 - 0.4 * TC, -0.4, 5e6, 7e6), rel=1e-15)


# --- parameter checks ----------------------------------------------------------------------------

def test_tracking_time_equal_to_the_sample_period_is_accepted():
    pid_law.PIDController(pid(Tt=TC), TC)


def test_tracking_time_below_the_sample_period_names_it_and_the_period():
    with pytest.raises(ParameterError) as info:
        pid_law.PIDController(pid(Tt=0.004), TC)
    assert str(info.value) == ("Tt = 0.004: must not be below the sample period Tc = 0.005 s "
                               "(the discrete tracking loop would overshoot)")


def test_a_stiffest_oil_equal_to_the_design_oil_is_accepted():
    assert pid_law.PIDController(pid(beta_e=15e9, beta_e_max=15e9), TC).params["beta_e_max"] == 15e9


def test_a_stiffest_oil_below_the_design_oil_names_both():
    with pytest.raises(ParameterError) as info:
        pid_law.PIDController(pid(beta_e=15e9, beta_e_max=1e10), TC)
    assert str(info.value) == ("beta_e_max = 10000000000.0: must not be below the design oil's beta_e = 15000000000.0 Pa "
                               "(it is the stiffest oil the loop must hold on)")


@pytest.mark.parametrize("mode", ["clamping", "none"])
def test_tracking_time_is_not_checked_against_the_period_without_back_calculation(mode):
    pid_law.PIDController(pid(Tt=0.001, anti_windup=mode), TC)


@pytest.mark.parametrize("name, value, reason", [
    ("Ki", -1.0, "must not be negative"), ("Kd", -1.0, "must not be negative"), ("tau_d", -0.01, "must not be negative"),
    ("Kpf", -1.0, "must not be negative"), ("tau_hp", -0.1, "must not be negative"), ("decel_up", -1.0, "must not be negative"),
    ("Tt", 0.0, "must be positive"), ("Kp", math.nan, "must be finite"), ("feed_forward", "velocity", "must be one of flow, none"),
    ("anti_windup", "hold", "must be one of back_calculation, clamping, none"),
    ("derivative_on", "setpoint", "must be one of measurement, error"),
])
def test_each_gain_check_names_the_variable_and_the_value(name, value, reason):
    with pytest.raises(ParameterError) as info:
        pid_law.PIDController(pid(**{name: value}), TC)
    assert str(info.value) == f"{name} = {value!r}: {reason}"


def test_unknown_parameters_are_ignored_and_missing_ones_take_the_defaults():
    ctrl = pid_law.PIDController({"Kp": 123.0, "gain_rule": "given", "i_max": 50.0}, TC)
    assert ctrl.params == pid(Kp=123.0, Ki=0.0, feed_forward="flow")


# --- the interface ---------------------------------------------------------------------------------

class Recorder:
    """A law that records what the interface hands it and returns a set command."""

    OUTPUTS = ()

    def __init__(self, command=0.0, Tc=TC):
        self.Tc = Tc
        self.command = command
        self.calls = []
        self.state = (0.0,)

    def compute(self, ref, meas):
        self.calls.append(("compute", ref, meas))
        return self.command, {}

    def advance(self, ref, meas, i_applied, i_requested):
        self.calls.append(("advance", ref, meas, i_applied, i_requested))
        return (meas[0] + 1.0, meas[1] + 2.0, meas[2] + 3.0, meas[3] + 4.0)


@pytest.mark.parametrize("requested, applied", [(250.0, 200.0), (-250.0, -200.0), (199.0, 199.0), (-200.0, -200.0)])
def test_saturation_is_symmetric(requested, applied):
    recorder = Recorder(requested)
    ctrl = SampledController(recorder, 200.0, "measured", "same_instant")
    assert ctrl.command((0.0,) * 4, 0.1, 0.2, 1e7, 2e7)[0] == applied
    ctrl.advance((0.0,) * 4, 0.1, 0.2, 1e7, 2e7)
    assert recorder.calls[-1] == ("advance", (0.0,) * 4, (0.1, 0.2, 1e7, 2e7), applied, requested)


def test_difference_velocity_is_the_backward_difference_of_theta():
    recorder = Recorder()
    ctrl = SampledController(recorder, 200.0, "difference", "same_instant")
    ref = (0.0,) * 4
    ctrl.advance(ref, 0.30, 9.0, 1e7, 2e7)  # the measured omega (9) is not used
    ctrl.advance(ref, 0.31, 9.0, 1e7, 2e7)
    assert recorder.calls[1][2] == (0.30, 0.0, 1e7, 2e7)  # no previous angle: 0
    assert recorder.calls[3][2] == pytest.approx((0.31, 0.01 / TC, 1e7, 2e7), rel=1e-12)
    measured = SampledController(Recorder(), 200.0, "measured", "same_instant")
    measured.advance(ref, 0.30, 9.0, 1e7, 2e7)
    assert measured.law.calls[1][2] == (0.30, 9.0, 1e7, 2e7)


def test_predictive_step_commits_then_evaluates_at_the_prediction_and_the_extrapolated_reference():
    recorder = Recorder(250.0)
    ctrl = SampledController(recorder, 200.0, "measured", "predictive")
    ref = (0.3, 0.2, -0.1, 0.5)
    assert ctrl.command(ref, 0.1, 0.2, 1e7, 2e7) == (0.0, {})
    assert recorder.calls == []  # the command was computed before: nothing is evaluated at t_k
    ctrl.advance(ref, 0.1, 0.2, 1e7, 2e7)
    # commit with the current that was applied (0 over the first period), then evaluate ahead
    assert recorder.calls[0] == ("advance", ref, (0.1, 0.2, 1e7, 2e7), 0.0, 0.0)
    assert recorder.calls[1] == ("compute", extrapolate_reference(ref, TC), (1.1, 2.2, 1e7 + 3.0, 2e7 + 4.0))
    assert ctrl.command(ref, 0.1, 0.2, 1e7, 2e7)[0] == 200.0  # saturated
    ctrl.advance(ref, 0.1, 0.2, 1e7, 2e7)
    assert recorder.calls[2][3:] == (200.0, 250.0)  # the held applied and requested currents


def test_reference_extrapolation_term_by_term():
    theta, omega, alpha, jerk, h = 0.3, 0.2, -0.5, 4.0, 0.01
    assert extrapolate_reference((theta, omega, alpha, jerk), h) == pytest.approx(
        (theta + h * omega + h * h / 2.0 * alpha + h ** 3 / 6.0 * jerk, omega + h * alpha + h * h / 2.0 * jerk, alpha + h * jerk, jerk),
        rel=1e-14)


def test_state_holds_the_law_the_held_command_and_the_previous_angle():
    ctrl = SampledController(pid_law.PIDController(pid(), TC), 200.0, "difference", "predictive")
    fresh = ctrl.state
    # The law's 13 (the bulk-modulus estimate starts at beta_e, 1e9 Pa), the held command's 2, the 7 outputs.
    assert math.isnan(fresh[-1]) and fresh[:-1] == (0.0,) * 7 + (1e9,) + (0.0,) * (5 + 2 + 7)
    ref = (0.3, 0.1, 0.0, 0.0)
    ctrl.advance(ref, 0.25, 0.0, 1e7, 2e7)
    ctrl.advance(ref, 0.26, 0.0, 1e7, 2e7)
    saved = ctrl.state
    assert saved[-1] == 0.26
    assert saved[13:15] == (ctrl.held[0], ctrl.held[1])
    copy = SampledController(pid_law.PIDController(pid(), TC), 200.0, "difference", "predictive")
    copy.state = saved
    assert copy.state == saved
    assert copy.held == ctrl.held
    ctrl.advance(ref, 0.27, 0.0, 1e7, 2e7)
    copy.advance(ref, 0.27, 0.0, 1e7, 2e7)
    assert copy.state == ctrl.state
    restarted = SampledController(pid_law.PIDController(pid(), TC), 200.0, "difference", "predictive")
    restarted.state = fresh
    assert restarted.theta_prev is None


@pytest.mark.parametrize("timing", ["late", "PREDICTIVE"])
def test_unknown_timing_is_named_in_the_error(timing):
    with pytest.raises(ValueError) as info:
        SampledController(Recorder(), 200.0, "measured", timing)
    assert str(info.value) == f"timing = {timing!r}: must be one of predictive, same_instant"


def test_default_timing_is_predictive():
    """Without a timing argument the interface holds 0 mA over the first period, whatever the law says."""
    ctrl = SampledController(Recorder(50.0), 200.0, "measured")
    assert ctrl.command((0.0,) * 4, 0.1, 0.0, 1e7, 2e7)[0] == 0.0
