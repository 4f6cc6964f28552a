"""The servo-hydraulic axis controller, the baseline the seed paper argues against (docs/controller.md
section 7.4): P on position (an integral for the steady flows only), velocity and acceleration
feed-forward from the valve's flow model,
and dynamic load-pressure feedback for damping (the standard structure of Jelali & Kroll,
"Hydraulic Servo-systems", ch. 7; Merritt, "Hydraulic Control Systems", sec. 8).

Pure Python, standard library only (it runs inside the controller FMU). Same interface as
sliding_mode_law.SlidingModeController (controller_interface.py): compute(ref, meas) changes
nothing, advance(ref, meas, i_applied) commits one sample, `state` is a tuple of floats.

Law, one sample k every Tc seconds, e = theta_ref - theta (rad), meas = (theta, omega, p1, p2),
ref = (theta_ref, omega_ref, alpha_ref, jerk_ref):
    i_p  = Kp e_b(e), e_b = e for |e| <= D / K_v^2 (K_v = Kp G_v, velocity_gain; D = decel_up for
           e >= 0, decel_down below), beyond it sign(e) sqrt(2 D (|e| - D / (2 K_v^2))) / K_v: the
           braking curve, so that the arm following the asked velocity stops at D at most
    i_i  = Ki * Tc * sum_{j<k} e_j  (+ anti-windup correction), kept in mA; a sample counts only
           where |e| <= integral_window and the loop is off its braking curve
    i_d  = Kd * d_k, d_k = a d_{k-1} + (1 - a) (y_k - y_{k-1}) / Tc, a = tau_d / (tau_d + Tc)
           (first-order filtered backward difference; y = e, or y = -theta when
           derivative_on = measurement; Kd = 0 by default: the pressure feedback damps instead)
    i_ff = x_v / K_I with x_v = arm_model.spool_for_velocity(model, theta_ref, omega_ref + t_lead alpha_ref,
           p_L,ref): the spool opening whose steady flow moves the arm at the reference velocity against the
           load pressure the reference needs, p_L,ref = arm_model.holding_load_pressure(model, theta_ref,
           alpha_ref), lead t_lead on the acceleration (feed_forward = flow; none: 0)
    i_pf = -Kpf h_k, h_k = b (h_{k-1} + q_k - q_{k-1}), b = tau_hp / (tau_hp + Tc), q = (p1 - r p2) - p_L,ref:
           the load pressure's deviation from the reference's, high-passed (backward Euler), so that a
           steady load the model does not know (payload, friction) is not fought; q_{-1} = q_0
    i = i_p + i_i + i_d + i_ff + i_pf, then moved towards the current applied over the last period so
        that |i - i_last| <= a Tc / G_v, a = accel_up (a command up growing), decel_up (shrinking),
        accel_down, decel_down likewise: the rate limit (saturated to +-i_max by
        controller_interface.SampledController)
Anti-windup uses the applied (saturated) current and the requested one that advance() receives:
    back_calculation: i_i += Ki Tc e + (Tc / Tt) (i_applied - i_requested)
    clamping: the integral is not advanced while saturated and e would drive further into it
    none: i_i += Ki Tc e
One-period prediction (for the predictive timing of controller_interface.SampledController): the
PID has no dynamic model of the plant; it extrapolates the angle with the velocity it is given,
theta(t + Tc) = theta + Tc omega, and keeps the other measurements.
"""
import math

from controller_fmu import bulk_modulus_estimate
from plant_fmu import arm_model
from slave_support.specs import ParameterError, VariableSpec, validate_values

ANTI_WINDUP = ("back_calculation", "clamping", "none")
DERIVATIVE_ON = ("measurement", "error")
FEED_FORWARDS = ("flow", "none")

# gain_rule = model (the default): every gain of RULE_GAINS left at 0 comes from the rule over the
# PID's own model of the plant (pid_gains, docs/controller.md section 7.4): the payload M and the
# bulk modulus beta_e; the geometry, valve and supply are the plant's defaults. A gain set (not 0)
# wins over the rule, as the SMC's do. The rule is scheduled on an online estimate of the bulk
# modulus (bulk_modulus_estimate, the SMC's, from the continuity equations over the measured
# motion): beta_e is its start and its lower bound, the soft end of real oil (1e9 Pa) by default,
# so that the gains in force before the oil has shown itself hold on every oil; beta_adaptation = 0
# keeps the gains at beta_e (a fixed-gain PID designed for that oil).
# gain_rule = given: every gain as set (0 is a gain then: no integral, no pressure feedback).
PID_MODEL_NAMES = ("M", "beta_e", "beta_e_max")
RULE_GAINS = ("Kp", "Ki", "integral_window", "Kpf", "tau_hp", "t_lead", "accel_up", "decel_up", "accel_down", "decel_down")
GAIN_RULES = ("model", "given")

# The rule's constants (docs/controller.md section 7.4 derives each):
STIFF_DAMPING = 0.35      # zeta the load-pressure feedback gives the stiffest oil's mode (its loop gain there 2 zeta < 1)
GAIN_MARGIN = 2.0         # of the damped hydraulic mode: K_v = 2 zeta omega_h / GAIN_MARGIN
DELAY_PHASE = 0.25        # rad: the phase the loop's dead time may take at the crossover, omega_c T_d
INTEGRAL_FRACTION = 0.2   # the integral's corner as a fraction of the crossover (it acts inside integral_window only)
HIGH_PASS_FRACTION = 0.5  # the pressure feedback's high-pass corner as a fraction of the crossover
# The braking curve's decelerations: the metering bounds (arm_model.metered_accelerations) with both
# chambers at least BRAKING_MARGIN above gauge zero, for a payload up to 1.5 M, derated for the loop's lag.
BRAKING_MARGIN = 10e5     # Pa
BRAKING_DERATING = 0.8
BRAKING_PAYLOAD_MARGIN = 0.5

MODEL = (
    VariableSpec("gain_rule", "parameter", "", "model", "model: gains left at 0 from the PID's plant model (M, beta_e, beta_e_max) and Tc, docs/controller.md section 7.4, a gain set used as set; given: every gain as set, 0 included", "choice", GAIN_RULES),
    VariableSpec("M", "parameter", "kg", 22.0, "PID's plant model: payload mass at the arm tip (gain rule and feed-forward)", "nonnegative"),
    VariableSpec("beta_e", "parameter", "Pa", 1e9, "PID's plant model: bulk modulus the gain rule starts from and never schedules below (the soft end of real oil by default); with beta_adaptation = 0 the oil the gains are designed for", "positive"),
    VariableSpec("beta_e_max", "parameter", "Pa", 30e9, "PID's plant model: the stiffest oil the loop must stay stable on (caps the pressure feedback and the bulk-modulus estimate, gain rule)", "positive"),
    *bulk_modulus_estimate.SETTINGS,
)
# The gains are built on the estimate rounded to this step in ln(beta): 2 %, far below the factor
# the rule's gain margin allows, and a rebuild every few samples at most while the estimate moves.
SCHEDULE_STEP = 0.02
GAINS = (
    VariableSpec("Kp", "parameter", "mA/rad", 0.0, "Proportional gain on e = theta_ref - theta (0 with gain_rule = model: from the rule)", "nonnegative"),
    VariableSpec("Ki", "parameter", "mA/(rad.s)", 0.0, "Integral gain (0 with gain_rule = model: from the rule)", "nonnegative"),
    VariableSpec("integral_window", "parameter", "rad", 0.0, "The integral advances only while |e| is within this window (0: everywhere; with gain_rule = model, 0 takes the rule's: the error the cylinder's leakage at full supply leaves the P loop with)", "nonnegative", display_unit="deg"),
    VariableSpec("Kd", "parameter", "mA.s/rad", 0.0, "Derivative gain (on the filtered derivative; not part of the rule)", "nonnegative"),
    VariableSpec("tau_d", "parameter", "s", 0.01, "Time constant of the first-order derivative filter", "nonnegative"),
    VariableSpec("derivative_on", "parameter", "", "measurement", "Differentiate the error (error) or -theta (measurement, no kick at reference steps)", "choice", DERIVATIVE_ON),
    VariableSpec("Kpf", "parameter", "mA/Pa", 0.0, "Dynamic load-pressure feedback gain on the high-passed p_L - p_L,ref (0 with gain_rule = model: from the rule)", "nonnegative"),
    VariableSpec("tau_hp", "parameter", "s", 0.0, "Time constant of the pressure feedback's high-pass filter (0 with gain_rule = model: from the rule)", "nonnegative"),
    VariableSpec("feed_forward", "parameter", "", "flow", "flow: the valve current whose steady flow moves the arm at the reference velocity against the reference's load pressure (the PID's model); none", "choice", FEED_FORWARDS),
    VariableSpec("t_lead", "parameter", "s", 0.0, "Acceleration feed-forward: the flow feed-forward is taken at omega_ref + t_lead alpha_ref (0 with gain_rule = model: from the rule, the valve lag plus half a sample)", "nonnegative"),
    VariableSpec("accel_up", "parameter", "rad/s2", 0.0, "Largest arm acceleration the command may ask for when speeding up a move up (piston extending): rate limit |i_k - i_k-1| <= accel_up Tc / G_v (0 with gain_rule = model: from the rule)", "nonnegative"),
    VariableSpec("decel_up", "parameter", "rad/s2", 0.0, "Largest deceleration of a move up: the rate limit while slowing it, and the braking curve, velocity at most sqrt(2 decel_up |e|) (0 with gain_rule = model: from the rule)", "nonnegative"),
    VariableSpec("accel_down", "parameter", "rad/s2", 0.0, "As accel_up, for a move down (piston retracting)", "nonnegative"),
    VariableSpec("decel_down", "parameter", "rad/s2", 0.0, "As decel_up, for a move down", "nonnegative"),
    VariableSpec("anti_windup", "parameter", "", "back_calculation", "Anti-windup: back_calculation (tracking time Tt), clamping (conditional integration) or none", "choice", ANTI_WINDUP),
    VariableSpec("Tt", "parameter", "s", 0.05, "Tracking time constant of the back-calculation anti-windup (>= Tc)", "positive"),
)


def default_parameters() -> dict:
    return {spec.name: spec.start for spec in MODEL + GAINS}


def plant_model(model: dict) -> dict:
    """The PID's model of the plant: arm_model's defaults with the PID's M and beta_e."""
    return dict(arm_model.default_parameters(), **model)


def velocity_gain(plant: dict) -> float:
    """G_v (rad/s per mA): the arm's steady velocity per valve current at mid-stroke, holding the
    arm there (arm_model.spool_for_velocity at the holding load pressure, linear in omega)."""
    theta = plant["theta_mid_stroke"]
    spool_per_omega = arm_model.spool_for_velocity(plant, theta, 1.0, arm_model.holding_load_pressure(plant, theta))
    return plant["K_I"] / spool_per_omega


def pid_gains(model: dict, Tc: float) -> dict:
    """The rule's gains from the PID's model (its M, beta_e and beta_e_max over the plant's defaults)
    and Tc: Kp (mA/rad), Ki (mA/(rad.s)), Kpf (mA/Pa), tau_hp (s), t_lead (s), decel_up and
    decel_down (rad/s2). docs/controller.md 7.4 derives each.

    Linearised at mid-stroke, the valve a velocity source G_v below the hydraulic mode:
        theta/i = G_v / (s (s^2/omega_h^2 + 2 zeta s/omega_h + 1))
    with zeta ~ 0 (zero-lapped valve at rest, leakage 2e-12). Feeding back the load pressure,
    i -= Kpf p_L, puts into the torque equation d(tau)/dt = K_h (G_v i - omega) the term
    -(K_h G_v Kpf / (A1 J)) tau: 2 zeta omega_h = K_h G_v Kpf / (A1 J), and with K_h = C1 omega_h^2,
    zeta = Kpf G_v C1 omega_h / (2 A1 J) grows as sqrt(beta_e) for a fixed Kpf.
    On the stiffest oil the mode sits near the Nyquist frequency (omega_h Tc ~ 2 at 30e9) where the
    loop's dead time has turned its phase around: there the feedback may only stay below unit loop
    gain, 2 zeta < 1, and STIFF_DAMPING = 0.35 at beta_e_max sets Kpf; the design oil beta_e gets
    zeta_d = STIFF_DAMPING sqrt(beta_e / beta_e_max).
    The position loop's gain K_v = Kp G_v (1/s) is the crossover omega_c, the smaller of
        2 zeta_d omega_h(beta_e) / GAIN_MARGIN   (gain margin of the damped mode of the design oil)
        DELAY_PHASE / T_d, T_d = 1.5 Tc + tau_v (the predictive timing's period, half the hold, the valve)
    Ki = INTEGRAL_FRACTION omega_c Kp, advancing only within integral_window = Clm (Ps - Pr) / (A1 J K_v):
    the integral is for the steady flows the feed-forward does not know (leakage, at most Clm (Ps - Pr),
    friction), not for the move, whose error the cylinder's own integration closes; tau_hp = 1 / (HIGH_PASS_FRACTION omega_c);
    t_lead = tau_v + Tc / 2 (the valve lag and the hold's half period the flow arrives late by);
    decel_up, decel_down: arm_model.metered_accelerations' decelerations (BRAKING_* constants)."""
    plant = plant_model(model)
    J, _, _ = arm_model.mid_stroke_lever_and_volumes(plant)
    C1, _ = arm_model.inertia_and_gravity(plant)
    G_v = velocity_gain(plant)
    omega_h_stiff = arm_model.hydraulic_natural_frequency(plant, plant["beta_e_max"])
    Kpf = 2.0 * STIFF_DAMPING * plant["A1"] * J / (G_v * C1 * omega_h_stiff)
    design_damping = STIFF_DAMPING * math.sqrt(plant["beta_e"] / plant["beta_e_max"])
    omega_h = arm_model.hydraulic_natural_frequency(plant, plant["beta_e"])
    dead_time = 1.5 * Tc + plant["tau_v"]
    crossover = min(2.0 * design_damping * omega_h / GAIN_MARGIN, DELAY_PHASE / dead_time)
    Kp = crossover / G_v
    limits = arm_model.metered_accelerations(plant, BRAKING_MARGIN, BRAKING_DERATING, BRAKING_PAYLOAD_MARGIN)
    window = plant["Clm"] * (plant["Ps"] - plant["Pr"]) / (plant["A1"] * J * crossover)
    return {"Kp": Kp, "Ki": INTEGRAL_FRACTION * crossover * Kp, "integral_window": window, "Kpf": Kpf,
            "tau_hp": 1.0 / (HIGH_PASS_FRACTION * crossover), "t_lead": plant["tau_v"] + 0.5 * Tc,
            "accel_up": limits[1][0], "decel_up": limits[1][1], "accel_down": limits[-1][0], "decel_down": limits[-1][1]}


def resolve_gains(params: dict, Tc: float) -> dict:
    """params with, for gain_rule = model, every gain of RULE_GAINS left at 0 replaced by the rule's;
    a gain set stays as set (gain_rule = given: all stay as set)."""
    if params["gain_rule"] != "model":
        return dict(params)
    rule = pid_gains({name: params[name] for name in PID_MODEL_NAMES}, Tc)
    return dict(params, **{name: rule[name] for name in RULE_GAINS if params[name] == 0.0})


def validate_parameters(params: dict, Tc: float) -> None:
    validate_values(MODEL + GAINS, params)
    bulk_modulus_estimate.check_settings(params)
    if params["beta_e_max"] < params["beta_e"]:
        raise ParameterError("beta_e_max", params["beta_e_max"], f"must not be below the design oil's beta_e = {params['beta_e']!r} Pa (it is the stiffest oil the loop must hold on)")
    if params["anti_windup"] == "back_calculation" and params["Tt"] < Tc:
        raise ParameterError("Tt", params["Tt"], f"must not be below the sample period Tc = {Tc!r} s (the discrete tracking loop would overshoot)")


class PIDController:
    """Discrete PI(D) with flow feed-forward, dynamic load-pressure feedback and anti-windup, its
    rule's gains scheduled on an online estimate of the bulk modulus.

    state = (i_i mA: integral part in force for the next sample, d rad/s: filtered derivative
    at the last sample, y_prev rad: differentiated signal at the last sample, samples taken,
    h Pa: high-passed pressure deviation at the last sample, q_prev Pa: the deviation itself,
    i_last mA: the current applied over the last period, which the rate limit counts from,
    beta_hat Pa: the bulk-modulus estimate the gains are built on, information Pa^2: the estimate's
    running mean of recent excitation, x_spool m: the spool position estimated at the last sample,
    theta_prev rad, p1_prev Pa, p2_prev Pa: the last sample's measurements, which the estimate's
    continuity check over the period starts from).
    """

    PARAMETERS = MODEL + GAINS
    OUTPUTS = (
        VariableSpec("e1", "output", "rad", 0.0, "Angle error theta - theta_ref (same sign convention as the SMC)", display_unit="deg"),
        VariableSpec("i_p", "output", "mA", 0.0, "Proportional part of the current"),
        VariableSpec("i_i", "output", "mA", 0.0, "Integral part of the current"),
        VariableSpec("i_d", "output", "mA", 0.0, "Derivative part of the current"),
        VariableSpec("i_ff", "output", "mA", 0.0, "Flow feed-forward part of the current (reference velocity and acceleration)"),
        VariableSpec("i_pf", "output", "mA", 0.0, "Dynamic load-pressure feedback part of the current"),
        VariableSpec("beta_e_est", "output", "Pa", 0.0, "Bulk-modulus estimate the gains in force are built on"),
    )

    def __init__(self, params: dict, Tc: float):
        full = default_parameters()
        full.update({k: v for k, v in params.items() if k in full})
        validate_parameters(full, Tc)
        self.Tc = Tc
        self._asked = full  # the gains as set: 0 for a rule gain means the rule's at the estimate
        self._schedule(full["beta_e"])
        self.area_ratio = self.model["A2"] / self.model["A1"]
        self.a = full["tau_d"] / (full["tau_d"] + Tc)
        self.on_error = full["derivative_on"] == "error"
        self.flow_feed_forward = full["feed_forward"] == "flow"
        # The estimate: the plant's continuity equations with the PID's model at 1 Pa of bulk
        # modulus (every term of dp/dt scales with beta_e, no air), times beta_hat.
        self._pressure_rates_per_beta = arm_model.make_derivatives(dict(self.model, beta_e=1.0, air_fraction=0.0))
        self._estimate = bulk_modulus_estimate.BulkModulusEstimate(full, Tc, full["beta_e"], full["beta_e_max"],
                                                                   arm_model.hydraulic_natural_frequency(self.model, 1.0))
        # The period's mean spool position is x_inf + (x_0 - x_inf) * this (first-order lag, held current).
        self._spool_mean_share = self.model["tau_v"] / Tc * (1.0 - arm_model.spool_decay(self.model, Tc))
        self.state = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, full["beta_e"], 0.0, 0.0, 0.0, 0.0, 0.0)

    def _schedule(self, beta):
        """The gains in force from the rule at the bulk modulus beta (Pa): resolve_gains with the
        model's beta_e at beta, and what the law derives from them."""
        full = resolve_gains(dict(self._asked, beta_e=beta), self.Tc)
        full["beta_e"] = self._asked["beta_e"]
        self.params = full
        self._scheduled_beta = beta
        self.model = plant_model({name: full[name] for name in PID_MODEL_NAMES})
        self.b = full["tau_hp"] / (full["tau_hp"] + self.Tc)
        # The position loop's velocity gain K_v = Kp G_v (1/s) and where the braking curve takes over
        # from it: |e| > decel / K_v^2 (rad), for a move up (+1) and down (-1).
        g_v = velocity_gain(self.model)
        self.loop_gain = full["Kp"] * g_v
        self.braking = {1: full["decel_up"], -1: full["decel_down"]}
        # The rate limit in mA per sample: (speeding up, slowing down) for a command up (+1) and down (-1).
        per_sample = self.Tc / g_v
        self.max_change = {1: (full["accel_up"] * per_sample, full["decel_up"] * per_sample),
                           -1: (full["accel_down"] * per_sample, full["decel_down"] * per_sample)}

    def _scheduled_for(self, beta):
        """The bulk modulus (Pa) the gains are built on for the estimate beta (Pa): beta_e times a
        whole power of exp(SCHEDULE_STEP), the nearest: a function of the state alone, so that a
        restored state gets its own gains back, and beta_e itself until the estimate has moved."""
        steps = round(math.log(beta / self._asked["beta_e"]) / SCHEDULE_STEP)
        return self._asked["beta_e"] * math.exp(SCHEDULE_STEP * steps) if steps else self._asked["beta_e"]

    @property
    def bulk_modulus_estimate(self) -> float:
        """beta_hat (Pa) the gains in force for the next sample are built on."""
        return self.state[7]

    @property
    def parameters_in_force(self) -> dict:
        """{gain: value} of RULE_GAINS the law runs with (gain_rule = model: a gain left at 0 is
        the rule's); the FMU's parameters read these after initialization."""
        return {name: self.params[name] for name in RULE_GAINS}

    def _evaluate(self, ref, meas):
        scheduled = self._scheduled_for(self.state[7])
        if scheduled != self._scheduled_beta:
            self._schedule(scheduled)
        p = self.params
        i_int, d_prev, y_prev, samples, h_prev, q_prev, i_last = self.state[:7]
        theta_ref, omega_ref, alpha_ref, _ = ref
        theta, _, p1, p2 = meas
        e = theta_ref - theta
        y = e if self.on_error else -theta
        p_load_ref = arm_model.holding_load_pressure(self.model, theta_ref, alpha_ref)
        q = p1 - self.area_ratio * p2 - p_load_ref
        if samples == 0.0:
            d = 0.0  # no previous sample: no derivative yet, and the pressure filter starts at rest
            h = 0.0
        else:
            d = self.a * d_prev + (1.0 - self.a) * (y - y_prev) / self.Tc
            h = self.b * (h_prev + q - q_prev)
        if self.flow_feed_forward:
            omega_ff = omega_ref + p["t_lead"] * alpha_ref
            i_ff = arm_model.spool_for_velocity(self.model, theta_ref, omega_ff, p_load_ref, p1 - p2) / self.model["K_I"]
        else:
            i_ff = 0.0
        i_p = p["Kp"] * self._braked_error(e)
        i_d = p["Kd"] * d
        i_pf = -p["Kpf"] * h
        i = i_p + i_int + i_d + i_ff + i_pf
        i = self._rate_limited(i, i_last)
        outputs = {"e1": -e, "i_p": i_p, "i_i": i_int, "i_d": i_d, "i_ff": i_ff, "i_pf": i_pf,
                   "beta_e_est": self._scheduled_beta}
        return i, e, y, d, h, q, outputs

    def _braked_error(self, e):
        """e (rad) where the loop is linear; beyond |e| = D / K_v^2 the error whose K_v times is the
        braking curve's velocity sqrt(2 D (|e| - D / (2 K_v^2))) (value and slope continuous there),
        so that the arm, following the asked velocity, decelerates at D at most."""
        direction = 1 if e >= 0.0 else -1
        decel, k_v = self.braking[direction], self.loop_gain
        if decel <= 0.0 or k_v <= 0.0:
            return e
        linear_end = decel / (k_v * k_v)
        if abs(e) <= linear_end:
            return e
        return direction * math.sqrt(2.0 * decel * (abs(e) - 0.5 * linear_end)) / k_v

    def _rate_limited(self, i, i_last):
        """i (mA) moved towards i_last so that the arm's asked acceleration stays within the
        metered bounds: speeding a move up or down by accel_*, slowing it by decel_* (a limit of 0: none)."""
        direction = 1 if i_last > 0.0 or (i_last == 0.0 and i >= 0.0) else -1
        speed_up, slow_down = self.max_change[direction]
        rise, fall = (speed_up, slow_down) if direction == 1 else (slow_down, speed_up)
        if rise > 0.0 and i > i_last + rise:
            i = i_last + rise
        if fall > 0.0 and i < i_last - fall:
            i = i_last - fall
        return i

    def _integrates(self, e):
        """Inside the integral's window (if any) and on the linear part of the loop."""
        window = self.params["integral_window"]
        if window > 0.0 and abs(e) > window:
            return False
        decel, k_v = self.braking[1 if e >= 0.0 else -1], self.loop_gain
        return decel <= 0.0 or k_v <= 0.0 or abs(e) <= decel / (k_v * k_v)

    def _bulk_modulus_update(self, meas):
        """(beta_hat Pa, information Pa^2) after this sample: the pressure change measured over the
        last period against the one the continuity equations give with beta_hat for the motion
        measured over it (the arm's angle change, not a prediction of it: what the PID does not
        model, payload and friction, does not enter), the spool's mean opening under the current
        held and the period's mean pressures (bulk_modulus_estimate.BulkModulusEstimate)."""
        i_int, _, _, samples, _, _, i_held, beta, information, x_spool, theta_prev, p1_prev, p2_prev = self.state
        if samples == 0.0 or self._estimate.gain == 0.0:
            return beta, information
        theta, _, p1, p2 = meas
        Tc = self.Tc
        x_held = self.model["K_I"] * i_held
        x_mean = x_held + (x_spool - x_held) * self._spool_mean_share
        midpoint = (0.5 * (theta + theta_prev), (theta - theta_prev) / Tc, 0.5 * (p1 + p1_prev), 0.5 * (p2 + p2_prev), x_mean)
        rates = self._pressure_rates_per_beta(midpoint, 0.0, 0.0)
        dp_predicted = (beta * Tc * rates[2], beta * Tc * rates[3])
        return self._estimate.updated(beta, information, (p1 - p1_prev, p2 - p2_prev), dp_predicted)

    def compute(self, ref, meas):
        i, _, _, _, _, _, outputs = self._evaluate(ref, meas)
        return i, outputs

    def advance(self, ref, meas, i_applied, i_requested=None):
        """Commit the sample; i_requested (mA) is the command before saturation that produced
        i_applied (default: this sample's own command). Returns the predicted measurements at t + Tc."""
        p = self.params
        i, e, y, d, h, q, _ = self._evaluate(ref, meas)
        if i_requested is not None:
            i = i_requested
        i_int = self.state[0]
        # Outside its window, or on the braking curve, the move is not the integral's to make.
        step = p["Ki"] * self.Tc * e if self._integrates(e) else 0.0
        mode = p["anti_windup"]
        if mode == "back_calculation":
            i_int += step + self.Tc / p["Tt"] * (i_applied - i)
        elif mode == "clamping":
            saturated = i_applied != i
            if not (saturated and (i - i_applied) * step > 0.0):
                i_int += step
        else:
            i_int += step
        theta, omega, p1, p2 = meas
        beta, information = self._bulk_modulus_update(meas)
        x_spool = arm_model.spool_after_held_current(self.model, self.state[9], self.state[6], self.Tc)
        self.state = (i_int, d, y, self.state[3] + 1.0, h, q, i_applied, beta, information, x_spool, theta, p1, p2)
        return theta + self.Tc * omega, omega, p1, p2
