"""Every metric of metrics.json on synthetic signals whose answers are known by hand (issue 14).

Definitions: docs/orchestrator.md, "Metrics". Integrals are trapezoidal sums over the recorded
points, so where the trapezoid is not exact the expected value is the trapezoid's own closed
form, written out below (e.g. the sum of sin(k pi / n) for k < n is cot(pi / 2n)).
"""
import math

import numpy as np
import pytest

from orchestrator.core.metrics import (CONSTRAINT_METRICS, METRIC_KEYS, SETTLING_BAND_DEG, compute_metrics,
                                      constraint_breaches, pressure_limits, time_at_or_above, time_at_or_below)

COLUMNS = ("time", "plant.theta", "trajectory.theta_ref", "controller.i_valve", "plant.p1", "plant.p2")


def record(t, error_deg, ref_deg=30.0, current=0.0, p1=1e6, p2=2e6):
    """A result array with theta = theta_ref + error (both given in degrees)."""
    t = np.asarray(t, dtype=float)
    r = np.zeros(len(t), dtype=[(name, float) for name in COLUMNS])
    r["time"] = t
    r["trajectory.theta_ref"] = np.radians(ref_deg)
    r["plant.theta"] = np.radians(ref_deg + np.asarray(error_deg, dtype=float))
    r["controller.i_valve"] = current
    r["plant.p1"], r["plant.p2"] = p1, p2
    return r


def test_the_sixteen_keys():
    m = compute_metrics(record([0.0, 1.0], [0.0, 0.0]))
    assert tuple(m) == METRIC_KEYS and len(METRIC_KEYS) == 16
    assert CONSTRAINT_METRICS == {"cavitation": "cavitation_time_s", "relief": "relief_time_s"}
    # Without the plant's limits the time at them is unknown, not zero.
    assert m["cavitation_time_s"] is None and m["relief_time_s"] is None
    assert SETTLING_BAND_DEG == 0.02  # the paper's claimed band


# ---------------------------------------------------------------- a sine error

A = 0.5  # deg; the square of A differs from A, so a missing square root shows


def test_sine_error():
    """e = A sin(2 pi 5 t) over 1 s sampled at 1 kHz (1001 points, five whole periods)."""
    t = np.linspace(0.0, 1.0, 1001)
    m = compute_metrics(record(t, A * np.sin(2 * np.pi * 5 * t)), settle_time=0.5)
    # 1000 equally spaced points over whole periods: sum sin^2 = 500; the 1001st is sin(10 pi) = 0.
    assert m["rms_error_deg"] == pytest.approx(A * math.sqrt(500 / 1001), rel=1e-12)
    assert m["max_abs_error_deg"] == pytest.approx(A, rel=1e-12)           # at t = 0.05 s
    assert m["max_abs_error_after_settle_deg"] == pytest.approx(A, rel=1e-12)
    # Trapezoid of sin^2 over whole periods is exact: A^2 / 2 * 1 s.
    assert m["ise_deg2_s"] == pytest.approx(A * A / 2, rel=1e-12)
    # Trapezoid of |sin| over each of the ten half periods (n = 100 intervals of h = 1 ms):
    # h * sum_{k<100} sin(k pi / 100) = h cot(pi / 200); the integral itself is A * 2 / pi.
    assert m["iae_deg_s"] == pytest.approx(10 * 1e-3 * A / math.tan(math.pi / 200), rel=1e-12)
    assert m["iae_deg_s"] == pytest.approx(A * 2 / math.pi, rel=1e-4)
    # theta starts on theta_ref: "the direction the arm first has to move" defaults to upwards.
    assert m["overshoot_deg"] == pytest.approx(A, rel=1e-12)
    # |e| <= 0.02 deg only from t = 0.999 s on: A sin(10 pi * 0.001) = 0.0157, at 0.998 s 0.0314.
    assert A * math.sin(10 * math.pi * 0.001) <= 0.02 < A * math.sin(10 * math.pi * 0.002)
    assert m["settling_time_s"] == pytest.approx(0.999, rel=1e-12)
    assert m["settle_time_s"] == 0.5


def test_rms_of_a_sine_is_amplitude_over_root_two():
    """Whole periods without the repeated end point: the textbook A / sqrt(2)."""
    t = np.arange(1000) / 1000.0
    m = compute_metrics(record(t, A * np.sin(2 * np.pi * 5 * t)))
    assert m["rms_error_deg"] == pytest.approx(A / math.sqrt(2.0), rel=1e-12)


# ---------------------------------------------------------------- a ramp

def test_ramp_with_a_constant_lag():
    """theta follows a ramp 0.05 deg behind, from t = 2 s to 4 s: every error metric is a
    constant's; overshoot is zero (the arm never passes the reference); it never settles."""
    c, t = 0.05, np.linspace(2.0, 4.0, 401)
    ref = 10.0 + 5.0 * (t - 2.0)
    m = compute_metrics(record(t, -c * np.ones_like(t), ref_deg=ref), settle_time=0.5)
    assert m["max_abs_error_deg"] == pytest.approx(c, rel=1e-9)
    assert m["rms_error_deg"] == pytest.approx(c, rel=1e-9)
    assert m["iae_deg_s"] == pytest.approx(c * 2.0, rel=1e-9)
    assert m["ise_deg2_s"] == pytest.approx(c * c * 2.0, rel=1e-9)
    assert m["itae_deg_s2"] == pytest.approx(c * 2.0 ** 2 / 2, rel=1e-9)   # time from the start
    assert m["overshoot_deg"] == 0.0
    assert m["settling_time_s"] is None


def test_ramp_error_growing_linearly():
    """e = k (t - t0), t0 = 2 s, 1 s, h = 10 ms: the trapezoid of t^2 is D^3/3 + D h^2/6."""
    k, D, h = 0.3, 1.0, 0.01
    t = 2.0 + np.arange(101) * h
    m = compute_metrics(record(t, k * (t - 2.0)), settle_time=0.5)
    assert m["max_abs_error_deg"] == pytest.approx(k, rel=1e-12)
    assert m["max_abs_error_after_settle_deg"] == pytest.approx(k, rel=1e-12)
    assert m["iae_deg_s"] == pytest.approx(k * D * D / 2, rel=1e-12)
    assert m["ise_deg2_s"] == pytest.approx(k * k * (D ** 3 / 3 + D * h * h / 6), rel=1e-12)
    assert m["itae_deg_s2"] == pytest.approx(k * (D ** 3 / 3 + D * h * h / 6), rel=1e-12)
    # mean of (k h j)^2 for j = 0..100: k^2 h^2 * 100 * 101 * 201 / 6 / 101
    assert m["rms_error_deg"] == pytest.approx(k * h * math.sqrt(100 * 201 / 6), rel=1e-12)


# ---------------------------------------------------------------- a step with a known overshoot

SIGMA, OMEGA_D = 2.0, 2.0 * math.pi  # 1/s, rad/s: the first peak is at pi / omega_d = 0.5 s


def second_order_error(t, size):
    """Error of the textbook under-damped step response from 30 - size to 30 deg."""
    return -size * np.exp(-SIGMA * t) * (np.cos(OMEGA_D * t) + SIGMA / OMEGA_D * np.sin(OMEGA_D * t))


@pytest.mark.parametrize("size", [15.0, -15.0], ids=["up", "down"])
def test_step_overshoot(size):
    """Peak overshoot of the second-order step: |size| exp(-sigma pi / omega_d) = 15 / e deg,
    past the reference in the direction of the step (up from 15 deg, or down from 45 deg)."""
    t = np.arange(4001) / 1000.0
    m = compute_metrics(record(t, second_order_error(t, size)), settle_time=0.5)
    assert m["overshoot_deg"] == pytest.approx(15.0 * math.exp(-SIGMA * math.pi / OMEGA_D), rel=1e-12)  # 5.52 deg
    assert m["max_abs_error_deg"] == pytest.approx(15.0, rel=1e-12)
    # The first peak is at 0.5 s, the first point of the window after the settle time.
    assert m["max_abs_error_after_settle_deg"] == pytest.approx(15.0 * math.exp(-1.0), rel=1e-12)


def test_no_overshoot_when_approaching_from_one_side():
    t = np.arange(1001) / 1000.0
    m = compute_metrics(record(t, -15.0 * np.exp(-5.0 * t)))
    assert m["overshoot_deg"] == 0.0
    m = compute_metrics(record(t, 15.0 * np.exp(-5.0 * t)))  # from above, staying above
    assert m["overshoot_deg"] == 0.0


# ---------------------------------------------------------------- settling time

def test_settling_time_of_an_exponential():
    """|e| = exp(-t / 0.1) deg falls to 0.02 deg at 0.1 ln 50 = 0.3912 s; the first sample at
    or after that on a 1 ms grid is 0.392 s, counted from the start of the run (here 3 s)."""
    t = 3.0 + np.arange(2001) / 1000.0
    m = compute_metrics(record(t, np.exp(-(t - 3.0) / 0.1)), settle_time=0.5)
    assert m["settling_time_s"] == pytest.approx(math.ceil(1000 * 0.1 * math.log(50.0)) / 1000, rel=1e-9)
    assert m["max_abs_error_after_settle_deg"] == pytest.approx(math.exp(-5.0), rel=1e-9)


def test_settling_edge_cases():
    t = np.linspace(0.0, 1.0, 11)
    assert compute_metrics(record(t, 0.01 * np.ones(11)))["settling_time_s"] == 0.0      # always in
    assert compute_metrics(record(t, 0.03 * np.ones(11)))["settling_time_s"] is None     # never in
    late = np.where(t < 1.0, 0.0, 0.5)                                                  # leaves at the end
    assert compute_metrics(record(t, late))["settling_time_s"] is None
    early = np.where(t < 0.35, 1.0, 0.0)                                                # in from 0.4 s
    assert compute_metrics(record(t, early))["settling_time_s"] == pytest.approx(0.4, rel=1e-12)


# ---------------------------------------------------------------- current and pressures

def test_current_metrics_on_a_sine():
    """i = 3 sin(2 pi 2 t) mA over 1 s: the samples include every peak (t = 0.125 + k/4 s), so
    the total variation is 4 amplitudes per period: 4 * 3 * 2 = 24 mA over 1 s; the effort
    is A^2 / 2 * 1 s (trapezoid exact over whole periods)."""
    t = np.linspace(0.0, 1.0, 1001)
    m = compute_metrics(record(t, np.zeros_like(t), current=3.0 * np.sin(2 * np.pi * 2 * t)))
    assert m["current_total_variation_per_s"] == pytest.approx(24.0, rel=1e-12)
    assert m["control_effort"] == pytest.approx(4.5, rel=1e-12)
    assert m["max_abs_current"] == pytest.approx(3.0, rel=1e-12)


def test_current_total_variation_of_a_square_wave():
    """+-2 mA switching every 0.1 s for 2 s (from t = 1 s; the last switch is at the last
    sample, t = 3 s): 20 jumps of 4 mA over 2 s."""
    t = 1.0 + np.arange(2001) / 1000.0
    i = np.where(np.floor((t - 1.0) * 10.0 + 1e-9) % 2 == 0, 2.0, -2.0)
    m = compute_metrics(record(t, np.zeros_like(t), current=i))
    assert m["current_total_variation_per_s"] == pytest.approx(20 * 4.0 / 2.0, rel=1e-12)
    assert m["control_effort"] == pytest.approx(4.0 * 2.0, rel=1e-12)


def test_max_abs_current_takes_the_larger_side():
    m = compute_metrics(record([0.0, 1.0, 2.0], [0.0, 0.0, 0.0], current=np.array([2.0, -5.0, 1.0])))
    assert m["max_abs_current"] == 5.0


def test_pressure_extremes_over_both_chambers():
    t = np.linspace(0.0, 1.0, 11)
    p1 = np.linspace(1e6, 2e7, 11)
    p2 = np.full(11, 5e5)
    p2[4] = 3e7
    m = compute_metrics(record(t, np.zeros(11), p1=p1, p2=p2))
    assert m["min_pressure_pa"] == 5e5 and m["max_pressure_pa"] == 3e7
    m = compute_metrics(record(t, np.zeros(11), p1=p2, p2=p1))
    assert m["min_pressure_pa"] == 5e5 and m["max_pressure_pa"] == 3e7


# ---------------------------------------------------------------- degenerate runs

def test_a_single_sample():
    m = compute_metrics(record([0.0], [0.5], current=2.0), settle_time=0.5)
    assert m["iae_deg_s"] == 0.0 and m["control_effort"] == 0.0 and m["current_total_variation_per_s"] == 0.0
    assert math.isnan(m["max_abs_error_after_settle_deg"])
    assert m["max_abs_error_deg"] == pytest.approx(0.5, rel=1e-12)


def test_nan_propagates_into_the_metrics_it_touches():
    t = np.linspace(0.0, 1.0, 11)
    e = np.zeros(11)
    e[5] = np.nan
    m = compute_metrics(record(t, e, current=1.0))
    for key in ("max_abs_error_deg", "rms_error_deg", "iae_deg_s", "ise_deg2_s", "itae_deg_s2"):
        assert math.isnan(m[key]), key
    assert m["control_effort"] == pytest.approx(1.0, rel=1e-12)


def test_two_samples():
    """The shortest run with an interval: one trapezoid, one current step over 0.2 s."""
    m = compute_metrics(record([1.0, 1.2], [0.1, 0.3], current=np.array([1.0, 4.0])), settle_time=0.1)
    assert m["iae_deg_s"] == pytest.approx(0.2 * (0.1 + 0.3) / 2, rel=1e-12)
    assert m["control_effort"] == pytest.approx(0.2 * (1.0 + 16.0) / 2, rel=1e-12)
    assert m["current_total_variation_per_s"] == pytest.approx(3.0 / 0.2, rel=1e-12)
    assert m["max_abs_error_after_settle_deg"] == pytest.approx(0.3, rel=1e-12)


def test_default_settle_time_is_half_a_second():
    t = np.linspace(0.0, 1.0, 11)
    m = compute_metrics(record(t, np.where(t < 0.45, 1.0, 0.25 * t)))
    assert m["settle_time_s"] == 0.5
    assert m["max_abs_error_after_settle_deg"] == pytest.approx(0.25, rel=1e-12)   # at t = 1 s


def test_an_error_on_the_band_edge_counts_as_settled():
    """|e| <= 0.02 deg is inside the band: e = 0.02 deg exactly (0 deg reference, so that the
    degree-radian round trip is exact) settles at once; just above it never does."""
    t = np.linspace(0.0, 1.0, 11)
    assert compute_metrics(record(t, np.full(11, 0.02), ref_deg=0.0))["settling_time_s"] == 0.0
    assert compute_metrics(record(t, np.full(11, 0.0200001), ref_deg=0.0))["settling_time_s"] is None


# ---------------------------------------------------------------- time at the plant's limits

def test_time_at_the_vapour_floor_counts_the_intervals_ending_there():
    """10 ms samples; p1 at the floor -1e5 Pa at samples 3, 4 (t = 30, 40 ms), p2 at sample 7 and
    below it at sample 8: the intervals ending at 3, 4, 7, 8 count, 4 x 10 ms = 0.04 s. A sample
    just above the floor (-0.99e5 Pa) does not count, and neither does sample 0 (no interval
    ends there)."""
    t = np.arange(11) * 0.01
    p1 = np.full(11, 50e5)
    p2 = np.full(11, 80e5)
    p1[0] = -1e5
    p1[[3, 4]] = -1e5
    p1[5] = -0.99e5
    p2[7], p2[8] = -1e5, -1.5e5
    assert time_at_or_below(t, [p1, p2], -1e5) == pytest.approx(0.04, rel=1e-12)
    m = compute_metrics(record(t, np.zeros(11), p1=p1, p2=p2), p_vapor_pa=-1e5, p_relief_pa=346.5e5)
    assert m["cavitation_time_s"] == pytest.approx(0.04, rel=1e-12)
    assert m["relief_time_s"] == 0.0
    assert m["min_pressure_pa"] == -1.5e5
    # Both chambers at the floor at the same sample count that interval once: p2 at 3 as well.
    p2[3] = -1e5
    assert time_at_or_below(t, [p1, p2], -1e5) == pytest.approx(0.04, rel=1e-12)


def test_time_at_relief_on_uneven_steps():
    """Samples at 0, 0.1, 0.15, 0.35, 0.4, 1.0 s; p2 = 346.5e5 Pa (exactly the setting: counts)
    at 0.15 s and 400e5 at 0.35 s, p1 = 350e5 at 1.0 s: 0.05 + 0.2 + 0.6 = 0.85 s."""
    t = np.array([0.0, 0.1, 0.15, 0.35, 0.4, 1.0])
    p1 = np.array([100e5, 100e5, 100e5, 100e5, 100e5, 350e5])
    p2 = np.array([300e5, 346.4e5, 346.5e5, 400e5, 346.49e5, 300e5])
    m = compute_metrics(record(t, np.zeros(6), p1=p1, p2=p2), p_vapor_pa=-1e5, p_relief_pa=346.5e5)
    assert m["relief_time_s"] == pytest.approx(0.85, rel=1e-12)
    assert m["cavitation_time_s"] == 0.0
    assert m["max_pressure_pa"] == 400e5
    assert time_at_or_above(t, [p1], 346.5e5) == pytest.approx(0.6, rel=1e-12)
    assert time_at_or_above(t, [p2], 400e5) == pytest.approx(0.2, rel=1e-12)


def test_time_at_a_limit_of_a_single_sample_and_of_nan():
    assert time_at_or_below([0.0], [[-1e5]], -1e5) == 0.0
    t = np.linspace(0.0, 1.0, 11)
    p1 = np.full(11, -1e5)
    p1[4] = np.nan
    m = compute_metrics(record(t, np.zeros(11), p1=p1), p_vapor_pa=-1e5, p_relief_pa=346.5e5)
    assert math.isnan(m["cavitation_time_s"]) and math.isnan(m["relief_time_s"])


def test_pressure_limits_come_from_the_plant_parameters():
    assert pressure_limits({"p_vapor": -0.5e5, "p_relief": 300e5, "M": 22.0}) == {"p_vapor_pa": -0.5e5, "p_relief_pa": 300e5}
    assert pressure_limits({"p_vapor": -1e5}) == {"p_vapor_pa": -1e5, "p_relief_pa": None}  # a plant without relief
    # ours: the setting as a ratio over tank, 10e5 + 1.2 (200e5 - 10e5) = 238e5 Pa
    assert pressure_limits({"p_vapor": -1e5, "relief_ratio": 1.2, "Ps": 200e5, "Pr": 10e5}) == {"p_vapor_pa": -1e5, "p_relief_pa": pytest.approx(238e5, rel=1e-15)}


@pytest.mark.parametrize("cavitation, relief, broken", [
    (0.0, 0.0, []), (0.005, 0.0, ["cavitation"]), (0.0, 0.025, ["relief"]), (0.065, 0.025, ["cavitation", "relief"]),
    (None, None, []), (math.nan, 0.0, ["cavitation"]),
])
def test_constraint_breaches(cavitation, relief, broken):
    """A positive time at a limit breaks it; NaN (a failed run) cannot show it was kept; None
    (no limit known) is not a breach."""
    assert constraint_breaches({"cavitation_time_s": cavitation, "relief_time_s": relief}) == broken
