"""The sliding-mode law's numbers against values worked out apart from its code (issue 14).

Each check restates what docs/controller.md derives (sections 2 to 7) and compares the law with
it at chosen points: the errors and the sliding function from their definitions (eq. 17-19),
the desired load pressure from eq. (22) by hand, b of eq. (21), and above all the defining
property of the control: fed to the plant's own equations (plant_fmu/arm_model.make_derivatives,
pinned by the plant's tests), I = I_eq + I_sw gives ds/dt = -K sw(s), and ds/dt = 0 with K = 0.
The one-period prediction is compared with the plant integrator, the torque estimate and the
spool estimate with their update formulas, the parameter checks with each bound and message.
No FMU, no closed loop: every test here runs in milliseconds (the mutation target runs them
for every mutant, bench/mutation.py).
"""
import math

import pytest

from controller_fmu import sliding_mode_law, smc_gain_rule
from plant_fmu import arm_model
from slave_support.specs import ParameterError

DEG = math.pi / 180.0
TC = 0.005  # s
# K = 0 selects the gain rule's K; this K leaves the switching current below 1e-12 mA, so the
# law is its equivalent control alone.
K_NEGLIGIBLE = 1e-12

# A point in the stroke with every term of ds/dt non-zero: the arm below a moving, accelerating,
# jerking reference, pressures well inside (Pr, Ps) for both flow directions.
REF = (21.0 * DEG, 0.1, -0.3, 2.0)
MEAS = (20.0 * DEG, 0.05, 120e5, 220e5)


def smc(**overrides):
    """The SMC's defaults with the gains the rule gives at the model's beta_e written out (the
    value tests check the law for given gains; tests/test_smc_gain_rule.py checks the rule)."""
    params = sliding_mode_law.default_parameters()
    params.update(overrides)
    return smc_gain_rule.resolve_gains(params, params["beta_e"], TC)


def reference_at(ref, t):
    """The reference t seconds on, from its Taylor series (a cubic: exact)."""
    theta, omega, alpha, jerk = ref
    return (theta + omega * t + alpha * t * t / 2.0 + jerk * t ** 3 / 6.0,
            omega + alpha * t + jerk * t * t / 2.0, alpha + jerk * t, jerk)


def desired_load_pressure(p, theta_d, alpha_d, tau):
    """Eq. (22) with the torque estimate: the load pressure whose torque A1 J p_L holds the
    reference against gravity, the friction offset and tau (docs/controller.md sections 3, 7)."""
    C1 = (p["M"] + p["m"] / 3.0) * p["L"] ** 2
    C2 = (p["M"] + p["m"] / 2.0) * p["g"] * p["L"]
    J = arm_model.cylinder_lever(p, theta_d)
    return (C1 * alpha_d + C2 * math.cos(theta_d) + p["f_c"] * C1 * p["gamma"] - tau) / (p["A1"] * J)


def desired_load_pressure_rate(p, ref, tau, h=1e-5):
    """d p_L,d / dt along the reference, by a central difference of eq. (22)."""
    ahead, behind = reference_at(ref, h), reference_at(ref, -h)
    return (desired_load_pressure(p, ahead[0], ahead[2], tau) - desired_load_pressure(p, behind[0], behind[2], tau)) / (2 * h)


def chamber_volumes_in_stroke(p, theta):
    x = arm_model.piston_position(p, theta)
    x = min(max(x, 0.0), p["L0"])  # the law's model keeps the piston in the stroke
    return p["V0"] + p["A1"] * x, p["V0"] + p["A2"] * (p["L0"] - x)


def orifice_root(dp, p_laminar=1e4):
    """The plant's orifice term of eq. (11) (docs/model.md): sqrt(dp), -sqrt(-dp) for a reversed
    drop, dp / sqrt(p_laminar) within the laminar band |dp| < p_laminar (the plant's default 1e4 Pa)."""
    if abs(dp) < p_laminar:
        return dp / math.sqrt(p_laminar)
    return math.copysign(math.sqrt(abs(dp)), dp)


def flow_gain_b(p, theta, p1, p2, v_positive):
    """b of eq. (21): the load-pressure rate per mA for the flow direction of the command, a drop
    past 0 counted as 0 (docs/controller.md section 2)."""
    V1, V2 = chamber_volumes_in_stroke(p, theta)
    if v_positive:
        g1, g2 = orifice_root(max(p["Ps"] - p1, 0.0)), orifice_root(max(p2 - p["Pr"], 0.0))
    else:
        g1, g2 = orifice_root(max(p1 - p["Pr"], 0.0)), orifice_root(max(p["Ps"] - p2, 0.0))
    return p["beta_e"] * p["kq"] * p["K_I"] * (g1 / V1 + p["A2"] / p["A1"] * g2 / V2)


def switching(p, s):
    r = s / p["phi"]
    return {"sign": math.copysign(1.0, s) if s else 0.0, "sat": max(-1.0, min(1.0, r)), "tanh": math.tanh(r)}[p["switching"]]


def sliding_function(p, ref, meas, integrals, tau):
    """s = de_c/dt + lambda e_c with e_c = w1 e1 + w2 int e1 + w3 int e3 (eq. 17-19, read as in
    docs/controller.md section 3)."""
    e1, e1_dot = meas[0] - ref[0], meas[1] - ref[1]
    e3 = meas[2] - p["A2"] / p["A1"] * meas[3] - desired_load_pressure(p, ref[0], ref[2], tau)
    e_c = p["w1"] * e1 + p["w2"] * integrals[0] + p["w3"] * integrals[1]
    return p["w1"] * e1_dot + p["w2"] * e1 + p["w3"] * e3 + p["lam"] * e_c


def plant_without_friction(p):
    plant = arm_model.default_parameters()
    plant.update({name: p[name] for name in sliding_mode_law.MODEL_PARAMETER_NAMES}, b1=0.0, b2=0.0)
    return plant


# The law takes the flow the piston's motion needs at the velocity the reference reaches when the
# held current's flow arrives: Tc/2 (the hold's mean delay) + tau_v (the static valve model's
# spool lag) later, 2.5 + 2.5 = 5 ms here (docs/controller.md section 9).
FLOW_LEAD = 0.5 * TC + 0.0025  # s


def sliding_rate_on_the_plant(p, ref, meas, i_valve, tau, flow_lead=FLOW_LEAD):
    """ds/dt when the current i_valve (mA) drives the plant's own equations with a static valve
    (spool at K_I I) and the torque tau on the arm: docs/controller.md section 4, term by term;
    the chambers' pressure rates taken with the piston at omega + flow_lead alpha_ref, the
    velocity for which the law meters the flow (friction is left out, so the arm's acceleration
    does not depend on omega)."""
    derivatives = arm_model.make_derivatives(plant_without_friction(p))
    omega_dot = derivatives(tuple(meas) + (p["K_I"] * i_valve,), i_valve, tau)[1]
    ahead = (meas[0], meas[1] + flow_lead * ref[2], meas[2], meas[3], p["K_I"] * i_valve)
    _, _, p1_dot, p2_dot, _ = derivatives(ahead, i_valve, tau)
    ratio = p["A2"] / p["A1"]
    e1, e1_dot = meas[0] - ref[0], meas[1] - ref[1]
    e3 = meas[2] - ratio * meas[3] - desired_load_pressure(p, ref[0], ref[2], tau)
    e3_dot = p1_dot - ratio * p2_dot - desired_load_pressure_rate(p, ref, tau)
    e_c_dot = p["w1"] * e1_dot + p["w2"] * e1 + p["w3"] * e3
    return p["w1"] * (omega_dot - ref[2]) + p["w2"] * e1_dot + p["w3"] * e3_dot + p["lam"] * e_c_dot


def int_e1_for(p, ref, meas, int_e3, tau, s_target):
    """The int e1 (rad.s) that puts s at s_target: s depends on it through lambda w2 int e1."""
    s0 = sliding_function(p, ref, meas, (0.0, int_e3), tau)
    return (s_target - s0) / (p["lam"] * p["w2"])


# --- the equivalent and switching control on the plant's equations ---------------------------

@pytest.mark.parametrize("switching_name", ["sat", "tanh", "sign"])
@pytest.mark.parametrize("s_target", [-350.0, -150.0, -40.0, -0.5, 0.5, 30.0, 150.0, 250.0])
@pytest.mark.parametrize("tau", [0.0, -150.0])
def test_the_current_makes_ds_dt_equal_minus_K_sw_s_on_the_plant(switching_name, s_target, tau):
    """The law's whole purpose (eq. 27): I = I_eq + I_sw gives ds/dt = -K sw(s) on the model,
    inside and outside the boundary layer, both flow directions (s > 0: v < 0 here), with and
    without a torque estimate (which must enter both p_L,d and the arm's acceleration)."""
    p = smc(switching=switching_name, f_c=0.4, gamma=3.0, Pr=3e5, accel_model="pressure")
    int_e3 = 2e4
    integrals = (int_e1_for(p, REF, MEAS, int_e3, tau, s_target), int_e3)
    i, returned, out = sliding_mode_law.make_law(p, TC)(REF, MEAS, integrals, 0.0, False, tau)
    assert returned == integrals  # only the surface start on the first sample changes them
    assert out["s"] == pytest.approx(s_target, abs=1e-9)
    assert sliding_function(p, REF, MEAS, integrals, tau) == pytest.approx(s_target, abs=1e-9)
    ds_dt = sliding_rate_on_the_plant(p, REF, MEAS, i, tau)
    # ds/dt is made of terms of order 1e4 (lambda de_c/dt, w3 dp_L/dt); 1e-3 is the finite
    # difference of dp_L,d/dt and rounding, 1e-7 of K.
    assert ds_dt == pytest.approx(-p["K"] * switching(p, s_target), abs=1e-3)
    # The parts: I_sw = -K sw(s) / (w3 b) with b for the direction of the whole command.
    b = flow_gain_b(p, MEAS[0], MEAS[2], MEAS[3], v_positive=i >= 0.0)
    assert out["i_sw"] == pytest.approx(-p["K"] * switching(p, s_target) / (p["w3"] * b), rel=1e-12, abs=1e-15)
    assert out["i_eq"] + out["i_sw"] == i
    assert out["tau_est"] == tau
    if abs(s_target) > 2.0 * p["phi"]:  # the switching term decides the direction: both are checked
        assert (i > 0.0) == (s_target < 0.0)


def test_equivalent_control_alone_holds_ds_dt_at_zero_for_each_flow_direction():
    """K = 0: I_eq gives ds/dt = 0. Two points whose I_eq has opposite signs check both
    choices of the orifice openings (eq. 11) in b."""
    p = smc(K=K_NEGLIGIBLE, accel_model="pressure")
    signs = set()
    for ref in (REF, (19.0 * DEG, -0.1, 0.3, -2.0)):
        i, _, out = sliding_mode_law.make_law(p, TC)(ref, MEAS, (0.0, 0.0), 0.0, False, 0.0)
        assert abs(out["i_sw"]) < 1e-12
        assert sliding_rate_on_the_plant(p, ref, MEAS, i, 0.0) == pytest.approx(0.0, abs=1e-3)
        signs.add(i > 0.0)
    assert signs == {True, False}


def test_errors_and_desired_load_pressure_by_hand():
    """e1 = theta - theta_d, e3 = p1 - (A2/A1) p2 - p_L,d, p_L,d of eq. (22) with every term
    (alpha_d, gravity, the friction offset f_c C1 gamma, the torque estimate)."""
    p = smc(f_c=0.5, gamma=4.0)
    tau = 80.0
    _, _, out = sliding_mode_law.make_law(p, TC)(REF, MEAS, (0.0, 0.0), 0.0, False, tau)
    C1, C2 = (22.0 + 20.0 / 3.0) * 4.0, (22.0 + 10.0) * 9.81 * 2.0  # (M + m/3) L^2, (M + m/2) g L
    J = arm_model.cylinder_lever(p, REF[0])
    p_load_ref = (C1 * -0.3 + C2 * math.cos(REF[0]) + 0.5 * C1 * 4.0 - 80.0) / (0.002 * J)
    assert out["p_load_ref"] == pytest.approx(p_load_ref, rel=1e-12)
    assert out["e1"] == pytest.approx(-1.0 * DEG, rel=1e-12)
    assert out["e3"] == pytest.approx(120e5 - 0.5 * 220e5 - p_load_ref, rel=1e-12)


def test_sign_switching_is_zero_on_the_surface():
    """sign(0) = 0: on the surface exactly (reference = measurement, p_L = p_L,d to the bit,
    integrals 0) there is no switching current."""
    p = smc(switching="sign")
    theta_d = 20.0 * DEG
    C1, C2 = arm_model.inertia_and_gravity(p)
    _, J, _ = arm_model.cylinder_geometry(p, theta_d)
    p1 = (C1 * 0.0 + C2 * math.cos(theta_d) + 0.0 - 0.0) / (p["A1"] * J)  # the law's p_L,d, same rounding
    law = sliding_mode_law.make_law(p, TC)
    _, _, out = law((theta_d, 0.0, 0.0, 0.0), (theta_d, 0.0, p1, 0.0), (0.0, 0.0), 0.0, False, 0.0)
    assert out["s"] == 0.0 and out["e3"] == 0.0
    assert out["i_sw"] == 0.0


def test_volumes_stay_in_the_stroke_when_the_measured_angle_leaves_it():
    """A measured angle past either end of the stroke: b uses the volumes of the piston at that
    end (V1 = V0 or V2 = V0), not a negative chamber. (The default 1 m stroke is longer than the
    geometry allows at the top, so a 0.4 m stroke is used here.)"""
    p = smc(L0=0.4)
    for theta in (-40.0 * DEG, 80.0 * DEG):
        x = arm_model.piston_position(p, theta)
        assert x < 0.0 or x > p["L0"]
        meas = (theta, 0.0, 120e5, 220e5)
        ref = (theta, 0.0, 0.0, 0.0)
        s_target = 2.0 * p["phi"]  # outside the boundary layer: sat = 1
        integrals = (int_e1_for(p, ref, meas, 0.0, 0.0, s_target), 0.0)
        i, _, out = sliding_mode_law.make_law(p, TC)(ref, meas, integrals, 0.0, False, 0.0)
        b = flow_gain_b(p, theta, 120e5, 220e5, v_positive=i >= 0.0)
        assert out["i_sw"] == pytest.approx(-p["K"] / (p["w3"] * b), rel=1e-12)


@pytest.mark.parametrize("p1, p2", [(320e5, 220e5), (120e5, -1e5), (-1e5, 220e5), (120e5, 330e5), (315e5 - 4e3, 220e5),
                                    (120e5, 2e5 + 3e3)])
def test_orifice_terms_are_the_plants_when_a_pressure_leaves_the_supply_range(p1, p2):
    """A measured pressure past Ps or Pr: that orifice's term is 0 (its drop counted as 0, not
    reversed, and no 1e3 Pa floor), and within p_laminar of a drop of 0 the plant's laminar line
    (both directions: s = +-2 phi picks the direction; a tank pressure Pr > 0 enters p2 - Pr, p1 - Pr)."""
    p = smc(Pr=2e5)
    meas = (20.0 * DEG, 0.0, p1, p2)
    ref = (20.0 * DEG, 0.0, 0.0, 0.0)
    for s_target in (2.0 * p["phi"], -2.0 * p["phi"]):
        integrals = (int_e1_for(p, ref, meas, 0.0, 0.0, s_target), 0.0)
        i, _, out = sliding_mode_law.make_law(p, TC)(ref, meas, integrals, 0.0, False, 0.0)
        b = flow_gain_b(p, meas[0], p1, p2, v_positive=i >= 0.0)
        assert out["i_sw"] == pytest.approx(-p["K"] * math.copysign(1.0, s_target) / (p["w3"] * b), rel=1e-12)


def test_where_no_current_moves_s_the_law_asks_none():
    """p1 = Ps and p2 = Pr with the command extending: both orifice drops are 0, b = 0, and the
    law's v gives no current (not a division by zero); retracting, the drops are whole again."""
    p = smc(Pr=2e5)
    meas = (20.0 * DEG, 0.0, p["Ps"], p["Pr"])
    ref = (20.0 * DEG, 0.0, 0.0, 0.0)
    assert flow_gain_b(p, meas[0], p["Ps"], p["Pr"], v_positive=True) == 0.0
    integrals = (int_e1_for(p, ref, meas, 0.0, 0.0, -2.0 * p["phi"]), 0.0)  # s < 0: v_sw > 0, extending
    i, _, out = sliding_mode_law.make_law(p, TC)(ref, meas, integrals, 0.0, False, 0.0)
    assert i == 0.0 and out["i_sw"] == 0.0
    integrals = (int_e1_for(p, ref, meas, 0.0, 0.0, 2.0 * p["phi"]), 0.0)
    i, _, out = sliding_mode_law.make_law(p, TC)(ref, meas, integrals, 0.0, False, 0.0)
    assert i < 0.0 and out["i_sw"] == pytest.approx(-p["K"] / (p["w3"] * flow_gain_b(p, meas[0], p["Ps"], p["Pr"], False)), rel=1e-12)


def test_flow_direction_is_chosen_by_the_sign_of_the_whole_command():
    """v = v_eq + v_sw a hair above 0 (0.5 Pa/s of load-pressure rate, the switching part
    cancelling the equivalent part): the openings are those of v >= 0 (supply to chamber 1);
    at -0.5 those of v < 0. s is placed inside the boundary layer to make v what is wanted."""
    p = smc()
    i_eq, _, _ = sliding_mode_law.make_law(smc(K=K_NEGLIGIBLE), TC)(REF, MEAS, (0.0, 0.0), 0.0, False, 0.0)
    v_eq = i_eq * flow_gain_b(p, MEAS[0], MEAS[2], MEAS[3], v_positive=i_eq >= 0.0)
    for v, positive in ((0.5, True), (-0.5, False)):
        s_target = p["phi"] * p["w3"] * (v_eq - v) / p["K"]  # v_sw = -K s / (phi w3) = v - v_eq
        assert abs(s_target) < p["phi"]
        integrals = (int_e1_for(p, REF, MEAS, 0.0, 0.0, s_target), 0.0)
        _, _, out = sliding_mode_law.make_law(p, TC)(REF, MEAS, integrals, 0.0, False, 0.0)
        b = flow_gain_b(p, MEAS[0], MEAS[2], MEAS[3], v_positive=positive)
        other = flow_gain_b(p, MEAS[0], MEAS[2], MEAS[3], v_positive=not positive)
        assert abs(b / other - 1.0) > 0.1  # the two directions give different b
        assert (out["i_eq"] + out["i_sw"]) * b == pytest.approx(v, abs=1e-3)
        assert out["i_sw"] == pytest.approx(-p["K"] * out["s"] / p["phi"] / (p["w3"] * b), rel=1e-12)


# --- the integrator start ----------------------------------------------------------------------

def test_surface_start_sets_int_e3_so_that_s_is_zero_on_the_first_sample():
    """integrator_init = surface: on the first sample int e3 is chosen so that s = 0
    (docs/controller.md section 5): lambda w3 int e3 = -(de_c/dt + lambda (w1 e1 + w2 int e1))."""
    p = smc()
    law = sliding_mode_law.make_law(p, TC)
    integrals = (2e-3, 5e4)
    _, (int_e1, int_e3), out = law(REF, MEAS, integrals, 0.0, True, 30.0)
    assert int_e1 == 2e-3
    assert out["s"] == pytest.approx(0.0, abs=1e-9)
    assert sliding_function(p, REF, MEAS, (int_e1, int_e3), 30.0) == pytest.approx(0.0, abs=1e-9)
    # the value by hand: de_c/dt = w1 e1_dot + w2 e1 + w3 e3
    e1, e1_dot, e3 = out["e1"], MEAS[1] - REF[1], out["e3"]
    w1, w2, w3, lam = p["w1"], p["w2"], p["w3"], p["lam"]
    e_c_dot = w1 * e1_dot + w2 * e1 + w3 * e3
    assert int_e3 == pytest.approx(-(e_c_dot + lam * (w1 * e1 + w2 * 2e-3)) / (lam * w3), rel=1e-12)
    # not on a later sample
    _, later, _ = law(REF, MEAS, integrals, 0.0, False, 30.0)
    assert later == integrals


def test_zero_start_keeps_the_integrals_on_the_first_sample():
    p = smc(integrator_init="zero")
    _, integrals, out = sliding_mode_law.make_law(p, TC)(REF, MEAS, (0.0, 0.0), 0.0, True, 0.0)
    assert integrals == (0.0, 0.0)
    assert out["s"] == pytest.approx(sliding_function(p, REF, MEAS, (0.0, 0.0), 0.0), rel=1e-12)
    assert abs(out["s"]) > 10.0


# --- the valve-lag compensation (section 6) -----------------------------------------------------

def spool_over_period(x0, target_mA, p, t):
    """The first-order spool (m) t seconds after the current target_mA is applied from x0."""
    decay = math.exp(-t / p["tau_v"])
    return x0 * decay + p["K_I"] * target_mA * (1.0 - decay)


@pytest.mark.parametrize("valve_model", ["first_order", "first_order_end"])
@pytest.mark.parametrize("valve_comp", [1.0, 0.5])
def test_valve_lag_compensation_puts_the_spool_on_the_static_target(valve_model, valve_comp):
    """first_order: the mean spool over the period is the static law's K_I I; first_order_end:
    the spool at the end of the period is. valve_comp blends the current with the static one."""
    x0 = 2e-4  # m, the spool estimate at this sample
    # A reference without acceleration: the flow lead (Tc/2 + tau_v with the static valve, Tc/2 +
    # (1 - valve_comp) tau_v with these) then meters the same flow in both laws.
    ref = (REF[0], REF[1], 0.0, REF[3])
    static, _, static_out = sliding_mode_law.make_law(smc(), TC)(ref, MEAS, (0.0, 0.0), x0, False, 0.0)
    p = smc(valve_model=valve_model, valve_comp=valve_comp)
    i, _, out = sliding_mode_law.make_law(p, TC)(ref, MEAS, (0.0, 0.0), x0, False, 0.0)
    n = 2000
    if valve_model == "first_order":  # midpoint rule over the period
        spool = sum(spool_over_period(x0, i, p, (k + 0.5) * TC / n) for k in range(n)) / n
        m = p["tau_v"] / TC * (1.0 - math.exp(-TC / p["tau_v"]))
    else:
        spool = spool_over_period(x0, i, p, TC)
        m = math.exp(-TC / p["tau_v"])
    full = (p["K_I"] * static - m * x0) / (1.0 - m) / p["K_I"]
    assert i == pytest.approx((1.0 - valve_comp) * static + valve_comp * full, rel=1e-12)
    if valve_comp == 1.0:
        assert spool == pytest.approx(p["K_I"] * static, rel=1e-6)
    # the switching part is the static one times the same gain 1 + c (1/(1 - m) - 1)
    assert out["i_sw"] == pytest.approx(static_out["i_sw"] * (1.0 + valve_comp * m / (1.0 - m)), rel=1e-12)
    assert out["i_sw"] != 0.0


def test_static_valve_ignores_the_spool_estimate():
    law = sliding_mode_law.make_law(smc(), TC)
    assert law(REF, MEAS, (0.0, 0.0), 0.0, False, 0.0) == law(REF, MEAS, (0.0, 0.0), 3e-4, False, 0.0)


# --- the stateful controller: prediction, spool and torque estimates ------------------------------

def controller(**overrides):
    """The stateful controller with the torque-estimate time constant these hand values use and
    no start-up move of the reference (startup = none: it would shape REF)."""
    return sliding_mode_law.SlidingModeController(smc(**dict(dict(tau_obs=0.05, startup="none"), **overrides)), TC)


def set_state(ctrl, values):
    """Set the first eight state fields (int_e1, int_e3, x_spool_est, samples, tau_est, omega_pred,
    p1_pred, p2_pred), keeping the others at their fresh values."""
    ctrl.state = ctrl.state._replace(**dict(zip(sliding_mode_law.SmcState._fields, values)))


def test_advance_commits_the_integrals_the_spool_and_the_prediction():
    """After one sample: int e1 += e1 Tc, int e3 += e3 Tc (forward Euler), the spool estimate
    follows the first-order valve with the applied current, samples + 1, and the prediction is
    the plant's (no friction, tau_v of the controller) one period on with the applied current."""
    from plant_fmu.arm_integration import ArmIntegrator
    from plant_fmu.ode_solvers import rk4

    ctrl = controller(integrator_init="zero", tau_v=0.004)
    x0, tau = 1e-4, -60.0
    set_state(ctrl, (1e-3, 2e4, x0, 5.0, tau, MEAS[1], MEAS[2], MEAS[3]))  # omega as predicted: tau held
    i_requested, out = ctrl.compute(REF, MEAS)
    predicted = ctrl.advance(REF, MEAS, 7.0, i_requested)
    state = ctrl.state
    int_e1, int_e3, spool, samples, tau_after = state.int_e1, state.int_e3, state.x_spool_est, state.samples, state.tau_est
    omega_pred, p1_pred, p2_pred = state.omega_pred, state.p1_pred, state.p2_pred
    assert int_e1 == pytest.approx(1e-3 + out["e1"] * TC, rel=1e-12)
    assert int_e3 == pytest.approx(2e4 + out["e3"] * TC, rel=1e-12)
    decay = math.exp(-TC / 0.004)
    assert spool == pytest.approx(x0 * decay + 5e-4 * 7.0 * (1.0 - decay), rel=1e-12)
    assert samples == 6.0 and tau_after == tau
    assert (omega_pred, p1_pred, p2_pred) == tuple(predicted[1:4])
    # RK4 (4 steps of Tc/4) on the plant's equations with the applied current and tau held ...
    plant = plant_without_friction(ctrl.params)
    plant["tau_v"] = 0.004
    f = arm_model.make_derivatives(plant)
    assert predicted == rk4(f, MEAS + (x0,), TC, 4, post_step=lambda x: arm_model.clamp_to_floor(plant, x), args=(7.0, tau))[:4]
    # ... which is the plant one period on, to RK4's error (measured 2.0e-7 rad, 3.8e-5 rad/s,
    # 965 Pa and 2 Pa here)
    arm = ArmIntegrator(plant, rtol=1e-11)
    arm.state = MEAS + (x0,)
    exact = arm.advance(TC, 7.0, tau)
    for got, want, tolerance in zip(predicted, exact, (1e-6, 1e-4, 3e3, 3e3)):
        assert got == pytest.approx(want, abs=tolerance)
    assert abs(exact[2] - MEAS[2]) > 1e5  # the check has teeth: the pressures move


def test_model_parameters_are_the_controllers_own_without_friction():
    params = smc(M=30.0, beta_e=9e9, tau_v=0.003)
    model = sliding_mode_law.model_parameters(params)
    assert model["M"] == 30.0 and model["beta_e"] == 9e9 and model["tau_v"] == 0.003
    assert model["b1"] == 0.0 and model["b2"] == 0.0
    plant = arm_model.default_parameters()
    for name in ("p_vapor", "p_laminar", "k_stop", "c_stop"):
        assert model[name] == plant[name]


def test_spool_estimate_after_one_period():
    """The SMC's spool estimate one period Tc = 5 ms on: with tau_v 2 ms the decay is e^-2.5, and
    -5 mA at K_I 4e-4 m/mA asks for -2 mm; the period's decay kept by the caller gives the same."""
    p = smc(tau_v=0.002, K_I=4e-4)
    decay = math.exp(-2.5)
    assert arm_model.spool_decay(p, TC) == pytest.approx(decay, rel=1e-12)
    by_hand = 1e-3 * decay - 2e-3 * (1.0 - decay)
    assert arm_model.spool_after_held_current(p, 1e-3, -5.0, TC, arm_model.spool_decay(p, TC)) == pytest.approx(by_hand, rel=1e-12)
    assert arm_model.spool_after_held_current(p, 1e-3, -5.0, TC) == pytest.approx(by_hand, rel=1e-12)


def test_torque_estimate_update_by_hand():
    """tau_est += g C1 (omega - omega_pred) / Tc with g = 1 - exp(-Tc/tau_obs), C1 = (M + m/3) L^2,
    clipped to +-tau_est_max; no update on the first sample or with tau_obs = 0."""
    C1 = (22.0 + 20.0 / 3.0) * 4.0
    g = 1.0 - math.exp(-TC / 0.05)
    ctrl = controller()
    set_state(ctrl, (0.0, 0.0, 0.0, 3.0, 40.0, 0.048, 0.0, 0.0))
    _, out = ctrl.compute(REF, MEAS)
    assert out["tau_est"] == pytest.approx(40.0 + g * C1 * (0.05 - 0.048) / TC, rel=1e-12)
    for omega_pred, bound in ((-10.0, 1000.0), (10.0, -1000.0)):  # huge residuals: clipped
        set_state(ctrl, (0.0, 0.0, 0.0, 3.0, 40.0, omega_pred, 0.0, 0.0))
        assert ctrl.compute(REF, MEAS)[1]["tau_est"] == bound
    set_state(ctrl, (0.0, 0.0, 0.0, 0.0, 40.0, 0.048, 0.0, 0.0))
    assert ctrl.compute(REF, MEAS)[1]["tau_est"] == 40.0
    off = controller(tau_obs=0.0)
    set_state(off, (0.0, 0.0, 0.0, 3.0, 0.0, -10.0, 0.0, 0.0))
    assert off.compute(REF, MEAS)[1]["tau_est"] == 0.0
    small = controller(tau_est_max=25.0)
    set_state(small, (0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0, 0.0))  # residual 0.05 rad/s: 109 N.m unclipped
    assert small.compute(REF, MEAS)[1]["tau_est"] == 25.0


def test_torque_estimate_enters_the_law():
    """The estimate computed from the residual is the tau the law uses (p_L,d of eq. 22)."""
    ctrl = controller()
    set_state(ctrl, (0.0, 0.0, 0.0, 3.0, 40.0, 0.048, 0.0, 0.0))
    _, out = ctrl.compute(REF, MEAS)
    assert out["p_load_ref"] == pytest.approx(desired_load_pressure(ctrl.params, REF[0], REF[2], out["tau_est"]), rel=1e-12)


def test_pressure_gain_blends_the_measured_pressures_with_their_prediction():
    """pressure_gain k: the law sees p_pred + k (p - p_pred), from the second sample on."""
    k = 0.25
    blended = controller(pressure_gain=k)
    set_state(blended, (0.0, 0.0, 0.0, 2.0, 0.0, MEAS[1], 100e5, 250e5))
    plain = controller()
    plain.state = blended.state
    seen = (MEAS[0], MEAS[1], 100e5 + k * (MEAS[2] - 100e5), 250e5 + k * (MEAS[3] - 250e5))
    assert blended.compute(REF, MEAS) == plain.compute(REF, seen)
    # and the prediction starts from the blended pressures
    assert blended.advance(REF, MEAS, 3.0, 3.0) == plain.advance(REF, seen, 3.0, 3.0)
    first = controller(pressure_gain=k)
    set_state(first, (0.0, 0.0, 0.0, 0.0, 0.0, MEAS[1], 100e5, 250e5))
    untouched = controller()
    untouched.state = first.state
    assert first.compute(REF, MEAS) == untouched.compute(REF, MEAS)


def test_pressure_gain_one_passes_the_measurements_bit_for_bit():
    """pressure_gain = 1 (the default): the law sees the measured pressures themselves, not
    p_pred + 1 * (p - p_pred) (which rounds differently)."""
    ctrl = controller()
    p1_pred, p2_pred = 1e8 / 3.0, 2e8 / 3.0
    meas = (MEAS[0], MEAS[1], 12000000.1, 22000000.3)
    assert p1_pred + (meas[2] - p1_pred) != meas[2]  # the blend would round: the check has teeth
    set_state(ctrl, (1e-3, 2e4, 0.0, 2.0, 0.0, MEAS[1], p1_pred, p2_pred))
    direct = sliding_mode_law.make_law(ctrl.params, TC)(REF, meas, (1e-3, 2e4), 0.0, False, 0.0)
    assert ctrl.compute(REF, meas) == (direct[0], direct[2])


def test_compute_then_advance_evaluates_the_law_once():
    """The controller remembers its last evaluation (controller_interface: command() then
    advance() computes the sample once); a changed input evaluates again."""
    ctrl = controller()
    calls = []
    law = ctrl.law

    def counting_law(*args):
        calls.append(args)
        return law(*args)

    ctrl.law = counting_law
    ctrl.compute(REF, MEAS)
    ctrl.compute(REF, MEAS)
    ctrl.advance(REF, MEAS, 1.0, 1.0)
    assert len(calls) == 1
    ctrl.compute(REF, MEAS)  # the state has changed: a new evaluation
    assert len(calls) == 2


def test_first_sample_of_the_controller_uses_the_surface_start():
    ctrl = controller()
    _, out = ctrl.compute(REF, MEAS)
    assert out["s"] == pytest.approx(0.0, abs=1e-9)
    ctrl.advance(REF, MEAS, 0.0, 0.0)
    _, out = ctrl.compute(REF, MEAS)
    assert abs(out["s"]) > 1.0  # the start is applied once


def test_compute_is_recomputed_when_the_inputs_change():
    """compute() remembers its last evaluation for advance(); a new input must not reuse it."""
    ctrl = controller()
    ctrl.advance(REF, MEAS, 0.0, 0.0)
    first = ctrl.compute(REF, MEAS)
    other = ctrl.compute(REF, (MEAS[0] + 1e-3,) + MEAS[1:])
    assert other != first
    fresh = controller()
    fresh.state = ctrl.state
    assert fresh.compute(REF, (MEAS[0] + 1e-3,) + MEAS[1:]) == other


def test_predictor_uses_the_requested_number_of_rk4_steps():
    """predictor_substeps n: RK4 with n steps of Tc/n (one step of Tc differs from four)."""
    from plant_fmu.ode_solvers import rk4

    params = smc(predictor_substeps=3)
    model = sliding_mode_law.model_parameters(params)
    f = arm_model.make_derivatives(model)
    state = MEAS + (1e-4,)
    expected = rk4(f, state, TC, 3, post_step=lambda x: arm_model.clamp_to_floor(model, x), args=(4.0, 20.0))
    assert sliding_mode_law.make_predictor(params, TC)(MEAS, 1e-4, 4.0, 20.0) == expected
    assert sliding_mode_law.make_predictor(smc(predictor_substeps=1), TC)(MEAS, 1e-4, 4.0, 20.0) != expected


def test_prediction_keeps_the_pressures_above_the_cavitation_floor():
    """A chamber emptied by a wide-open valve: the prediction clamps each RK4 step to the floor
    (p_vapor) as the plant integrator does, instead of returning a pressure below it."""
    from plant_fmu.ode_solvers import rk4

    params = smc(predictor_substeps=2)
    model = sliding_mode_law.model_parameters(params)
    meas, spool, i = (20.0 * DEG, 0.0, -0.9e5, 200e5), -0.1, -200.0  # p1 just above p_vapor = -1e5 Pa
    predicted = sliding_mode_law.make_predictor(params, TC)(meas, spool, i, 0.0)
    assert predicted[2] >= model["p_vapor"]
    unclamped = rk4(arm_model.make_derivatives(model), meas + (spool,), TC, 2, args=(i, 0.0))
    assert unclamped[2] < model["p_vapor"]  # the check has teeth: without the clamp it goes below


def test_the_state_keeps_its_size_from_the_first_sample_on():
    """A fresh controller's state is zeros but for the bulk-modulus estimate beta_hat, which
    starts at beta_e, as many floats as after a sample: the FMU saves and restores it
    (getFMUstate) at any step, the first one included."""
    ctrl = controller()
    fresh = ctrl.state
    assert fresh.beta_hat == ctrl.params["beta_e"]
    assert fresh._replace(beta_hat=0.0) == (0.0,) * len(sliding_mode_law.SmcState._fields)
    ctrl.advance(REF, MEAS, 1.0, 1.0)
    assert len(ctrl.state) == len(fresh) == 17


def test_every_state_field_is_documented_with_its_unit():
    """SmcState's docstring has an entry "name: what it is (unit)" (or "name, name: ...") for every
    field, in the order of the fields."""
    import re
    entries = re.findall(r"^    (\w+(?:, \w+)*): (.*?)\n(?=    \w|\Z)", sliding_mode_law.SmcState.__doc__ + "\n    x", re.M | re.S)
    documented = [name for names, _ in entries for name in names.split(", ")]
    assert documented == list(sliding_mode_law.SmcState._fields)
    for names, text in entries:
        assert re.search(r"\((rad|m|N\.m|Pa|s|1)\b[^)]*\)", text), names


def test_the_state_restores_as_plain_floats():
    """What the FMU serializes is a plain list of floats; set back, it is the same named state and
    the controller goes on bit for bit (a copy restored mid-run against the original)."""
    ctrl = controller(startup="pressure_limited")
    for _ in range(3):
        i, _ = ctrl.compute(REF, MEAS)
        ctrl.advance(REF, MEAS, i, i)
    saved = [float(x) for x in ctrl.state]
    copy = controller(startup="pressure_limited")
    copy.state = saved
    assert isinstance(copy.state, sliding_mode_law.SmcState) and copy.state == ctrl.state
    assert copy.state.samples == 3.0
    meas = (MEAS[0] + 1e-4,) + MEAS[1:]
    assert copy.compute(REF, meas) == ctrl.compute(REF, meas)
    assert copy.advance(REF, meas, 2.0, 2.0) == ctrl.advance(REF, meas, 2.0, 2.0)
    assert copy.state == ctrl.state
    with pytest.raises(TypeError):
        copy.state = saved[:-1]  # one float short: refused, not read shifted


# --- parameter checks: each bound, each message ---------------------------------------------------

@pytest.mark.parametrize("name, value, message", [
    ("f_c", 1.0000001, "f_c = 1.0000001: must lie in [0, 1]"),
    ("valve_comp", 1.5, "valve_comp = 1.5: must lie in [0, 1]"),
    ("pressure_gain", 1.01, "pressure_gain = 1.01: must lie in (0, 1]"),
    ("predictor_substeps", 2.5, "predictor_substeps = 2.5: must be a whole number in [1, 1000]"),
    ("predictor_substeps", 1001, "predictor_substeps = 1001: must be a whole number in [1, 1000]"),
    ("predictor_substeps", 0, "predictor_substeps = 0: must be positive"),
    ("Pr", 31500000.0, "Ps = 31500000.0: must exceed Pr = 31500000.0"),
    ("Pr", 4e7, "Ps = 31500000.0: must exceed Pr = 40000000.0"),
    ("switching", "relay", "switching = 'relay': must be one of sign, sat, tanh"),
    ("tau_obs", -1e-3, "tau_obs = -0.001: must not be negative"),
])
def test_each_bound_is_rejected_with_a_message_naming_the_variable_and_the_value(name, value, message):
    with pytest.raises(ParameterError) as info:
        sliding_mode_law.validate_parameters(smc(**{name: value}))
    assert str(info.value) == message
    assert info.value.name == message.split(" = ")[0]


@pytest.mark.parametrize("name, value", [("f_c", 1.0), ("valve_comp", 1.0), ("pressure_gain", 1.0), ("pressure_gain", 1e-6),
                                         ("predictor_substeps", 1), ("predictor_substeps", 1000), ("predictor_substeps", 7.0),
                                         ("Pr", 31499999.0), ("tau_obs", 0.0), ("tau_est_max", 0.0)])
def test_each_bound_itself_is_accepted(name, value):
    sliding_mode_law.validate_parameters(smc(**{name: value}))
    sliding_mode_law.SlidingModeController(smc(**{name: value}), TC)


def test_make_law_validates_its_parameters():
    with pytest.raises(ParameterError, match="f_c = 2.0"):
        sliding_mode_law.make_law(smc(f_c=2.0), TC)


def test_flow_lead_by_hand():
    """Tc/2 + tau_v = 2.5 + 2.5 ms with the static valve model; with the lag compensated (valve_comp
    1) only the hold's 2.5 ms, half of tau_v at valve_comp 0.5; none for the paper's law."""
    assert sliding_mode_law.flow_lead_time(smc(), TC) == pytest.approx(0.005, rel=1e-12)
    assert sliding_mode_law.flow_lead_time(smc(valve_model="first_order"), TC) == pytest.approx(0.0025, rel=1e-12)
    assert sliding_mode_law.flow_lead_time(smc(valve_model="first_order_end", valve_comp=0.5), TC) == pytest.approx(0.00375, rel=1e-12)
    assert sliding_mode_law.flow_lead_time(smc(preset="paper"), TC) == 0.0


def test_the_flow_is_metered_for_the_velocity_when_it_arrives():
    """With the reference accelerating (REF: -0.3 rad/s2), ds/dt = -K sw(s) holds on the plant with
    the piston taken 5 ms later (sliding_rate_on_the_plant), and not with the piston as it is now:
    the difference is w3 times the pressure rate of 0.3 x 5 ms of piston velocity."""
    p = smc(accel_model="pressure")
    integrals = (int_e1_for(p, REF, MEAS, 2e4, 0.0, 30.0), 2e4)
    i, _, _ = sliding_mode_law.make_law(p, TC)(REF, MEAS, integrals, 0.0, False, 0.0)
    target = -p["K"] * switching(p, 30.0)
    assert sliding_rate_on_the_plant(p, REF, MEAS, i, 0.0) == pytest.approx(target, abs=1e-6)
    assert abs(sliding_rate_on_the_plant(p, REF, MEAS, i, 0.0, flow_lead=0.0) - target) > 1.0
