"""The PID's gain schedule on its bulk-modulus estimate against values worked out by hand (issue 18).

One sample of the estimate's update from the continuity equations written out here (not
arm_model.make_derivatives), the spool the estimate carries, the schedule's nearest power of
exp(SCHEDULE_STEP) and the gains built on it, the first sample and beta_adaptation = 0 leaving
the estimate alone, and beta_adaptation's check. Plain arithmetic, milliseconds.
"""
import math

import pytest

from controller_fmu import pid_law
from slave_support.specs import ParameterError

TC = 0.005  # s
THETA_MID = math.radians(22.5)  # rad: the piston at mid-stroke (x = L0 / 2)
# Lever at mid-stroke, eq. (6): l l0 sin(theta + alpha) / y, theta + alpha = 122.5 deg (m/rad).
J_MID = 0.98 * 0.85 * math.sin(math.radians(122.5)) / math.sqrt(0.98 ** 2 + 0.85 ** 2 - 2 * 0.98 * 0.85 * math.cos(math.radians(122.5)))
V1_MID, V2_MID = 5e-4 + 0.002 * 0.5, 5e-4 + 0.001 * 0.5  # m3: V0 + A1 L0/2, V0 + A2 L0/2


def test_hand_value_of_the_mid_stroke_lever():
    assert J_MID == pytest.approx(0.43755, rel=1e-4)


def test_one_sample_of_the_estimate_from_the_continuity_equations_by_hand():
    """State: beta_hat 1e10 Pa (beta_e 1e9, beta_e_max 30e9), information 0, spool 0 m, 0.1 mA held
    over the period; the angle from THETA_MID - 1e-5 to THETA_MID + 1e-5 rad, mean pressures
    11e6 and 10e6 Pa, the measured changes 1.5 times the ones the model predicts.

    Mean spool over the period (first-order lag from 0 towards K_I i = 5e-5 m, tau_v = 2.5 ms):
    x_mean = 5e-5 (1 - share), share = tau_v / Tc (1 - exp(-Tc / tau_v)) = 0.5 (1 - e^-2) = 0.43233.
    At the midpoint (theta = THETA_MID, omega = 2e-5 / Tc = 4e-3 rad/s), eq. (11)-(12), no air:
        q1 = kq sqrt(Ps - p1) x_mean, q2 = kq sqrt(p2 - Pr) x_mean, leak = Clm (p1 - p2) = 2e-6 m3/s
        dp1 = beta_hat Tc / V1 (q1 - A1 J omega - leak), dp2 = beta_hat Tc / V2 (A2 J omega - q2 + leak)
    (-1.175e5 and 1.185e5 Pa). Measured / predicted = 1.5 (least squares over both chambers).
    Reliability 1 / ((omega_h(1 Pa) Tc)^2 beta_hat), omega_h(1 Pa)^2 = J^2 (A1^2/V1 + A2^2/V2) / C1,
    C1 = (22 + 20/3) 4 kg.m2 (about 1 / 1.53). w = reliability (dp1^2 + dp2^2), S = dp_excitation^2 = 1e10:
        ln beta' = ln 1e10 + 0.3 w / (S + w) ln 1.5
        information' = (d S + (1 - d) w) (beta' / beta_hat)^2, d = exp(-Tc / beta_memory) = exp(-0.05)
    and the spool the next sample starts from: 5e-5 (1 - e^-2) m."""
    kq, Ps, Clm, A1, A2 = 1.537e-5, 315e5, 2e-12, 0.002, 0.001
    beta_hat, delta, p1_mean, p2_mean = 1e10, 1e-5, 11e6, 10e6
    share = 0.5 * (1.0 - math.exp(-2.0))
    x_mean = 5e-5 * (1.0 - share)
    omega = 2.0 * delta / TC
    leak = Clm * (p1_mean - p2_mean)
    q1, q2 = kq * math.sqrt(Ps - p1_mean) * x_mean, kq * math.sqrt(p2_mean) * x_mean
    dp1 = beta_hat * TC / V1_MID * (q1 - A1 * J_MID * omega - leak)
    dp2 = beta_hat * TC / V2_MID * (A2 * J_MID * omega - q2 + leak)
    assert dp1 == pytest.approx(-1.175e5, rel=1e-3) and dp2 == pytest.approx(1.185e5, rel=1e-3)
    C1 = (22.0 + 20.0 / 3.0) * 4.0
    omega_h_per_root_pascal = math.sqrt(J_MID ** 2 * (A1 ** 2 / V1_MID + A2 ** 2 / V2_MID) / C1)
    reliability = 1.0 / ((omega_h_per_root_pascal * TC) ** 2 * beta_hat)
    assert 1.0 / reliability == pytest.approx(1.53, rel=0.01)
    weight, S = reliability * (dp1 ** 2 + dp2 ** 2), 1e10
    beta_next = beta_hat * math.exp(0.3 * weight / (S + weight) * math.log(1.5))
    decay = math.exp(-0.05)
    information_next = (decay * S + (1.0 - decay) * weight) * (beta_next / beta_hat) ** 2

    ctrl = pid_law.PIDController({"beta_e": 1e9, "beta_e_max": 30e9, "beta_adaptation": 0.3,
                                  "beta_memory": 0.1, "dp_excitation": 1e5}, TC)
    # (i_i, d, y, samples, h, q, i_held, beta_hat, information, x_spool, theta, p1, p2) before the sample
    ctrl.state = (0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.1, beta_hat, 0.0, 0.0,
                  THETA_MID - delta, p1_mean - 0.75 * dp1, p2_mean - 0.75 * dp2)
    ctrl.advance((THETA_MID, 0.0, 0.0, 0.0), (THETA_MID + delta, omega, p1_mean + 0.75 * dp1, p2_mean + 0.75 * dp2), 0.0)
    assert ctrl.state[7] == pytest.approx(beta_next, rel=1e-9)
    assert ctrl.state[8] == pytest.approx(information_next, rel=1e-9)
    assert ctrl.state[9] == pytest.approx(5e-5 * (1.0 - math.exp(-2.0)), rel=1e-12)


def test_the_first_sample_leaves_the_estimate_alone():
    """No previous sample: nothing to compare the pressures' change with."""
    ctrl = pid_law.PIDController({"beta_adaptation": 0.3}, TC)
    ctrl.advance((THETA_MID, 0.0, 0.0, 0.0), (THETA_MID + 0.01, 0.5, 5e6, 7e6), 0.0)
    assert ctrl.state[7] == 1e9 and ctrl.state[8] == 0.0


def test_no_adaptation_leaves_the_estimate_and_its_memory_alone():
    """beta_adaptation = 0: beta_hat stays, and the excitation's running mean is not even kept."""
    ctrl = pid_law.PIDController({"beta_adaptation": 0.0}, TC)
    ctrl.state = (0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.1, 1e9, 0.0, 0.0, THETA_MID, 10e6, 10e6)
    ctrl.advance((THETA_MID, 0.0, 0.0, 0.0), (THETA_MID + 1e-3, 0.2, 11e6, 9e6), 0.0)
    assert ctrl.state[7] == 1e9 and ctrl.state[8] == 0.0


def test_the_gains_are_built_on_the_nearest_power_of_the_schedule_step():
    """beta_hat = 1e9 exp(0.068): ln(beta_hat / beta_e) / 0.02 = 3.4, the nearest whole step 3, so
    the gains are built on 1e9 exp(0.06). Below omega_c = 25 rad/s (the dead time's bound,
    0.25 / (1.5 Tc + tau_v)) the rule's crossover 2 zeta_d omega_h / 2 with zeta_d = 0.35
    sqrt(beta / beta_e_max) and omega_h ~ sqrt(beta) grows as beta (5.3 rad/s at 1e9), and Kp =
    omega_c / G_v with it: i_p is exp(0.06) times the one at beta_e for the same small error."""
    ctrl = pid_law.PIDController({"feed_forward": "none"}, TC)
    ref, meas = (THETA_MID + 1e-4, 0.0, 0.0, 0.0), (THETA_MID, 0.0, 5e6, 9e6)
    _, at_start = ctrl.compute(ref, meas)
    assert at_start["beta_e_est"] == 1e9
    ctrl.state = ctrl.state[:7] + (1e9 * math.exp(0.068),) + ctrl.state[8:]
    _, moved = ctrl.compute(ref, meas)
    assert moved["beta_e_est"] == pytest.approx(1e9 * math.exp(0.06), rel=1e-12)
    assert moved["i_p"] / at_start["i_p"] == pytest.approx(math.exp(0.06), rel=1e-9)
    # back below half a step: the gains of beta_e again
    ctrl.state = ctrl.state[:7] + (1e9 * math.exp(0.009),) + ctrl.state[8:]
    _, back = ctrl.compute(ref, meas)
    assert back["beta_e_est"] == 1e9 and back["i_p"] == at_start["i_p"]


def test_full_adaptation_is_accepted():
    assert pid_law.PIDController({"beta_adaptation": 1.0}, TC)._estimate.gain == 1.0


def test_adaptation_above_one_names_it_and_the_value():
    with pytest.raises(ParameterError) as info:
        pid_law.PIDController({"beta_adaptation": 1.5}, TC)
    assert str(info.value) == "beta_adaptation = 1.5: must lie in [0, 1]"
    assert info.value.name == "beta_adaptation" and info.value.value == 1.5
