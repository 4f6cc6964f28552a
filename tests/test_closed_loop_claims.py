"""What issues 3 and 10 ask to be shown, through the FMUs and the orchestrator: the paper's
scenarios (nominal plant, beta_e = 15e9 as printed, 5 ms period), the envelope of plant
payload, bulk modulus and friction with the controllers at their nominal model, and a torque
step. Shipped defaults throughout (predictive timing, docs/controller.md). A claim that does not
hold is an xfail(strict) with the measured numbers in docs/controller.md, listed with its floor
test in tests/known_losses.py, so that it is noticed the day it starts to hold. Bounds are the issue's; the measured values are in the docstrings."""
import numpy as np
import pytest
from known_losses import known_loss

from bench.tune_controllers import reference_current
from orchestrator.core.metrics import compute_metrics
from orchestrator.core.simulation import simulate

PAPER_BOUND_DEG = 0.02  # the paper's band, also the envelope bound of issue 10
NOMINAL_BOUND_DEG = 0.01  # issue 10: nominal plant, every master
SINE_LATE_BOUND_DEG = 0.006  # issue 10: sine after 2 s
CONTROLLERS = (("smc", "SlidingModeController.fmu"), ("pid", "PIDController.fmu"))


def _run(fmu_dir, scenarios_dir, scenario, label, algorithm=None, overrides=None):
    fmu = dict(CONTROLLERS)[label]
    run = simulate(scenarios_dir / f"{scenario}.toml", fmus={"controller": fmu_dir / fmu}, fmu_dir=fmu_dir,
                   algorithm=algorithm, overrides=overrides)
    assert run.complete, run.message
    return run.result, compute_metrics(run.result, 0.5)


@pytest.fixture(scope="module")
def runs(fmu_dir, scenarios_dir):
    return {(scenario, label): _run(fmu_dir, scenarios_dir, scenario, label)
            for scenario in ("sine", "step") for label, _ in CONTROLLERS}


def _error_after(result, t_from):
    keep = result["time"] > t_from
    return float(np.max(np.abs(result["plant.theta"] - result["trajectory.theta_ref"])[keep]) * 180.0 / np.pi)


@pytest.mark.parametrize("scenario", ["sine", "step"])
def test_smc_nominal_error_after_half_a_second(runs, scenario):
    """Measured: sine 0.0022 deg, step 0.0006 deg (settling 0.31 s and 0.37 s)."""
    _, m = runs[scenario, "smc"]
    assert m["max_abs_error_after_settle_deg"] <= NOMINAL_BOUND_DEG
    assert m["settling_time_s"] is not None and m["settling_time_s"] < 0.5


@pytest.mark.parametrize("scenario", ["sine", "step"])
def test_smc_nominal_jacobi_is_gauss_seidel(runs, fmu_dir, scenarios_dir, scenario):
    """The predictive timing makes the master's order irrelevant: jacobi gives the same numbers
    bit for bit (with the same_instant timing jacobi gave 3.88 deg on the step, 1.36 on the sine)."""
    result, _ = _run(fmu_dir, scenarios_dir, scenario, "smc", algorithm="jacobi")
    assert np.array_equal(result["plant.theta"], runs[scenario, "smc"][0]["plant.theta"])


def test_smc_sine_error_after_two_seconds(runs):
    """Measured 0.0013 deg."""
    assert _error_after(runs["sine", "smc"][0], 2.0) <= SINE_LATE_BOUND_DEG


def test_smc_current_unsaturated(runs):
    for key in (("sine", "smc"), ("step", "smc")):
        assert runs[key][1]["max_abs_current"] < 200.0


def _min_pressure(result, t_from):
    keep = result["time"] >= t_from
    return float(min(result["plant.p1"][keep].min(), result["plant.p2"][keep].min()))


@pytest.mark.parametrize("scenario", ["sine", "step"])
def test_no_cavitation_after_the_initial_transient(runs, scenario):
    """From 0.5 s on both chambers stay above 0 Pa gauge (the floor is -1e5 Pa); measured minimum
    28 bar (sine) and 87 bar (step)."""
    assert _min_pressure(runs[scenario, "smc"][0], 0.5) > 0.0


@pytest.mark.parametrize("scenario", ["sine", "step"])
def test_no_cavitation_from_the_paper_initial_state(runs, scenario):
    """With the pressure-limited start the lowest chamber pressure over the whole run is 16.4 bar
    (sine and step); without a start-up move (startup = none) both reach the -1 bar
    floor."""
    assert _min_pressure(runs[scenario, "smc"][0], 0.0) > 10e5


def _tv_per_s(result, t_from):
    keep = result["time"] >= t_from
    i = result["controller.i_valve"][keep]
    return float(np.sum(np.abs(np.diff(i)))) / float(result["time"][-1] - t_from)


def _reference_tv(t_from):
    t, i = reference_current(t_end=10.0, dt=1e-4)
    ts, js = t[::50], i[::50]
    keep = ts >= t_from
    return float(np.sum(np.abs(np.diff(js[keep])))) / (10.0 - t_from)


def test_sine_current_smooth_after_settle(runs):
    """From the settle time (0.5 s) on, the current varies no more than twice as much as the
    current the reference itself needs (measured 5.88 against 5.88 mA/s, 1.0x; a chattering law
    is at 100x)."""
    result, _ = runs["sine", "smc"]
    assert _tv_per_s(result, 0.5) <= 2.0 * _reference_tv(0.5)


def test_sine_current_smooth_including_initial_transient(runs):
    """Issue 10's claim, over the whole run: TV at most 2x the reference's (issue 10's quintic
    blend: 1.9x; issue 18's pressure-limited start with 50 ms ramps: 2.16x, a strict xfail; with
    the ramps from their rule and the flow lead of issue 26: 1.9x, 10.95 against 5.77 mA/s on the
    monolithic loop)."""
    result, _ = runs["sine", "smc"]
    assert _tv_per_s(result, 0.0) <= 2.0 * _reference_tv(1e-9)


def test_smc_current_variation_within_twice_the_pid(runs):
    """Issue 10: on the nominal sine the SMC's current TV is at most 2x the PID's (measured
    12.47 against 11.77 mA/s: 1.06x)."""
    assert runs["sine", "smc"][1]["current_total_variation_per_s"] <= 2.0 * runs["sine", "pid"][1]["current_total_variation_per_s"]


# Every tracking metric of `hydroarm compare` (docs/controller.md section 8). The squared errors
# (RMS, ISE) are set by the first 0.3 s: the SMC follows its pressure-limited start from the
# paper's initial state (section 7.3), the PID closes the error with a kick and then overshoots
# (6.1 deg on the step). Since the start's ramp comes from its rule (13 periods, section 7.3) and
# no longer from the 10 chosen on this very ISE, the step's RMS and ISE are known losses (below);
# every other metric, and all of the sine's, the SMC wins.
TRACKING_METRICS = ("max_abs_error_after_settle_deg", "iae_deg_s", "rms_error_deg", "ise_deg2_s", "itae_deg_s2", "overshoot_deg")
STEP_SQUARED = ("rms_error_deg", "ise_deg2_s")


@pytest.mark.parametrize("metric, scenario", [(m, s) for m in TRACKING_METRICS for s in ("sine", "step")
                                              if not (s == "step" and m in STEP_SQUARED)],
                         ids=lambda v: v)
def test_smc_beats_pid_on_tracking(runs, metric, scenario):
    """Measured (SMC vs PID, both at their defaults: gains from their rules; monolithic loop, which
    the FMUs match), sine / step: max error after 0.5 s 0.0022 vs 0.626 deg / 0.0002 vs 1.404; IAE
    0.783 vs 3.218 deg.s / 1.768 vs 2.913; RMS 0.652 vs 0.725 deg (sine); ISE 4.11 vs 5.12 deg2.s
    (sine); ITAE 0.062 vs 10.38 deg.s2 / 0.130 vs 0.823; overshoot 0.0022 vs 2.70 deg / 0.0016 vs 6.14."""
    assert runs[scenario, "smc"][1][metric] < runs[scenario, "pid"][1][metric]


@known_loss("tests/test_closed_loop_claims.py::test_smc_beats_pid_on_step_rms")
def test_smc_beats_pid_on_step_rms(runs):
    """Measured: 1.976 against the PID's 1.949 deg (1.4 % more): docs/controller.md section 8."""
    assert runs["step", "smc"][1]["rms_error_deg"] < runs["step", "pid"][1]["rms_error_deg"]


@known_loss("tests/test_closed_loop_claims.py::test_smc_beats_pid_on_step_ise")
def test_smc_beats_pid_on_step_ise(runs):
    """Measured: 18.98 against the PID's 18.45 deg2.s (2.9 % more): docs/controller.md section 8."""
    assert runs["step", "smc"][1]["ise_deg2_s"] < runs["step", "pid"][1]["ise_deg2_s"]


STEP_RMS_FLOOR, STEP_ISE_FLOOR = 1.05, 1.10  # the bounds the two losses above must stay within (measured 1.014x, 1.029x)


def test_smc_step_squared_errors_stay_within_their_floor(runs):
    """The two known losses above have a floor: on the step the SMC's RMS is at most 1.05x and its
    ISE at most 1.10x the PID's (measured 1.014x and 1.029x; the ramp of 10 periods chosen on them
    won by 2 % and 4 %; a start that cavitates or a slow one is at 1.2x and more)."""
    smc, pid = runs["step", "smc"][1], runs["step", "pid"][1]
    assert smc["rms_error_deg"] <= STEP_RMS_FLOOR * pid["rms_error_deg"]
    assert smc["ise_deg2_s"] <= STEP_ISE_FLOOR * pid["ise_deg2_s"]


@pytest.mark.parametrize("scenario", ["sine", "step"])
def test_smc_settles_before_pid(runs, scenario):
    """Measured: SMC 0.31 s (sine), 0.37 s (step) into +-0.02 deg; PID never (sine), 1.85 s (step)."""
    smc, pid = runs[scenario, "smc"][1]["settling_time_s"], runs[scenario, "pid"][1]["settling_time_s"]
    assert smc is not None and (pid is None or smc < pid)


# --- the envelope of issue 10: plant M x beta_e (3 x 3) and b1 x3, controllers nominal ----------
# Measured max error after 0.5 s (deg), SMC / PID: docs/controller.md section 9. Every point
# holds: SMC at most 0.0034 deg (M 11 kg / 30e9 sine), better than the PID everywhere. Until the
# acceleration model and the start-up blend (section 7) seven cases were strict xfails, among
# them the M 11 kg / 30e9 corner at 0.56 deg (sine) and 0.081 deg (step).

GRID = {f"M{M:g}-beta{beta:.2g}": {"M": M, "beta_e": beta} for M in (11.0, 22.0, 33.0) for beta in (7.5e9, 15e9, 30e9)}
GRID["b1x3"] = {"b1": 6.0}
FAST_POINTS = ("M11-beta3e+10", "M33-beta3e+10", "M33-beta7.5e+09", "b1x3")  # corners, run by default


def _grid_cases(fast):
    cases = []
    for name, plant in GRID.items():
        if (name in FAST_POINTS) != fast:
            continue
        for scenario in ("sine", "step"):
            cases.append(pytest.param(plant, scenario, id=f"{name}-{scenario}"))
    return cases


def _check_grid_point(fmu_dir, scenarios_dir, plant, scenario):
    errors = {label: _run(fmu_dir, scenarios_dir, scenario, label, overrides={"plant": plant})[1]["max_abs_error_after_settle_deg"]
              for label, _ in CONTROLLERS}
    assert errors["smc"] <= PAPER_BOUND_DEG and errors["smc"] < errors["pid"], errors


@pytest.mark.parametrize("plant, scenario", _grid_cases(fast=True))
def test_envelope_corners(fmu_dir, scenarios_dir, plant, scenario):
    _check_grid_point(fmu_dir, scenarios_dir, plant, scenario)


@pytest.mark.slow
@pytest.mark.parametrize("plant, scenario", _grid_cases(fast=False))
def test_envelope(fmu_dir, scenarios_dir, plant, scenario):
    _check_grid_point(fmu_dir, scenarios_dir, plant, scenario)


def test_torque_step_recovered_within_half_a_second(fmu_dir, scenarios_dir):
    """scenarios/sine_disturbance.toml (200 N.m at 5 s): back within 0.02 deg from 5.5 s on
    (measured 0.0013 deg; peak 0.0071 deg just after the step); the paper's law stayed at 0.187 deg."""
    result, _ = _run(fmu_dir, scenarios_dir, "sine_disturbance", "smc")
    assert _error_after(result, 5.5) <= PAPER_BOUND_DEG
