"""Tracking and effort metrics of one run (the keys of metrics.json; definitions in docs/orchestrator.md)."""
import math

import numpy as np

SETTLING_BAND_DEG = 0.02  # the paper's claimed error band
METRIC_KEYS = ("max_abs_error_deg", "max_abs_error_after_settle_deg", "settle_time_s", "rms_error_deg", "iae_deg_s",
               "ise_deg2_s", "itae_deg_s2", "overshoot_deg", "settling_time_s", "control_effort",
               "current_total_variation_per_s", "max_abs_current", "min_pressure_pa", "max_pressure_pa")


def _trapezoid(y, t):
    return float(np.trapezoid(y, t)) if len(t) > 1 else 0.0


def compute_metrics(result, settle_time: float = 0.5, theta="plant.theta", theta_ref="trajectory.theta_ref",
                    current="controller.i_valve", pressures=("plant.p1", "plant.p2")) -> dict:
    """Metrics of a structured result array; angles in degrees, current in mA, pressures in Pa.

    NaN values (a failed run) propagate honestly into the metrics they touch.
    """
    t = np.asarray(result["time"], dtype=float)
    e = np.degrees(np.asarray(result[theta]) - np.asarray(result[theta_ref]))
    i = np.asarray(result[current], dtype=float)
    duration = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    after = t >= t[0] + settle_time
    abs_e = np.abs(e)
    outside = np.nonzero(abs_e > SETTLING_BAND_DEG)[0]
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] == len(t) - 1:
        settling = None  # never settles within the run
    else:
        settling = float(t[outside[-1] + 1] - t[0])
    # Overshoot: the largest excursion past the reference in the direction the arm first has to move.
    direction = np.sign(result[theta_ref][0] - result[theta][0]) or 1.0
    overshoot = max(0.0, float(np.max(direction * e))) if len(e) else 0.0
    p = np.concatenate([np.asarray(result[name], dtype=float) for name in pressures])
    return {
        "max_abs_error_deg": float(np.max(abs_e)),
        "max_abs_error_after_settle_deg": float(np.max(abs_e[after])) if after.any() else math.nan,
        "settle_time_s": float(settle_time),
        "rms_error_deg": float(np.sqrt(np.mean(e * e))),
        "iae_deg_s": _trapezoid(abs_e, t),
        "ise_deg2_s": _trapezoid(e * e, t),
        "itae_deg_s2": _trapezoid((t - t[0]) * abs_e, t),
        "overshoot_deg": overshoot,
        "settling_time_s": settling,
        "control_effort": _trapezoid(i * i, t),
        "current_total_variation_per_s": float(np.sum(np.abs(np.diff(i)))) / duration if duration > 0 else 0.0,
        "max_abs_current": float(np.max(np.abs(i))),
        "min_pressure_pa": float(np.min(p)),
        "max_pressure_pa": float(np.max(p)),
    }
