"""The gain rules and the bulk-modulus estimate (docs/controller.md section 7), against numbers
worked out by hand from the paper's nominal parameters:

J at mid-stroke (theta = 22.5 deg, phase 122.5 deg): y = sqrt(0.98^2 + 0.85^2 - 2 0.98 0.85 cos 122.5 deg)
= 1.60564 m, J = 0.98 0.85 sin 122.5 deg / y = 0.43755 m; V1 = 5e-4 + 0.002 0.5 = 1.5e-3 m3,
V2 = 5e-4 + 0.001 0.5 = 1.0e-3 m3; C1 = (22 + 20/3) 2^2 = 114.667 kg.m2.
omega_h^2 = beta J^2 (A1^2/V1 + A2^2/V2) / C1 = 15e9 0.191451 3.66667e-3 / 114.667 = 91830 -> 303.03 rad/s.
"""
import math

import pytest
from known_losses import known_loss

from controller_fmu import pid_law, sliding_mode_law, smc_gain_rule
from controller_fmu.bulk_modulus_estimate import MAX_RATIO_PER_SAMPLE, SETTINGS, BulkModulusEstimate, check_settings, updated_log_bulk_modulus
from plant_fmu import arm_model
from slave_support.specs import ParameterError

TC = 0.005
J_MID = 0.98 * 0.85 * math.sin(math.radians(122.5)) / math.sqrt(0.98 ** 2 + 0.85 ** 2 - 2 * 0.98 * 0.85 * math.cos(math.radians(122.5)))
C1 = (22.0 + 20.0 / 3.0) * 4.0
OMEGA_H_15E9 = math.sqrt(15e9 * J_MID ** 2 * (0.002 ** 2 / 1.5e-3 + 0.001 ** 2 / 1.0e-3) / C1)


def test_hand_values_of_the_geometry():
    assert J_MID == pytest.approx(0.43755, rel=1e-4)
    assert OMEGA_H_15E9 == pytest.approx(303.03, rel=1e-4)


def test_hydraulic_natural_frequency_by_hand_and_its_square_root_law():
    p = sliding_mode_law.default_parameters()
    assert arm_model.hydraulic_natural_frequency(p, 15e9) == pytest.approx(OMEGA_H_15E9, rel=1e-9)
    assert arm_model.hydraulic_natural_frequency(p, 1.5e9) == pytest.approx(OMEGA_H_15E9 / math.sqrt(10.0), rel=1e-9)
    heavy = dict(p, M=33.0)
    assert arm_model.hydraulic_natural_frequency(heavy, 15e9) == pytest.approx(
        OMEGA_H_15E9 * math.sqrt(C1 / ((33.0 + 20.0 / 3.0) * 4.0)), rel=1e-9)


def test_smc_gains_by_hand():
    p = sliding_mode_law.default_parameters()
    g = smc_gain_rule.model_gains(p, 15e9, TC)
    assert g["w1"] == pytest.approx(0.6 * OMEGA_H_15E9, rel=1e-9)  # omega_h Tc = 1.515 < pi/2
    stiff = smc_gain_rule.model_gains(p, 30e9, TC)  # omega_h Tc = 2.143 > pi/2
    assert stiff["w1"] == pytest.approx(0.6 * (OMEGA_H_15E9 * math.sqrt(2.0)) ** 2 * TC / (math.pi / 2.0), rel=1e-9)
    assert g["w2"] == pytest.approx(20.0 * g["w1"], rel=1e-12)  # 0.1 / Tc = 20 rad/s
    soft = smc_gain_rule.model_gains(p, 1.5e9, TC)  # omega_h Tc = 0.479
    assert soft["w1"] == pytest.approx(0.6 * OMEGA_H_15E9 / math.sqrt(10.0), rel=1e-9)
    assert g["w3"] == pytest.approx(0.002 * J_MID / C1, rel=1e-9)  # 1/k = 7.614e-6
    assert g["lam"] == pytest.approx(140.0, rel=1e-12)
    assert g["phi"] == pytest.approx(1.5 * OMEGA_H_15E9, rel=1e-9)
    assert g["K"] / g["phi"] == pytest.approx(1.0 / (3.0 * TC), rel=1e-12)


def test_a_given_gain_overrides_the_rule_and_the_rest_follow_it():
    p = dict(sliding_mode_law.default_parameters(), lam=90.0)
    resolved = smc_gain_rule.resolve_gains(p, 3e9, TC)
    assert resolved["lam"] == 90.0
    assert resolved["w1"] == pytest.approx(0.6 * OMEGA_H_15E9 / math.sqrt(5.0), rel=1e-9)


def test_the_law_and_its_outputs_use_the_rule_at_the_models_beta():
    ctrl = sliding_mode_law.SlidingModeController(dict(sliding_mode_law.default_parameters(), beta_e=1.5e9), TC)
    assert ctrl.gains["w1"] == pytest.approx(0.6 * OMEGA_H_15E9 / math.sqrt(10.0), rel=1e-9)
    _, out = ctrl.compute((0.3, 0.0, 0.0, 0.0), (0.29, 0.0, 100e5, 150e5))
    assert out["beta_e_est"] == 1.5e9


def test_pid_gains_by_hand():
    """docs/controller.md 7.4. Holding pressure at mid-stroke p_hold = (22 + 10) 9.81 2 cos 22.5 deg /
    (0.002 J) = 662,834 Pa; velocity gain G_v = kq K_I sqrt((Ps - p_hold) / (1 + 0.5^3)) / (A1 J)
    = 1.537e-5 5e-4 5235.6 / 8.7510e-4 = 0.045978 rad/s per mA. omega_h at 30e9 = 303.03 sqrt 2 =
    428.55 rad/s: Kpf = 2 0.35 A1 J / (G_v C1 428.55) = 2.7112e-7 mA/Pa. Design oil 1e9: zeta_d =
    0.35 sqrt(1/30) = 0.0639, omega_h = 303.03 / sqrt 15 = 78.24 rad/s, crossover = zeta_d omega_h =
    5.000 rad/s (gain margin 2), below the dead-time bound 0.25 / (1.5 0.005 + 0.0025) = 25 rad/s."""
    p_hold = 32.0 * 9.81 * 2.0 * math.cos(math.radians(22.5)) / (0.002 * J_MID)
    G_v = 1.537e-5 * 5e-4 * math.sqrt((315e5 - p_hold) / 1.125) / (0.002 * J_MID)
    assert G_v == pytest.approx(0.045978, rel=1e-4)
    Kpf = 2.0 * 0.35 * 0.002 * J_MID / (G_v * C1 * OMEGA_H_15E9 * math.sqrt(2.0))
    assert Kpf == pytest.approx(2.7112e-7, rel=1e-4)
    crossover = 0.35 * math.sqrt(1.0 / 30.0) * OMEGA_H_15E9 / math.sqrt(15.0)
    assert crossover == pytest.approx(5.000, rel=1e-3)
    g = pid_law.pid_gains({"M": 22.0, "beta_e": 1e9, "beta_e_max": 30e9}, TC)
    assert g["Kp"] == pytest.approx(crossover / G_v, rel=1e-9)
    assert g["Ki"] == pytest.approx(0.2 * crossover * crossover / G_v, rel=1e-9)
    # The integral acts within the error the leakage at full supply leaves the P loop with:
    # Clm Ps / (A1 J K_v) = 2e-12 315e5 / (8.7510e-4 5.000) = 0.014399 rad (0.825 deg).
    assert g["integral_window"] == pytest.approx(2e-12 * 315e5 / (0.002 * J_MID * crossover), rel=1e-9)
    assert g["integral_window"] == pytest.approx(0.014399, rel=1e-3)
    assert g["Kpf"] == pytest.approx(Kpf, rel=1e-9)
    assert g["tau_hp"] == pytest.approx(2.0 / crossover, rel=1e-9)
    assert g["t_lead"] == pytest.approx(0.0025 + 0.0025, rel=1e-12)
    # The braking curve and the rate limit: the metered bounds (tests/test_startup_profiles.py's
    # load pressures, 10 bar in reserve) for 1.5 M = 33 kg at 80 %: C1 = (33 + 20/3) 4 = 158.67,
    # hold (33 + 10) 9.81 2 cos 22.5 deg / (0.002 J) = 8.907 bar, 0.8 A1 J / C1 = 0.44121 rad/s2 per
    # bar; up (270 - 8.907), (8.907 + 28.125); down (8.907 + 146.25), (196.875 - 8.907) bar.
    per_bar = 0.8 * 0.002 * J_MID / ((33.0 + 20.0 / 3.0) * 4.0) * 1e5
    hold = 43.0 * 9.81 * 2.0 * math.cos(math.radians(22.5)) / (0.002 * J_MID) / 1e5
    assert (per_bar, hold) == pytest.approx((0.44121, 8.907), rel=1e-4)
    assert (g["accel_up"], g["decel_up"], g["accel_down"], g["decel_down"]) == pytest.approx(
        ((270.0 - hold) * per_bar, (hold + 28.125) * per_bar, (hold + 146.25) * per_bar, (196.875 - hold) * per_bar), rel=1e-6)
    assert (g["accel_up"], g["decel_up"], g["accel_down"], g["decel_down"]) == pytest.approx((115.20, 16.340, 68.460, 82.937), rel=1e-4)
    # Told the paper's oil (15e9): zeta_d = 0.35 sqrt(0.5), 2 zeta_d omega_h / 2 = 75 rad/s, so the
    # dead time sets the crossover, 25 rad/s; Kpf stays the stiff end's.
    told = pid_law.pid_gains({"M": 22.0, "beta_e": 15e9, "beta_e_max": 30e9}, TC)
    assert told["Kp"] == pytest.approx(25.0 / G_v, rel=1e-9)
    assert told["Kpf"] == g["Kpf"]
    # The defaults take the rule; a gain set wins over it (as the SMC's); given keeps what is set.
    assert pid_law.PIDController({}, TC).params["Kp"] == pytest.approx(crossover / G_v, rel=1e-9)
    assert pid_law.PIDController({"Kp": 300.0}, TC).params["Kp"] == 300.0
    assert pid_law.PIDController({"Kp": 300.0}, TC).params["Kpf"] == pytest.approx(Kpf, rel=1e-9)
    assert pid_law.PIDController({"gain_rule": "given", "Kp": 10.0}, TC).params["Kp"] == 10.0
    assert pid_law.PIDController({"gain_rule": "given", "Kp": 10.0}, TC).params["Kpf"] == 0.0


# --- the bulk-modulus estimate -------------------------------------------------------------------

BOUNDS = (math.log(2e8), math.log(5e10))


def _update(log_beta, dp_measured, dp_predicted, gain, dp_scale, information=0.0, reliability=1.0, decay=0.95):
    return updated_log_bulk_modulus(log_beta, information, dp_measured, dp_predicted, gain, reliability, dp_scale, decay, *BOUNDS)


def test_a_fully_excited_sample_moves_the_log_estimate_by_gain_times_the_log_ratio():
    """dp_meas = 0.5 dp_pred in both chambers, excitation w = 1e12 + 0.25e12 Pa^2 against the
    prior dp_scale^2 = 1e6 Pa^2 (no recent excitation): ln beta moves by 0.3 w / (1e6 + w) ln 0.5,
    and the running mean becomes 0.95 1e6 + 0.05 w, rescaled by (beta_after / beta_before)^2 (the
    predicted changes it remembers scale with the estimate)."""
    log_beta = math.log(15e9)
    after, information = _update(log_beta, (0.5e6, -0.25e6), (1e6, -0.5e6), 0.3, 1e3)
    w = 1.25e12
    assert after - log_beta == pytest.approx(0.3 * w / (1e6 + w) * math.log(0.5), rel=1e-12)
    assert information == pytest.approx((0.95 * 1e6 + 0.05 * w) * 0.5 ** (2 * 0.3 * w / (1e6 + w)), rel=1e-12)


def test_least_squares_ratio_over_the_two_chambers():
    """Chamber 1 says ratio 2, chamber 2 ratio 0.5, chamber 2 twice as excited:
    ratio = (2 1 + 0.5 4) / (1 + 4) = 0.8 (pressures in units of 1e5 Pa)."""
    after, _ = _update(math.log(1e9), (2e5, 1e5), (1e5, 2e5), 1.0, 1e-9)
    assert after - math.log(1e9) == pytest.approx(math.log(0.8), rel=1e-9)


def test_a_period_excited_far_less_than_the_recent_ones_barely_moves_it():
    """A 1 bar period (w = 1e10 Pa^2) reading ratio 2: after a hold (S = dp_scale^2 = 1e6) it moves
    ln beta by 0.3 (1e10 / (1e6 + 1e10)) ln 2; after periods of 30 bar (S = 9e12) by
    0.3 (1e10 / (9e12 + 1e10)) ln 2, 900 times less."""
    log_beta = math.log(5e9)
    after_hold, _ = _update(log_beta, (2e5, 0.0), (1e5, 0.0), 0.3, 1e3)
    after_moves, _ = _update(log_beta, (2e5, 0.0), (1e5, 0.0), 0.3, 1e3, information=9e12)
    assert after_hold - log_beta == pytest.approx(0.3 * 1e10 / (1e6 + 1e10) * math.log(2.0), rel=1e-12)
    assert after_moves - log_beta == pytest.approx(0.3 * 1e10 / (9e12 + 1e10) * math.log(2.0), rel=1e-12)


def test_the_memory_decays_and_reliability_takes_the_weight_down():
    log_beta = math.log(5e9)
    # unexcited: no move, the running mean decays towards the prior
    assert _update(log_beta, (5e5, 5e5), (0.0, 0.0), 0.3, 1e5, information=4e12) == (log_beta, 0.95 * 4e12)
    assert _update(log_beta, (5e5, 5e5), (0.0, 0.0), 0.3, 1e5, information=0.0) == (log_beta, 0.95 * 1e10)
    # no adaptation: no move, the running mean still follows the excitation
    assert _update(log_beta, (5e5, 5e5), (1e5, 1e5), 0.0, 1e5) == (log_beta, 0.95 * 1e10 + 0.05 * 2e10)
    # reliability 0.25: w = 0.25 x 2e10; the estimate rises by 2^0.1, the memory by 2^0.2
    after, information = _update(log_beta, (2e5, 2e5), (1e5, 1e5), 0.3, 1e5, reliability=0.25)
    assert after - log_beta == pytest.approx(0.3 * 5e9 / (1e10 + 5e9) * math.log(2.0), rel=1e-12)
    assert information == pytest.approx((0.95 * 1e10 + 0.05 * 5e9) * 2.0 ** 0.2, rel=1e-12)
    # a weak sample (w = 1e4) against the prior 1e10: the estimate barely moves
    weak, _ = _update(log_beta, (200.0, 0.0), (100.0, 0.0), 0.3, 1e5)
    assert weak - log_beta == pytest.approx(0.3 * (1e4 / (1e4 + 1e10)) * math.log(2.0), rel=1e-9)


def test_one_sample_moves_it_by_at_most_the_ratio_cap_and_never_past_the_bounds():
    log_beta = math.log(5e9)
    after, _ = _update(log_beta, (-1e7, 0.0), (1e6, 0.0), 1.0, 1e-9)  # a negative ratio
    assert after - log_beta == pytest.approx(-math.log(MAX_RATIO_PER_SAMPLE), rel=1e-9)
    assert _update(math.log(4.9e10), (1e8, 0.0), (1e6, 0.0), 1.0, 1e-9)[0] == BOUNDS[1]
    assert _update(math.log(2.1e8), (1e4, 0.0), (1e6, 0.0), 1.0, 1e-9)[0] == BOUNDS[0]


def test_the_estimate_as_a_controller_runs_it_takes_its_reliability_from_the_swing():
    """BulkModulusEstimate with beta_memory -Tc / ln 0.95 (decay 0.95 per sample) and omega_h such
    that (omega_h Tc)^2 = 4 at 5e9 Pa: reliability 1/4, so the sample of the reliability case above
    moves beta_hat by 2^0.1 and the memory by 2^0.2; with omega_h Tc below 1 the reliability is 1:
    w = 2e10 against S = 1e10, beta_hat moves by 2^(0.3 x 2/3) = 2^0.2. beta_adaptation 0 keeps it."""
    settings = {"beta_adaptation": 0.3, "beta_memory": -TC / math.log(0.95), "dp_excitation": 1e5}
    swinging = BulkModulusEstimate(settings, TC, 2e8, 5e10, 2.0 / (TC * math.sqrt(5e9)))
    beta, information = swinging.updated(5e9, 0.0, (2e5, 2e5), (1e5, 1e5))
    assert beta == pytest.approx(5e9 * 2.0 ** 0.1, rel=1e-12)
    assert information == pytest.approx((0.95 * 1e10 + 0.05 * 5e9) * 2.0 ** 0.2, rel=1e-12)
    slow = BulkModulusEstimate(settings, TC, 2e8, 5e10, 0.5 / (TC * math.sqrt(5e9)))
    assert slow.updated(5e9, 0.0, (2e5, 2e5), (1e5, 1e5))[0] == pytest.approx(5e9 * 2.0 ** 0.2, rel=1e-12)
    bounded = BulkModulusEstimate(dict(settings, beta_adaptation=1.0), TC, 1e9, 6e9, 0.0)
    assert bounded.updated(5e9, 0.0, (4e5, 4e5), (1e5, 1e5))[0] == pytest.approx(6e9, rel=1e-12)
    assert BulkModulusEstimate(dict(settings, beta_adaptation=0.0), TC, 2e8, 5e10, 0.0).gain == 0.0


def test_the_estimates_settings_are_the_same_specs_in_both_laws_and_adaptation_stops_at_one():
    """bulk_modulus_estimate.SETTINGS is each law's spec of beta_adaptation, beta_memory and
    dp_excitation (one home); a share of 1 removes the whole log-error and is accepted, anything
    above overshoots the measured ratio and is refused naming the variable and the value."""
    smc_specs = {spec.name: spec for spec in sliding_mode_law.GAINS}
    pid_specs = {spec.name: spec for spec in pid_law.PIDController.PARAMETERS}
    for spec in SETTINGS:
        assert smc_specs[spec.name] is spec and pid_specs[spec.name] is spec
    check_settings({"beta_adaptation": 1.0})
    with pytest.raises(ParameterError) as info:
        check_settings({"beta_adaptation": 1.0000001})
    assert (info.value.name, info.value.value) == ("beta_adaptation", 1.0000001)
    assert str(info.value) == "beta_adaptation = 1.0000001: must lie in [0, 1]"


def test_the_spool_after_a_held_current_by_hand():
    """arm_model.spool_after_held_current: x_spool e^(-dt/tau_v) + K_I i (1 - e^(-dt/tau_v)); at
    dt = tau_v (2.5 ms) from 1 mm with -4 mA held (K_I 5e-4 m/mA: -2 mm asked), 1e-3 / e - 2e-3 (1 - 1/e) m."""
    plant = arm_model.default_parameters()
    assert arm_model.spool_after_held_current(plant, 1e-3, -4.0, 0.0025) == pytest.approx(1e-3 / math.e - 2e-3 * (1.0 - 1.0 / math.e), rel=1e-12)
    assert arm_model.spool_after_held_current(plant, 1e-3, -4.0, 0.0) == 1e-3


def _soft_oil_estimate():
    """beta_hat / beta_e - 1 over a 2 s sine, plant at 1.5e9 Pa, controller from its default 15e9."""
    from bench.monolithic import simulate_monolithic
    r = simulate_monolithic(2.0, TC, law="smc", plant={"beta_e": 1.5e9}, trajectory={"shape": "sine"})
    assert r["beta_e_est"][1] == 15e9  # the first period holds 0 mA and no output (predictive timing)
    return r["time"], r["beta_e_est"] / 1.5e9 - 1.0


SOFT_OIL_FLOOR = 0.10  # the bound the loss below must stay within (measured 6.9 %)


@known_loss("tests/test_gain_rules.py::test_the_controller_finds_a_soft_oil_within_a_tenth_of_a_second")
def test_the_controller_finds_a_soft_oil_within_a_tenth_of_a_second():
    """Closed loop, plant at 1.5e9 Pa, controller starting from its default 15e9: the estimate is
    within 6 % of the plant's beta_e from 0.1 s on (issue 18 measured 5.8 % from 0.1 s, where the
    start's excitation ends, to 1 s; the estimate without its memory of the excitation reached
    1.3 % by 0.1 s, and fell to a twelfth of a stiff oil's value while the pressures rang after
    the start, section 7.2). Since issue 26 (the start's 65 ms ramps and the flow lead) it is at
    6.9 %, held from 0.1 s until the sine excites it again."""
    t, error = _soft_oil_estimate()
    assert max(abs(error[t >= 0.1])) < 0.06


def test_the_soft_oil_estimate_stays_within_its_floor_and_converges_by_two_seconds():
    """The strict xfail above has a floor: within 10 % from 0.1 s (measured 6.9 %; the estimate
    without its memory fell to a twelfth); and within 2.5 % at 2 s (measured 2.1 %)."""
    t, error = _soft_oil_estimate()
    assert max(abs(error[t >= 0.1])) < SOFT_OIL_FLOOR
    assert abs(error[-1]) < 0.025


@pytest.mark.parametrize("samples", [1.0, 5.0])  # 1: the second sample, the first with a prediction to check
def test_a_moved_estimate_rebuilds_the_gains_and_keeps_e_c_continuous(samples):
    """One sample whose pressures changed half as much as predicted (both chambers, 20 bar
    predicted, no recent excitation): the weight is w = 8e12 Pa^2 / (omega_h Tc)^2 (the swing cut at
    15e9, omega_h Tc = 1.515) against the prior dp_excitation^2 = 1e10 Pa^2, so ln beta_hat moves by
    0.3 w / (1e10 + w) ln 0.5; the gains are the rule's at the new estimate, and e_c = w1 e1 + w2 int e1
    + w3 int e3 is the same with the old gains and the new ones (the change taken up in int e3)."""
    from controller_fmu import sliding_mode_law as law_module
    ctrl = law_module.SlidingModeController(dict(law_module.default_parameters(), startup="none"), TC)
    ref, meas = (0.40, 0.1, 0.0, 0.0), (0.39, 0.08, 120e5, 220e5)
    dp_pred = (20e5, -20e5)
    p_before = (meas[2] - 10e5, meas[3] + 10e5)  # measured change: half the predicted one
    ctrl.state = ctrl.state._replace(samples=samples, p1_pred=p_before[0] + dp_pred[0], p2_pred=p_before[1] + dp_pred[1],
                                     dp1_pred=dp_pred[0], dp2_pred=dp_pred[1], int_e1=2e-3, int_e3=3e4)
    before = dict(ctrl.gains)
    _, out = ctrl.compute(ref, meas)
    ctrl.advance(ref, meas, 5.0, 5.0)
    swing = (OMEGA_H_15E9 * TC) ** 2
    w = 8e12 / swing
    beta = 15e9 * 0.5 ** (0.3 * w / (1e10 + w))
    assert ctrl.bulk_modulus_estimate == pytest.approx(beta, rel=1e-12)
    # the memory of the excitation: the running mean over beta_memory = 0.1 s, rescaled with the estimate
    decay = math.exp(-TC / 0.1)
    assert ctrl.state.information == pytest.approx((decay * 1e10 + (1.0 - decay) * w) * (beta / 15e9) ** 2, rel=1e-12)
    after = ctrl.gains
    assert after == pytest.approx(smc_gain_rule.model_gains(ctrl.params, beta, TC), rel=1e-12)
    int_e1, int_e3 = ctrl.state.int_e1, ctrl.state.int_e3
    e_c_old = before["w1"] * out["e1"] + before["w2"] * int_e1 + before["w3"] * (3e4 + out["e3"] * TC)
    e_c_new = after["w1"] * out["e1"] + after["w2"] * int_e1 + after["w3"] * int_e3
    assert e_c_new == pytest.approx(e_c_old, rel=1e-12)
    assert int_e3 != pytest.approx(3e4 + out["e3"] * TC, rel=1e-6)  # the check has teeth: w2 changed


def test_the_rule_uses_the_stroke_and_the_areas_of_the_controllers_model():
    """A stroke of 0.8 m and a rod side of 0.0012 m2: V1 = 5e-4 + 0.002 0.4, V2 = 5e-4 + 0.0012 0.4."""
    p = dict(sliding_mode_law.default_parameters(), L0=0.8, A2=0.0012)
    J, V1, V2 = arm_model.mid_stroke_lever_and_volumes(p)
    assert (V1, V2) == pytest.approx((5e-4 + 0.002 * 0.4, 5e-4 + 0.0012 * 0.4), rel=1e-12)
    assert arm_model.hydraulic_natural_frequency(p, 15e9) == pytest.approx(
        math.sqrt(15e9 * J * J * (0.002 ** 2 / V1 + 0.0012 ** 2 / V2) / C1), rel=1e-12)
