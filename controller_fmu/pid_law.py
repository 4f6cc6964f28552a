"""A position PID for the arm, the baseline the seed paper argues against (docs/controller.md).

Pure Python, standard library only (it runs inside the controller FMU). Same interface as
sliding_mode_law.SlidingModeController (controller_interface.py): compute(ref, meas) changes
nothing, advance(ref, meas, i_applied) commits one sample, `state` is a tuple of floats.

Law, one sample k every Tc seconds, e = theta_ref - theta (rad):
    i_p = Kp e
    i_i = Ki * Tc * sum_{j<k} e_j  (+ anti-windup correction), kept in mA
    i_d = Kd * d_k, d_k = a d_{k-1} + (1 - a) (y_k - y_{k-1}) / Tc, a = tau_d / (tau_d + Tc)
          (first-order filtered backward difference; y = e, or y = -theta when
          derivative_on = measurement, which avoids the derivative kick at a reference step)
    i_ff = Kff * omega_ref (optional velocity feed-forward; 0 by default)
    i = i_p + i_i + i_d + i_ff   (saturated to +-i_max by controller_interface.SampledController)
Anti-windup uses the applied (saturated) current and the requested one that advance() receives:
    back_calculation: i_i += Ki Tc e + (Tc / Tt) (i_applied - i_requested)
    clamping: the integral is not advanced while saturated and e would drive further into it
    none: i_i += Ki Tc e
One-period prediction (for the predictive timing of controller_interface.SampledController): the
PID has no model of the plant; it extrapolates the angle with the velocity it is given,
theta(t + Tc) = theta + Tc omega, and keeps the other measurements.
"""
import math

from controller_fmu import smc_gain_rule
from plant_fmu import arm_model
from slave_support.specs import ParameterError, VariableSpec, validate_values

ANTI_WINDUP = ("back_calculation", "clamping", "none")
DERIVATIVE_ON = ("measurement", "error")

# gain_rule = model (the default): Kp and Ki left at 0 come from the PID's own model of the plant
# (pid_gains, docs/controller.md section 7): the payload M and the bulk modulus beta_e, whose
# default is the soft end of real oil (1e9 Pa) since a PID has no estimate of it and must hold on
# every oil. A gain given (not 0) is used as given, as the SMC's are (smc_gain_rule.resolve_gains):
# one rule for both controllers. gain_rule = given: Kp and Ki as given, 0 included (0 is a gain
# then: a PD or an I controller).
PID_MODEL_NAMES = ("M", "beta_e")
RULE_GAIN_NAMES = ("Kp", "Ki")
CROSSOVER_FRACTION = 0.08  # position-loop crossover as a fraction of omega_h
GAIN_RULES = ("model", "given")
MODEL = (
    VariableSpec("gain_rule", "parameter", "", "model", "model: Kp and Ki left at 0 from the PID's plant model (M, beta_e) and Tc, docs/controller.md section 7, a gain given used as given; given: Kp and Ki as set, 0 included", "choice", GAIN_RULES),
    VariableSpec("M", "parameter", "kg", 22.0, "PID's plant model: payload mass at the arm tip (for the gain rule)", "nonnegative"),
    VariableSpec("beta_e", "parameter", "Pa", 1e9, "PID's plant model: bulk modulus of the oil (for the gain rule; the soft end of real oil by default)", "positive"),
)
GAINS = (
    VariableSpec("Kp", "parameter", "mA/rad", 0.0, "Proportional gain on e = theta_ref - theta (0: from the gain rule, unless gain_rule = given)", "nonnegative"),
    VariableSpec("Ki", "parameter", "mA/(rad.s)", 0.0, "Integral gain (0: from the gain rule, unless gain_rule = given)", "nonnegative"),
    VariableSpec("Kd", "parameter", "mA.s/rad", 0.0, "Derivative gain (on the filtered derivative)", "nonnegative"),
    VariableSpec("tau_d", "parameter", "s", 0.01, "Time constant of the first-order derivative filter", "nonnegative"),
    VariableSpec("derivative_on", "parameter", "", "measurement", "Differentiate the error (error) or -theta (measurement, no kick at reference steps)", "choice", DERIVATIVE_ON),
    VariableSpec("Kff", "parameter", "mA.s/rad", 0.0, "Velocity feed-forward gain on omega_ref", "nonnegative"),
    VariableSpec("anti_windup", "parameter", "", "back_calculation", "Anti-windup: back_calculation (tracking time Tt), clamping (conditional integration) or none", "choice", ANTI_WINDUP),
    VariableSpec("Tt", "parameter", "s", 0.05, "Tracking time constant of the back-calculation anti-windup (>= Tc)", "positive"),
)


def default_parameters() -> dict:
    return {spec.name: spec.start for spec in MODEL + GAINS}


def pid_gains(model: dict, Tc: float) -> dict:
    """Kp (mA/rad) and Ki (mA/(rad.s)) from the plant model (model: the PID's M and beta_e over the
    plant's defaults). The arm follows the valve as a velocity source below omega_h: omega per mA
    is G_v = kq sqrt((Ps - Pr)/2) K_I / (A1 J) at mid-stroke, so Kp = omega_c / G_v puts the
    position loop's crossover at omega_c = CROSSOVER_FRACTION omega_h (capped at 0.1/Tc), and
    Ki = 1.5 Kp omega_c puts the integral corner just above the crossover (the soft-oil tuning of
    issue 10, Kp 180 / Ki 1800 at 1.5e9, has it at 1.6 omega_c: the integral removes the payload error fast)."""
    plant = dict(arm_model.default_parameters(), **model)
    J, _, _ = smc_gain_rule.mid_stroke_lever_and_volumes(plant)
    velocity_gain = plant["kq"] * math.sqrt(0.5 * (plant["Ps"] - plant["Pr"])) * plant["K_I"] / (plant["A1"] * J)
    crossover = min(CROSSOVER_FRACTION * smc_gain_rule.hydraulic_natural_frequency(plant, plant["beta_e"]), 0.1 / Tc)
    Kp = crossover / velocity_gain
    return {"Kp": Kp, "Ki": 1.5 * Kp * crossover}


def validate_parameters(params: dict, Tc: float) -> None:
    validate_values(MODEL + GAINS, params)
    if params["anti_windup"] == "back_calculation" and params["Tt"] < Tc:
        raise ParameterError("Tt", params["Tt"], f"must not be below the sample period Tc = {Tc!r} s (the discrete tracking loop would overshoot)")


class PIDController:
    """Discrete PID with filtered derivative, anti-windup and optional velocity feed-forward.

    state = (i_i mA: integral part in force for the next sample, d rad/s: filtered derivative
    at the last sample, y_prev rad: differentiated signal at the last sample, samples taken).
    """

    PARAMETERS = MODEL + GAINS
    OUTPUTS = (
        VariableSpec("e1", "output", "rad", 0.0, "Angle error theta - theta_ref (same sign convention as the SMC)", display_unit="deg"),
        VariableSpec("i_p", "output", "mA", 0.0, "Proportional part of the current"),
        VariableSpec("i_i", "output", "mA", 0.0, "Integral part of the current"),
        VariableSpec("i_d", "output", "mA", 0.0, "Derivative part of the current"),
        VariableSpec("i_ff", "output", "mA", 0.0, "Velocity feed-forward part of the current"),
    )

    def __init__(self, params: dict, Tc: float):
        full = default_parameters()
        full.update({k: v for k, v in params.items() if k in full})
        validate_parameters(full, Tc)
        if full["gain_rule"] == "model":
            rule = pid_gains({name: full[name] for name in PID_MODEL_NAMES}, Tc)
            full.update({name: rule[name] for name in RULE_GAIN_NAMES if full[name] == 0.0})
        self.params = full
        self.Tc = Tc
        self.a = full["tau_d"] / (full["tau_d"] + Tc)
        self.on_error = full["derivative_on"] == "error"
        self.state = (0.0, 0.0, 0.0, 0.0)

    def _evaluate(self, ref, meas):
        p = self.params
        i_int, d_prev, y_prev, samples = self.state
        e = ref[0] - meas[0]
        y = e if self.on_error else -meas[0]
        if samples == 0.0:
            d = 0.0  # no previous sample: no derivative yet
        else:
            d = self.a * d_prev + (1.0 - self.a) * (y - y_prev) / self.Tc
        i_p = p["Kp"] * e
        i_d = p["Kd"] * d
        i_ff = p["Kff"] * ref[1]
        i = i_p + i_int + i_d + i_ff
        outputs = {"e1": -e, "i_p": i_p, "i_i": i_int, "i_d": i_d, "i_ff": i_ff}
        return i, e, y, d, outputs

    def compute(self, ref, meas):
        i, _, _, _, outputs = self._evaluate(ref, meas)
        return i, outputs

    def advance(self, ref, meas, i_applied, i_requested=None):
        """Commit the sample; i_requested (mA) is the command before saturation that produced
        i_applied (default: this sample's own command). Returns the predicted measurements at t + Tc."""
        p = self.params
        i, e, y, d, _ = self._evaluate(ref, meas)
        if i_requested is not None:
            i = i_requested
        i_int = self.state[0]
        step = p["Ki"] * self.Tc * e
        mode = p["anti_windup"]
        if mode == "back_calculation":
            i_int += step + self.Tc / p["Tt"] * (i_applied - i)
        elif mode == "clamping":
            saturated = i_applied != i
            if not (saturated and (i - i_applied) * step > 0.0):
                i_int += step
        else:
            i_int += step
        self.state = (i_int, d, y, self.state[3] + 1.0)
        theta, omega, p1, p2 = meas
        return theta + self.Tc * omega, omega, p1, p2
