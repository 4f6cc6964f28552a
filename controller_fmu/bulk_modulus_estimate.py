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
"""
import math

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
