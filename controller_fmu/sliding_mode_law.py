"""The seed paper's sliding-mode controller (section III), derived anew in docs/controller.md.

Pure Python, standard library only. The law is a function of the measurements, the reference,
the controller's own model of the plant (the "hat" parameters, separate from the plant's) and
its own state (the two error integrals); it returns the current and the new state.

Readings of the printed equations (see docs/controller.md):
- (17) is read s = de_c/dt + lambda * e_c, as the proof of the theorem (eq. 24) requires;
- (22) x3d = (C1 alpha_d + C2 cos theta_d + f_c C1 gamma) / (A1 dy/dtheta(theta_d));
- (27a) is re-derived from ds/dt = 0 on the nominal model, valve lag neglected (x_v = K_I I).

Added to the paper's law (docs/controller.md, sections 1 and 7):
- a one-period prediction of the measurements with the controller's own model (advance returns
  it), which lets the current for the next period be computed from the samples of this one;
- a lumped-torque estimate tau_est (N.m, acting on the arm like the plant's tau_ext) from the
  residual of that prediction of omega, low-passed with time constant tau_obs; it enters the
  desired load pressure (22) and the model, so that a constant model error (payload, friction,
  an external torque) leaves no steady angle error;
- accel_model = reference: the arm acceleration in the drift of ds/dt taken from the reference
  (and the gravity difference) rather than the measured load pressure, which keeps the sampled
  pressure loop stable for a plant up to twice as stiff as the model (section 7);
- a start-up move (startup): the law tracks the reference plus the initial error brought to 0 as
  fast as the chamber pressures allow (startup_profiles), so that the paper's initial state is left
  without cavitation (section 7.3); it restarts where the reference's angle jumps (a step). Its
  changes of level last as long as startup_profiles.startup_ramp_duration derives from the model
  (issue 26);
- the flow the piston's motion takes from the chambers metered for the velocity the reference
  reaches when the held current's flow arrives, Tc/2 + tau_v later (flow_lead_time; issue 26,
  docs/controller.md section 9).

Added by issue 18 (docs/controller.md section 7), so that the law holds on real oil at its defaults:
- the gains from the controller's own model (smc_gain_rule: the hydraulic natural frequency and
  the sample rate), every gain left at 0 taken from the rule;
- an online estimate of the bulk modulus (bulk_modulus_estimate) on which the law, its prediction
  and the gains are rebuilt;
- preset = paper: the law as the paper writes it, with one switch.
"""
import math
from typing import NamedTuple

from controller_fmu import bulk_modulus_estimate, smc_gain_rule
from controller_fmu.controller_interface import extrapolate_reference
from controller_fmu.startup_profiles import StartupMove
from controller_fmu.torque_observer import residual_to_torque, updated_torque_estimate
from plant_fmu import arm_model, native_kernel
from plant_fmu.ode_solvers import rk4
from slave_support.specs import ParameterError, VariableSpec, validate_values

SWITCHING = ("sign", "sat", "tanh")
TAU_OBS_DEFAULT = 0.03  # s, see docs/controller.md section 7
INTEGRATOR_INIT = ("surface", "zero")
ACCEL_MODELS = ("reference", "pressure")
PRESETS = ("hydroarm", "paper")
STARTUPS = ("pressure_limited", "quintic", "none")
# preset = paper: the law as the seed paper writes it (section III): the same-instant ZOH, sign
# switching, the arm acceleration from the measured pressures, no torque or bulk-modulus estimate,
# no start-up blend; its gains (the paper prints none) are the ones of docs/controller.md section 5,
# used unless given.
PAPER_STRUCTURE = {"switching": "sign", "accel_model": "pressure", "tau_obs": 0.0, "beta_adaptation": 0.0,
                   "startup": "none", "valve_model": "static", "pressure_gain": 1.0, "integrator_init": "surface"}
PAPER_GAINS = {"w1": 50.0, "w2": 625.0, "w3": 7.6e-6, "lam": 200.0, "K": 100.0, "phi": 100.0}
VALVE_MODELS = ("static", "first_order", "first_order_end")

# The controller's own model of the plant: the plant's parameters it needs, same names and nominal values.
MODEL_PARAMETER_NAMES = ("L", "l", "l0", "alpha", "m", "M", "g", "Ps", "Pr", "beta_e", "A1", "A2",
                         "V0", "L0", "theta_mid_stroke", "Clm", "kq", "K_I")
MODEL_PARAMETERS = tuple(
    spec._replace(description="Controller model: " + spec.description[0].lower() + spec.description[1:])
    for spec in arm_model.PARAMETERS if spec.name in MODEL_PARAMETER_NAMES)

# The six gains default to 0: "from the model", computed by smc_gain_rule from the controller's
# own parameters, its bulk-modulus estimate and Tc (docs/controller.md section 7); a value given
# overrides the rule for that gain.
_FROM_RULE = " (0, the default: from the gain rule of docs/controller.md section 7)"
GAINS = (
    VariableSpec("w1", "parameter", "1/s", 0.0, "Weight of the angle error e1 in e_c (eq. 18)" + _FROM_RULE, "nonnegative"),
    VariableSpec("w2", "parameter", "1/s2", 0.0, "Weight of the integral of e1 in e_c (eq. 18)" + _FROM_RULE, "nonnegative"),
    VariableSpec("w3", "parameter", "rad/(Pa.s2)", 0.0, "Weight of the integral of the load-pressure error e3 in e_c (eq. 18)" + _FROM_RULE, "nonnegative"),
    VariableSpec("lam", "parameter", "1/s", 0.0, "Sliding surface slope lambda: s = de_c/dt + lambda e_c" + _FROM_RULE, "nonnegative"),
    VariableSpec("K", "parameter", "rad/s3", 0.0, "Switching gain K (eq. 27b), in units of ds/dt" + _FROM_RULE, "nonnegative"),
    VariableSpec("phi", "parameter", "rad/s2", 0.0, "Boundary-layer width of the sat and tanh switching functions, in units of s" + _FROM_RULE, "nonnegative"),
    VariableSpec("preset", "parameter", "", "hydroarm", "hydroarm: the law as documented (estimates, start-up blend, predictive timing); paper: the seed paper's law (same-instant timing, sign switching, no estimate, no blend; its structure overrides the options below, gains given still apply)", "choice", PRESETS),
    VariableSpec("switching", "parameter", "", "sat", "Switching function: sign (as printed), sat (boundary layer phi) or tanh", "choice", SWITCHING),
    VariableSpec("f_c", "parameter", "", 0.0, "Friction-compensation fraction f_c in [0, 1] of eq. (22)", "nonnegative"),
    VariableSpec("gamma", "parameter", "rad/s2", 0.0, "Bound gamma on the friction disturbance d = T_f/C1 (eq. 22)", "nonnegative"),
    VariableSpec("integrator_init", "parameter", "", "surface", "Start of the error integrals: surface (integral of e3 set so that s(0) = 0) or zero", "choice", INTEGRATOR_INIT),
    VariableSpec("accel_model", "parameter", "", "reference", "Arm acceleration in the equivalent control's drift of ds/dt: pressure (the paper: from the measured load pressure) or reference (the reference's acceleration plus the gravity difference, so the measured pressure enters only through w3 e3: robust to a plant stiffer than the model)", "choice", ACCEL_MODELS),
    VariableSpec("valve_model", "parameter", "", "static", "Valve model in the law: static (paper: x_v = K_I I), first_order (spool lag tau_v compensated: mean spool over the period on target) or first_order_end (spool at the end of the period on target)", "choice", VALVE_MODELS),
    VariableSpec("valve_comp", "parameter", "", 1.0, "Fraction in [0, 1] of the first_order/first_order_end valve-lag compensation applied (0 = static)", "nonnegative"),
    VariableSpec("tau_v", "parameter", "s", 0.0025, "Controller model: servo valve time constant (spool estimate, one-period prediction, valve_model = first_order)", "positive"),
    VariableSpec("tau_obs", "parameter", "s", TAU_OBS_DEFAULT, "Time constant of the lumped-torque estimate tau_est from the one-period prediction residual of omega; 0 switches the estimate off (the paper's law)", "nonnegative"),
    VariableSpec("tau_est_max", "parameter", "N.m", 1000.0, "Bound on |tau_est| (the estimate is clipped to it; the reaching condition needs the true lumped torque within it)", "nonnegative"),
    VariableSpec("pressure_gain", "parameter", "", 1.0, "Weight in (0, 1] of the measured pressures against the controller's one-period prediction of them (1: the measurements; lower: a model-based pressure estimate that follows the measurements with that gain per sample)", "positive"),
    VariableSpec("startup", "parameter", "", "pressure_limited", "Start-up move: from the first sample, and from any jump of the reference's angle (a step), the law tracks the reference plus the error of that sample (angle and, on the first sample, velocity) brought to 0 smoothly: pressure_limited (as fast as the chamber pressures allow, p_margin and startup_derating), quintic (a quintic fade over t_blend) or none (the reference as it is)", "choice", STARTUPS),
    VariableSpec("t_blend", "parameter", "s", 0.3, "Duration of the quintic start-up move (startup = quintic, and where no pressure-limited move exists)", "nonnegative"),
    VariableSpec("p_margin", "parameter", "Pa", 10e5, "Chamber pressure (gauge) the pressure-limited start-up keeps in reserve in its steady-metering bound", "nonnegative"),
    VariableSpec("payload_margin", "parameter", "", 0.5, "The pressure-limited start-up is planned for a payload up to (1 + payload_margin) M: 0.5 covers a payload half as heavy again as the model's", "nonnegative"),
    VariableSpec("startup_derating", "parameter", "", 0.8, "Share in (0, 1] of the steady-metering acceleration bounds the pressure-limited start-up uses (the rest for compressibility, valve lag and the loop's transient)", "positive"),
    VariableSpec("predictor_substeps", "parameter", "", 4, "RK4 steps of the one-period prediction with the controller's model", "positive"),
    VariableSpec("kernel", "parameter", "", "native", "native: the one-period prediction in one call of the plant's C kernel, bit for bit the Python's (docs/performance.md); python: the Python RK4. Where the native kernel cannot load, the FMU logs it once and runs the Python", "choice", native_kernel.KERNELS),
    *bulk_modulus_estimate.SETTINGS,
    VariableSpec("beta_e_min", "parameter", "Pa", 2e8, "Lower bound of the bulk-modulus estimate (oil with entrained air at low pressure)", "positive"),
    VariableSpec("beta_e_max", "parameter", "Pa", 5e10, "Upper bound of the bulk-modulus estimate", "positive"),
)

# The law and the predictor are built anew when the estimate has moved by more than this (0.5 %).
_REBUILD_LOG_BETA = 0.005


def default_parameters() -> dict:
    return {spec.name: spec.start for spec in MODEL_PARAMETERS + GAINS}


def validate_parameters(params: dict) -> None:
    validate_values(MODEL_PARAMETERS + GAINS, params)
    if not params["Ps"] > params["Pr"]:
        raise ParameterError("Ps", params["Ps"], f"must exceed Pr = {params['Pr']!r}")
    if params["f_c"] > 1.0:
        raise ParameterError("f_c", params["f_c"], "must lie in [0, 1]")
    if params["valve_comp"] > 1.0:
        raise ParameterError("valve_comp", params["valve_comp"], "must lie in [0, 1]")
    if params["pressure_gain"] > 1.0:
        raise ParameterError("pressure_gain", params["pressure_gain"], "must lie in (0, 1]")
    substeps = params["predictor_substeps"]
    if substeps != int(substeps) or not 1 <= substeps <= 1000:
        raise ParameterError("predictor_substeps", substeps, "must be a whole number in [1, 1000]")
    if params["startup_derating"] > 1.0:
        raise ParameterError("startup_derating", params["startup_derating"], "must lie in (0, 1]")
    bulk_modulus_estimate.check_settings(params)
    if not params["beta_e_min"] < params["beta_e_max"]:
        raise ParameterError("beta_e_min", params["beta_e_min"], f"must be below beta_e_max = {params['beta_e_max']!r} Pa")
    if not params["beta_e_min"] <= params["beta_e"] <= params["beta_e_max"]:
        raise ParameterError("beta_e", params["beta_e"], f"must lie in [beta_e_min, beta_e_max] = [{params['beta_e_min']!r}, {params['beta_e_max']!r}] Pa")


def with_preset(params: dict) -> dict:
    """params as the law uses them: preset = paper replaces the structure (PAPER_STRUCTURE) and
    fills the gains left at 0 with PAPER_GAINS."""
    if params["preset"] != "paper":
        return params
    resolved = dict(params, **PAPER_STRUCTURE)
    for name, value in PAPER_GAINS.items():
        if resolved[name] == 0.0:
            resolved[name] = value
    return resolved


def make_law(params: dict, Tc: float):
    """Return law(ref, meas, integrals, x_spool_est, first_sample, tau_est) -> (i_valve_mA, integrals, outputs).

    ref = (theta_d, omega_d, alpha_d, jerk_d); meas = (theta, omega, p1, p2);
    integrals = (int_e1 in rad.s, int_e3 in Pa.s). The returned integrals are those in force for
    this sample (changed only by the 'surface' start on the first sample); the caller advances
    them by e * Tc after the sample, which makes the integrals forward-Euler sums of the samples.
    x_spool_est (m) is the controller's own estimate of the spool position at this sample (see
    arm_model.spool_after_held_current), used by valve_model = first_order; Tc (s) is the sample period;
    tau_est (N.m) is the lumped external torque on the arm the law compensates (0: the paper's law).
    Gains left at 0 come from the gain rule at the model's beta_e (smc_gain_rule.resolve_gains).
    """
    validate_parameters(params)
    params = with_preset(params)
    return _law_with_gains(smc_gain_rule.resolve_gains(params, params["beta_e"], Tc), Tc)


def flow_lead_time(params: dict, Tc: float) -> float:
    """How much later (s) than the sample the valve's flow for the current computed there arrives,
    on average: the zero-order hold's half period Tc/2 plus, with the static valve model (which
    leaves the spool's lag to the plant), the spool's time constant tau_v. The law takes the flow
    the piston's motion needs at the velocity the reference reaches by then (docs/controller.md
    section 9: a 1 Hz sine lagged by these 5 ms missed 0.02 deg). 0 for preset = paper: the law as
    printed."""
    if params["preset"] == "paper":
        return 0.0
    return 0.5 * Tc + (params["tau_v"] * (1.0 - params["valve_comp"]) if params["valve_model"] != "static" else params["tau_v"])


def _law_with_gains(params: dict, Tc: float):
    """make_law's law for validated params whose gains are all given."""
    C1, C2 = arm_model.inertia_and_gravity(params)
    A1, A2 = params["A1"], params["A2"]
    ratio = A2 / A1
    beta, L0 = params["beta_e"], params["L0"]
    Ps, Pr = params["Ps"], params["Pr"]
    flow_gain = beta * params["kq"] * params["K_I"]  # times g/V: load-pressure rate (Pa/s) per mA
    w1, w2, w3, lam, K, phi = (params[k] for k in ("w1", "w2", "w3", "lam", "K", "phi"))
    switching = params["switching"]
    friction_offset = params["f_c"] * C1 * params["gamma"]
    y_min = arm_model.retracted_length(params)
    geometry = arm_model.cylinder_geometry
    chamber_volumes = arm_model.chamber_volumes
    # The plant's own equations (arm_model) on the law's model values: the arm's acceleration
    # (eq. 14b), the chamber flows and pressure rates (eq. 12), the orifice with its laminar band (eq. 11).
    plant_model = model_parameters(params)
    arm_acceleration = arm_model.make_arm_acceleration(plant_model)
    chamber_inflows = arm_model.make_chamber_inflows(plant_model)
    pressure_rate = arm_model.make_pressure_rate(plant_model)
    orifice = arm_model.make_orifice(plant_model)
    surface_start = params["integrator_init"] == "surface"
    accel_from_pressure = params["accel_model"] == "pressure"
    K_I = params["K_I"]
    lag_decay = arm_model.spool_decay(params, Tc)
    # The spool over one period, x(t) = x0 e^(-t/tau) + K_I I (1 - e^(-t/tau)), is on target either
    # on average over the period (first_order) or at its end (first_order_end): with m the weight
    # of x0 in that figure, K_I I = (x_target - m x0) / (1 - m). valve_comp blends with static.
    if params["valve_model"] == "first_order":
        m = params["tau_v"] / Tc * (1.0 - lag_decay)
    elif params["valve_model"] == "first_order_end":
        m = lag_decay
    else:
        m = 0.0
    c = params["valve_comp"]
    lag_gain = 1.0 + c * (1.0 / (1.0 - m) - 1.0)
    lag_memory = c * m / (1.0 - m) / lag_gain  # so that lag_gain * lag_memory = c m / (1 - m)
    flow_lead = flow_lead_time(params, Tc)
    cos, sin = math.cos, math.sin

    if switching == "sign":
        def sw(s):
            return (s > 0.0) - (s < 0.0)
    elif switching == "sat":
        def sw(s):
            r = s / phi
            return 1.0 if r > 1.0 else (-1.0 if r < -1.0 else r)
    else:
        def sw(s):
            return math.tanh(s / phi)

    def law(ref, meas, integrals, x_spool_est, first_sample, tau_est):
        theta_d, omega_d, alpha_d, jerk_d = ref
        theta, omega, p1, p2 = meas
        int_e1, int_e3 = integrals
        # Geometry at the measured angle (for the plant model) and at the reference (for x3d).
        y, J, _ = geometry(params, theta)
        x = y - y_min
        xc = min(max(x, 0.0), L0)
        V1, V2 = chamber_volumes(params, xc)  # the plant's (inside the stroke its floor never binds)
        _, J_d, dJ_d = geometry(params, theta_d)
        # Desired load pressure, eq. (22) with the estimated lumped torque, and its exact time
        # derivative along the reference (tau_est is held constant over the period).
        num = C1 * alpha_d + C2 * cos(theta_d) + friction_offset - tau_est
        den = A1 * J_d
        p_load_ref = num / den
        num_dot = C1 * jerk_d - C2 * sin(theta_d) * omega_d
        den_dot = A1 * dJ_d * omega_d
        p_load_ref_dot = (num_dot * den - num * den_dot) / (den * den)
        # Errors (eq. 19) and their derivatives.
        e1 = theta - theta_d
        e1_dot = omega - omega_d
        p_load = p1 - ratio * p2
        e3 = p_load - p_load_ref
        if first_sample and surface_start:
            int_e3 = -(w1 * e1_dot + w2 * e1 + w3 * e3 + lam * (w1 * e1 + w2 * int_e1)) / (lam * w3)
        e_c_dot = w1 * e1_dot + w2 * e1 + w3 * e3
        e_c = w1 * e1 + w2 * int_e1 + w3 * int_e3
        s = e_c_dot + lam * e_c
        # Nominal drift of the arm acceleration and of the load-pressure rate (valve closed).
        if accel_from_pressure:
            accel = arm_acceleration(theta, J, p1 * A1 - p2 * A2, 0.0, tau_est)  # friction: in tau_est
        else:
            # The arm taken on its reference's acceleration, but for the gravity difference: the
            # measured load pressure is fed back through w3 e3 only (docs/controller.md section 7).
            accel = alpha_d + C2 * (cos(theta_d) - cos(theta)) / C1
        # The flow the piston's motion asks is that of the arm's velocity when the held current's
        # flow arrives (flow_lead later: docs/controller.md section 9), taken along the reference.
        omega_flow = omega + flow_lead * alpha_d
        inflow1, inflow2, _ = chamber_inflows(0.0, 0.0, J * omega_flow, p1, p2)
        p1_rate = pressure_rate(beta, V1, inflow1, p1)
        p2_rate = pressure_rate(beta, V2, inflow2, p2)
        drift = (w1 * (accel - alpha_d) + w2 * e1_dot + w3 * ((p1_rate - ratio * p2_rate) - p_load_ref_dot)
                 + lam * e_c_dot)
        # ds/dt = drift + w3 * b * I, with b of eq. (21) depending on the flow direction.
        v_eq = -drift / w3
        v_sw = -K * sw(s) / w3
        v = v_eq + v_sw
        # The plant's orifice, but a drop past 0 (a pressure beyond Ps or Pr) counted as 0: b is the
        # law's control gain, and the reaching condition needs its sign known. With the signed
        # root the unblended 15 deg step stalled 25.5 deg off (docs/controller.md section 2).
        if v >= 0.0:
            g1, g2 = orifice(max(Ps - p1, 0.0)), orifice(max(p2 - Pr, 0.0))
        else:
            g1, g2 = orifice(max(p1 - Pr, 0.0)), orifice(max(Ps - p2, 0.0))
        b = flow_gain * (g1 / V1 + ratio * g2 / V2)
        if b == 0.0:  # both drops at or past 0 (as p1 = Ps, p2 = Pr extending): no current moves s, v asks none
            b = math.inf
        # first_order: choose I so that the lagging spool's mean position over the period is the
        # one the static law wants; the part of that mean already set by the spool's present
        # position is credited to i_eq.
        i_eq = lag_gain * (v_eq / b - lag_memory * x_spool_est / K_I)
        i_sw = lag_gain * v_sw / b
        outputs = {"s": s, "e1": e1, "e3": e3, "i_eq": i_eq, "i_sw": i_sw, "p_load_ref": p_load_ref, "tau_est": tau_est,
                   "beta_e_est": beta}
        return i_eq + i_sw, (int_e1, int_e3), outputs

    return law


def model_parameters(params: dict) -> dict:
    """The plant-model parameters of the controller's one-period prediction: the plant's defaults
    (end stops, cavitation floor, orifice regularisation) overridden by the controller's own
    model values; friction is left out (b1 = b2 = 0): the lumped-torque estimate carries it."""
    model = arm_model.default_parameters()
    model.update({name: params[name] for name in MODEL_PARAMETER_NAMES})
    model.update(tau_v=params["tau_v"], b1=0.0, b2=0.0)
    return model


def make_predictor(params: dict, Tc: float):
    """Return predict(meas, x_spool_est, i_valve, tau_est) -> (theta, omega, p1, p2, x_spool) one
    period Tc (s) later, by the controller's model (the plant's equations, model_parameters) with
    the current i_valve (mA) and the torque tau_est (N.m) held: RK4 with predictor_substeps steps.

    The plant's relief valve is sized to pass its whole flow at 10 % override: a relieving chamber
    relaxes in V / (beta k_relief), about 9 us at mid-stroke, far below a 1.25 ms RK4 substep
    (RK4 diverges beyond h / tau = 2.79). The prediction's relief is therefore softened, where it
    must be, to the gain whose time constant in the smallest chamber of the stroke (V0, at either
    end) is one substep: h / tau <= 1 wherever the piston is within its stroke. It then relieves
    slower than the plant, which the prediction residual and the next measurement correct; the
    relief only acts above its setting, which the law does not seek (docs/controller.md).

    kernel = native (the default) runs it in the plant's C kernel, bit for bit; predict.kernel_note
    says why not where it cannot load, and a step the kernel hands back is redone in Python."""
    model = model_parameters(params)
    substeps = int(params["predictor_substeps"])
    stable_gain = model["V0"] / (model["beta_e"] * (Tc / substeps))  # m3/(s.Pa)
    full_gain = arm_model.relief_gain(model)
    if full_gain > stable_gain:
        model["relief_capacity"] *= stable_gain / full_gain
    derivatives = arm_model.make_derivatives(model)

    def clamp(state):
        return arm_model.clamp_to_floor(model, state)

    def python_predict(meas, x_spool_est, i_valve, tau_est):
        return rk4(derivatives, tuple(meas) + (x_spool_est,), Tc, substeps, post_step=clamp, args=(i_valve, tau_est))

    note = None
    if params.get("kernel", "native") == "native":
        try:
            kernel = native_kernel.load()
            step = kernel.rk4(derivatives, substeps)
        except native_kernel.KernelUnavailable as why:
            note = str(why)
        else:
            def predict(meas, x_spool_est, i_valve, tau_est):
                done = step((*meas, x_spool_est), Tc, i_valve, tau_est)
                return python_predict(meas, x_spool_est, i_valve, tau_est) if done is None else done[0]

            predict.kernel_note = None
            return predict
    python_predict.kernel_note = note
    return python_predict


class SmcState(NamedTuple):
    """The sliding-mode controller's state between two samples, as the FMU saves and restores it
    (getFMUstate, serialization: the fields in this order, as floats).

    int_e1: integral of the angle error e1 (rad.s), a forward-Euler sum of the samples.
    int_e3: integral of the load-pressure error e3 (Pa.s).
    x_spool_est: the controller's estimate of the spool position at this sample (m).
    samples: samples committed so far (1: a count; 0 before the first).
    tau_est: the lumped-torque estimate in force before this sample (N.m).
    omega_pred: the one-period prediction of this sample's omega (rad/s).
    p1_pred, p2_pred: the one-period prediction of this sample's p1 and p2 (Pa).
    e0: the angle error at the start of the start-up move in force (rad).
    e0_dot: the velocity error at that start (rad/s).
    t0: the time of that start (s, from the first sample): the first sample or the last jump of
        the reference.
    theta_ref_next: the reference's angle extrapolated to this sample, to see a jump (rad).
    beta_hat: the bulk-modulus estimate in force for this sample (Pa; starts at beta_e).
    dp1_pred, dp2_pred: the predicted change of p1 and p2 over the period now running (Pa), which
        the bulk-modulus estimate compares with the measured one.
    a0: the acceleration error at the start of the start-up move (rad/s2; 0 after a jump).
    information: the running mean of the recent periods' excitation of the bulk-modulus estimate
        (Pa^2, bulk_modulus_estimate).
    """

    int_e1: float
    int_e3: float
    x_spool_est: float
    samples: float
    tau_est: float
    omega_pred: float
    p1_pred: float
    p2_pred: float
    e0: float
    e0_dot: float
    t0: float
    theta_ref_next: float
    beta_hat: float
    dp1_pred: float
    dp2_pred: float
    a0: float
    information: float


_new_state = tuple.__new__


class SlidingModeController:
    """The law with its own state, in the shape every controller module here offers.

    compute(ref, meas) -> (i_valve_mA before saturation, analysis outputs) changes nothing;
    advance(ref, meas, i_applied, i_requested) commits one sample (error integrals, spool and torque
    estimates) and returns the predicted measurements one period later. state is a SmcState (a
    tuple of floats, whose fields say what each is); setting it takes any sequence of as many floats.

    The pieces it composes: the law (make_law's), the one-period prediction (make_predictor), the
    torque observer (torque_observer), the start-up move (startup_profiles.StartupMove) and the
    bulk-modulus estimate (bulk_modulus_estimate), on which the law and the prediction are rebuilt.
    """

    PARAMETERS = MODEL_PARAMETERS + GAINS
    OUTPUTS = (
        VariableSpec("s", "output", "", 0.0, "Sliding function s = de_c/dt + lambda e_c"),
        VariableSpec("e1", "output", "rad", 0.0, "Angle error the law tracks: theta - theta_ref, less the start-up move while it lasts", display_unit="deg"),
        VariableSpec("e3", "output", "Pa", 0.0, "Load-pressure error p_load - p_load_ref"),
        VariableSpec("i_eq", "output", "mA", 0.0, "Equivalent control I_eq (before saturation)"),
        VariableSpec("i_sw", "output", "mA", 0.0, "Switching control I_sw (before saturation)"),
        VariableSpec("p_load_ref", "output", "Pa", 0.0, "Desired load pressure x3d of eq. (22), with the torque estimate"),
        VariableSpec("tau_est", "output", "N.m", 0.0, "Lumped external torque on the arm estimated by the controller (model error, friction, disturbance)"),
        VariableSpec("beta_e_est", "output", "Pa", 0.0, "Bulk-modulus estimate the law and its gains use at this sample"),
    )

    def __init__(self, params: dict, Tc: float):
        validate_parameters(params)
        self.params = with_preset(params)
        # controller_interface.SampledController takes the timing from here where a preset fixes it.
        self.required_timing = "same_instant" if params["preset"] == "paper" else None
        self.Tc = Tc
        C1, _ = arm_model.inertia_and_gravity(self.params)
        self._spool_decay = arm_model.spool_decay(self.params, Tc)
        self._residual_to_torque = residual_to_torque(C1, Tc, self.params["tau_obs"])  # N.m per rad/s
        self._tau_max = self.params["tau_est_max"]
        self._pressure_gain = self.params["pressure_gain"]
        self.startup_move = StartupMove(self.params, Tc, smc_gain_rule.REACHING_PER_SAMPLE)
        self._estimate = bulk_modulus_estimate.BulkModulusEstimate(
            self.params, Tc, self.params["beta_e_min"], self.params["beta_e_max"],
            arm_model.hydraulic_natural_frequency(self.params, 1.0))
        self._built_beta = None
        self.gains = None  # the gains in force (given or from the rule at the estimate), by name
        self._build(self.params["beta_e"])
        self._state = SmcState(*(0.0,) * 12, self.params["beta_e"], 0.0, 0.0, 0.0, 0.0)
        self._last = (None, None)  # (arguments, result) of the last evaluation: compute then advance

    def _build(self, beta):
        """The law and the predictor for the bulk-modulus estimate beta (Pa)."""
        model = dict(self.params, beta_e=beta)
        model = smc_gain_rule.resolve_gains(model, model["beta_e"], self.Tc)
        self.gains = {name: model[name] for name in smc_gain_rule.GAIN_NAMES}
        self.law = _law_with_gains(model, self.Tc)
        self.predict = make_predictor(model, self.Tc)
        self._built_beta = beta

    @property
    def parameters_in_force(self) -> dict:
        """{parameter: value} the law runs with where it is not the value set: the gains left at 0,
        from the rule at the bulk-modulus estimate of now (at the start: the model's beta_e; they
        follow the estimate as it adapts), and preset = paper's structure. The FMU's parameters
        read these after initialization."""
        structure = {name: self.params[name] for name in PAPER_STRUCTURE} if self.params["preset"] == "paper" else {}
        return {**structure, **self.gains}

    @property
    def kernel_note(self):
        """Why the prediction runs in Python where kernel = native was asked for, else None."""
        return self.predict.kernel_note

    @property
    def state(self) -> SmcState:
        return self._state

    @state.setter
    def state(self, values):
        self._state = SmcState._make(values)

    @property
    def bulk_modulus_estimate(self) -> float:
        """beta_hat (Pa) in force for the next sample."""
        return self._state.beta_hat

    def _torque_estimate(self, omega):
        """The torque estimate (N.m) for this sample (torque_observer); none moves it before the
        first prediction."""
        state = self._state
        if state.samples == 0.0:
            return state.tau_est
        return updated_torque_estimate(state.tau_est, omega, state.omega_pred, self._residual_to_torque, self._tau_max)

    def _estimated(self, meas):
        """The measurements with the pressures blended with their prediction (pressure_gain)."""
        gain = self._pressure_gain
        state = self._state
        if gain == 1.0 or state.samples == 0.0:
            return meas
        theta, omega, p1, p2 = meas
        p1_pred, p2_pred = state.p1_pred, state.p2_pred
        return theta, omega, p1_pred + gain * (p1 - p1_pred), p2_pred + gain * (p2 - p2_pred)

    def _evaluate(self, ref, meas):
        state = self._state
        key = (ref, meas, state)
        if self._last[0] != key:
            if state.beta_hat != self._built_beta:
                self._build(state.beta_hat)
            move = self.startup_move
            start = move.start(ref, meas, state)
            ref = move.shaped(ref, start, state.samples)
            tau_est = self._torque_estimate(meas[1])
            estimated = self._estimated(meas)
            self._last = key, (estimated, self.law(ref, estimated, (state.int_e1, state.int_e3), state.x_spool_est,
                                                 state.samples == 0.0, tau_est), start)
        return self._last[1]

    def compute(self, ref, meas):
        i, _, outputs = self._evaluate(ref, meas)[1]
        return i, outputs

    def advance(self, ref, meas, i_applied, i_requested=None):
        estimated, (_, (int_e1, int_e3), outputs), (e0, e0_dot, t0, a0) = self._evaluate(ref, meas)
        Tc = self.Tc
        tau_est = outputs["tau_est"]
        state = self._state
        x_spool_est = state.x_spool_est
        int_e1 += outputs["e1"] * Tc
        int_e3 += outputs["e3"] * Tc
        beta, information = self._bulk_modulus_update(estimated)
        if abs(math.log(beta / self._built_beta)) > _REBUILD_LOG_BETA:
            # New gains from the rule: e_c = w1 e1 + w2 int e1 + w3 int e3 is kept continuous by
            # taking its change up in int e3, so the surface does not jump with the estimate.
            before = self.gains
            self._build(beta)
            after = self.gains
            int_e3 += ((before["w1"] - after["w1"]) * outputs["e1"] + (before["w2"] - after["w2"]) * int_e1
                       + (before["w3"] - after["w3"]) * int_e3) / after["w3"]
        else:
            beta = self._built_beta
        predicted = self.predict(estimated, x_spool_est, i_applied, tau_est)
        # tuple.__new__ rather than SmcState(...): the generated __new__'s binding of 17 arguments
        # costs about a microsecond, 4 % of this step.
        self._state = _new_state(SmcState, (int_e1, int_e3, arm_model.spool_after_held_current(self.params, x_spool_est, i_applied, Tc, self._spool_decay),
                                             state.samples + 1.0, tau_est, predicted[1], predicted[2], predicted[3], e0,
                                             e0_dot, t0, extrapolate_reference(ref, Tc)[0], beta,
                                             predicted[2] - estimated[2], predicted[3] - estimated[3], a0, information))
        return predicted[:4]

    def _bulk_modulus_update(self, estimated):
        """(beta_hat Pa, information Pa^2) after this sample: the measured pressure change over the
        last period against the one the model predicted (bulk_modulus_estimate.BulkModulusEstimate)."""
        state = self._state
        beta = state.beta_hat
        if state.samples == 0.0 or self._estimate.gain == 0.0:
            return beta, state.information
        p1_pred, p2_pred, dp1_pred, dp2_pred = state.p1_pred, state.p2_pred, state.dp1_pred, state.dp2_pred
        dp_measured = (estimated[2] - (p1_pred - dp1_pred), estimated[3] - (p2_pred - dp2_pred))
        return self._estimate.updated(beta, state.information, dp_measured, (dp1_pred, dp2_pred))
