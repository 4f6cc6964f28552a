"""Online estimate of the oil's effective bulk modulus from the chamber pressures (docs/controller.md section 7).

Pure Python, standard library only. Over one sample period every term of the continuity
equations (valve flow, piston motion, leakage) is scaled by beta_e / V, so the change of each
chamber pressure that the controller's model predicts with its estimate beta_hat relates to the
change measured as dp_meas ~ (beta_e / beta_hat) dp_pred. The estimate is a normalised gradient
step on ln(beta_hat) towards that ratio (least squares over the two chambers), weighted by how
much the period excited the pressures against how much the recent periods did (a running mean,
never below dp_scale^2), and projected on [beta_min, beta_max]:
the projection is what keeps the law's bounds honest from the first sample (the adaptive robust
control of Bin Yao: a robust law designed for the bounds, an adaptation that only improves it).

The settings both laws take for it (SETTINGS, check_settings) are written here once.
"""
import math

from slave_support.specs import ParameterError, VariableSpec

SETTINGS = (
    VariableSpec("beta_adaptation", "parameter", "", 0.3, "Share of the log-error of the bulk-modulus estimate removed per well-excited sample (it starts at beta_e, and the gain rule's gains follow it); 0 keeps it at beta_e", "nonnegative"),
    VariableSpec("beta_memory", "parameter", "s", 0.1, "Time over which the bulk-modulus estimate remembers how strongly recent periods excited the pressures: a period excited far less than those barely moves it", "positive"),
    VariableSpec("dp_excitation", "parameter", "Pa", 1e5, "Predicted pressure change over a period below which the period barely moves the bulk-modulus estimate", "positive"),
)


def check_settings(params: dict) -> None:
    """Raise ParameterError where beta_adaptation exceeds 1 (a step past the measured ratio); the
    specs of SETTINGS check the rest."""
    if params["beta_adaptation"] > 1.0:
        raise ParameterError("beta_adaptation", params["beta_adaptation"], "must lie in [0, 1]")

# The measured-to-predicted ratio one sample may move the estimate towards (a period in which the
# model missed something else, a cavitating chamber or an end stop, then costs at most this).
MAX_RATIO_PER_SAMPLE = 5.0


def updated_log_bulk_modulus(log_beta: float, information: float, dp_measured: tuple, dp_predicted: tuple,
                             gain: float, reliability: float, dp_scale: float, memory_decay: float,
                             log_beta_min: float, log_beta_max: float) -> tuple:
    """(ln(beta_hat), information) after one sample (beta_hat in Pa, information in Pa^2).

    dp_measured, dp_predicted: the change of (p1, p2) over the period (Pa), measured and predicted
    by the model with beta_hat. The sample's least-squares ratio counts with the weight
    w = reliability |dp_predicted|^2 (reliability in (0, 1] takes it down where the proportional
    view fails) against S = max(information, dp_scale^2), the running mean of the recent periods'
    weights: ln beta_hat moves by gain w / (S + w) of the log-ratio, and the running mean becomes
    memory_decay S + (1 - memory_decay) w. A period excited far less than the recent ones (the
    pressures ringing after a fast move, where what the model misses besides beta_e dominates a
    change of a few bar) then barely moves the estimate; after a hold S is back at dp_scale^2.
    """
    S = max(information, dp_scale * dp_scale)
    excitation = dp_predicted[0] * dp_predicted[0] + dp_predicted[1] * dp_predicted[1]
    weight = reliability * excitation
    information = memory_decay * S + (1.0 - memory_decay) * weight
    if gain == 0.0 or excitation == 0.0:
        return log_beta, information
    ratio = (dp_measured[0] * dp_predicted[0] + dp_measured[1] * dp_predicted[1]) / excitation
    ratio = min(max(ratio, 1.0 / MAX_RATIO_PER_SAMPLE), MAX_RATIO_PER_SAMPLE)
    moved = min(max(log_beta + gain * weight / (S + weight) * math.log(ratio), log_beta_min), log_beta_max)
    # The recent predicted changes scale with beta_hat (each is beta_hat / V times a volume change):
    # they are rescaled with it, so that a large move of the estimate does not leave the memory of
    # changes predicted with the old one (inflated by 1/25 after a fall from 15e9 to 3e9, say).
    return moved, information * math.exp(2.0 * (moved - log_beta))


class BulkModulusEstimate:
    """The estimate as a controller sampling every Tc (s) runs it: its settings, read from the
    parameters both laws name alike (beta_adaptation, beta_memory s, dp_excitation Pa), the bounds
    (Pa) it is projected on, and the reliability of a period, from the model's hydraulic natural
    frequency. updated() is one sample of updated_log_bulk_modulus in beta_hat (Pa)."""

    def __init__(self, params: dict, Tc: float, beta_min: float, beta_max: float, omega_h_at_one_pascal: float):
        self.gain = params["beta_adaptation"]
        self._dp_scale = params["dp_excitation"]
        self._memory_decay = math.exp(-Tc / params["beta_memory"])
        self._log_beta_bounds = (math.log(beta_min), math.log(beta_max))
        # (omega_h Tc)^2 per Pa of the estimate (omega_h_at_one_pascal in rad/s, omega_h grows as
        # sqrt(beta)): where the oil column swings within a period (omega_h Tc > 1) the pressure
        # change over it is set by the swing more than by beta_e, and the period counts for
        # 1 / (omega_h Tc)^2 of its excitation (docs/controller.md section 7.2).
        self._swing_per_beta = (omega_h_at_one_pascal * Tc) ** 2

    def updated(self, beta: float, information: float, dp_measured: tuple, dp_predicted: tuple) -> tuple:
        """(beta_hat Pa, information Pa^2) after one sample from beta (Pa) and information (Pa^2),
        dp_measured and dp_predicted (Pa) as updated_log_bulk_modulus takes them."""
        reliability = 1.0 / max(1.0, self._swing_per_beta * beta)
        log_beta, information = updated_log_bulk_modulus(math.log(beta), information, dp_measured, dp_predicted,
                                                         self.gain, reliability, self._dp_scale, self._memory_decay,
                                                         *self._log_beta_bounds)
        return math.exp(log_beta), information
