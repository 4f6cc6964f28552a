"""Tracking and effort metrics of one run (the keys of metrics.json; definitions in docs/orchestrator.md)."""
import math

import numpy as np

SETTLING_BAND_DEG = 0.02  # the paper's claimed error band
METRIC_KEYS = ("max_abs_error_deg", "max_abs_error_after_settle_deg", "settle_time_s", "rms_error_deg", "iae_deg_s",
               "ise_deg2_s", "itae_deg_s2", "overshoot_deg", "settling_time_s", "control_effort",
               "current_total_variation_per_s", "max_abs_current", "min_pressure_pa", "max_pressure_pa",
               "cavitation_time_s", "relief_time_s")
# The plant's physical limits, each with the metric of the time spent at it: a run with a positive
# time there broke that constraint (compare's table flags it and never marks it best).
CONSTRAINT_METRICS = {"cavitation": "cavitation_time_s", "relief": "relief_time_s"}


def _trapezoid(y, t):
    return float(np.trapezoid(y, t)) if len(t) > 1 else 0.0


def time_at_or_below(t, signals, floor: float) -> float:
    """Seconds during which any of `signals` (arrays over the sample times t, s) is at or below
    `floor`: the sum of the intervals t[k] - t[k-1] whose end sample k has one there (as the plant
    counts its cavitation_time, per communication step). NaN in a signal gives NaN."""
    x = np.asarray(signals, dtype=float).reshape(len(signals), -1)
    return _time_where(t, x, np.any(x <= floor, axis=0))


def time_at_or_above(t, signals, ceiling: float) -> float:
    """Seconds during which any of `signals` is at or above `ceiling`, counted as time_at_or_below."""
    x = np.asarray(signals, dtype=float).reshape(len(signals), -1)
    return _time_where(t, x, np.any(x >= ceiling, axis=0))


def _time_where(t, signals, at_limit) -> float:
    if np.isnan(signals).any():
        return math.nan
    t = np.asarray(t, dtype=float)
    # math.fsum: exactly rounded, so a sum built chunk by chunk (running_metrics.py) is the same.
    return math.fsum(np.diff(t)[at_limit[1:]].tolist()) if len(t) > 1 else 0.0


def pressure_limits(plant_parameters: dict) -> dict:
    """compute_metrics's limits from a run's plant parameters (SimulationRun.parameters['plant']:
    the scenario's values over the FMU's start values): {'p_vapor_pa', 'p_relief_pa'}, None for
    a limit the plant does not declare. The relief setting is the parameter p_relief of a plant
    that declares one, else Pr + relief_ratio (Ps - Pr) of a plant that declares its setting as
    a ratio over tank (ours: docs/model.md, "Pressure relief")."""
    p_relief = plant_parameters.get("p_relief")
    if p_relief is None and all(name in plant_parameters for name in ("relief_ratio", "Ps", "Pr")):
        Pr = plant_parameters["Pr"]
        p_relief = Pr + plant_parameters["relief_ratio"] * (plant_parameters["Ps"] - Pr)
    return {"p_vapor_pa": plant_parameters.get("p_vapor"), "p_relief_pa": p_relief}


def constraint_breaches(metrics: dict) -> list:
    """The names of CONSTRAINT_METRICS that a run's metrics show broken (time at the limit > 0,
    or NaN: a failed run cannot show it kept them), in that order; [] for a run within them or
    whose limits are unknown (None)."""
    return [name for name, key in CONSTRAINT_METRICS.items()
            if metrics.get(key) is not None and not metrics[key] <= 0.0]


def compute_metrics(result, settle_time: float = 0.5, theta="plant.theta", theta_ref="trajectory.theta_ref",
                    current="controller.i_valve", pressures=("plant.p1", "plant.p2"),
                    p_vapor_pa=None, p_relief_pa=None) -> dict:
    """Metrics of a structured result array; angles in degrees, current in mA, pressures in Pa.

    p_vapor_pa, p_relief_pa: the run's cavitation floor and relief setting (gauge Pa; see
    pressure_limits), for the time spent at each (cavitation_time_s: some chamber at or below the
    floor; relief_time_s: at or above the setting); None leaves that time None (unknown).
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
    chambers = [np.asarray(result[name], dtype=float) for name in pressures]
    p = np.concatenate(chambers)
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
        "cavitation_time_s": None if p_vapor_pa is None else time_at_or_below(t, chambers, p_vapor_pa),
        "relief_time_s": None if p_relief_pa is None else time_at_or_above(t, chambers, p_relief_pa),
    }
