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
# The PID's rule told the scenarios' oil (beta_e 15e9, gains fixed) instead of scheduling its gains
# on its own bulk-modulus estimate from the soft end (1e9), its default (docs/controller.md 7.4 and 8).
PID_TOLD_THE_OIL = {"controller": {"beta_e": 15e9, "beta_adaptation": 0.0}}


def _run(fmu_dir, scenarios_dir, scenario, label, algorithm=None, overrides=None):
    fmu = dict(CONTROLLERS, pid_told="PIDController.fmu")[label]
    run = simulate(scenarios_dir / f"{scenario}.toml", fmus={"controller": fmu_dir / fmu}, fmu_dir=fmu_dir,
                   algorithm=algorithm, overrides=overrides)
    assert run.complete, run.message
    return run.result, compute_metrics(run.result, 0.5)


@pytest.fixture(scope="module")
def runs(fmu_dir, scenarios_dir):
    found = {(scenario, label): _run(fmu_dir, scenarios_dir, scenario, label)
             for scenario in ("sine", "step") for label, _ in CONTROLLERS}
    found.update({(scenario, "pid_told"): _run(fmu_dir, scenarios_dir, scenario, "pid_told", overrides=PID_TOLD_THE_OIL)
                  for scenario in ("sine", "step")})
    return found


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
    10.95 against the PID at its defaults' 14.37 mA/s: 0.76x; with its gains fixed at 1e9, 9.76;
    issue 18's PID: 11.77)."""
    assert runs["sine", "smc"][1]["current_total_variation_per_s"] <= 2.0 * runs["sine", "pid"][1]["current_total_variation_per_s"]


# Every tracking metric of `hydroarm compare` (docs/controller.md section 8). The squared errors
# (RMS, ISE) are set by the first 0.3 s: the SMC follows its pressure-limited start from the
# paper's initial state (section 7.3, ramps from their rule). Against issue 18's PID, which closed
# the step's error with a kick and a 6.1 deg overshoot, the step's RMS and ISE were known losses;
# issue 26's PID with fixed gains for 1e9 lost every metric on both scenarios. Its gains scheduled
# on its bulk-modulus estimate (its default since), it is within 0.8 % of the PID told the oil on
# these metrics (through the FMUs, docs/controller.md section 8), and the SMC loses to it what it loses to that one (below), for the same reason.
TRACKING_METRICS = ("max_abs_error_after_settle_deg", "iae_deg_s", "rms_error_deg", "ise_deg2_s", "itae_deg_s2", "overshoot_deg")
# (scenario, metric): the SMC's metric at most this many times the PID's at its defaults, about a
# tenth above the ratio measured (the same to the third digit on the monolithic loop and through
# the FMUs, `hydroarm compare`, docs/controller.md section 8).
AT_ITS_DEFAULTS_FLOORS = {
    ("sine", "iae_deg_s"): 1.75,  # measured 1.589x
    ("sine", "rms_error_deg"): 1.40,  # measured 1.248x
    ("sine", "ise_deg2_s"): 1.75,  # measured 1.588x
    ("step", "iae_deg_s"): 1.55,  # measured 1.383x
    ("step", "rms_error_deg"): 1.35,  # measured 1.212x
    ("step", "ise_deg2_s"): 1.65,  # measured 1.490x
    ("step", "itae_deg_s2"): 1.75,  # measured 1.594x
}


@pytest.mark.parametrize("metric, scenario", [(m, s) for m in TRACKING_METRICS for s in ("sine", "step")
                                              if (s, m) not in AT_ITS_DEFAULTS_FLOORS], ids=lambda v: v)
def test_smc_beats_pid_on_tracking(runs, metric, scenario):
    """Measured (SMC vs PID, both at their defaults: gains from their rules, the PID's scheduled on
    its estimate; through the FMUs, `hydroarm compare`, docs/controller.md section 8), sine / step: max error after 0.5 s 0.0022 vs 0.0069 deg /
    0.0002 vs 0.0131; ITAE on the sine 0.062 vs 0.076 deg.s2; overshoot 0.0022 vs 0.124 deg /
    0.0016 vs 1.36."""
    assert runs[scenario, "smc"][1][metric] < runs[scenario, "pid"][1][metric]


def _beats_the_pid_at_its_defaults(runs, scenario, metric):
    assert runs[scenario, "smc"][1][metric] < runs[scenario, "pid"][1][metric]


@known_loss("tests/test_closed_loop_claims.py::test_smc_beats_the_pid_at_its_defaults_on_sine_iae")
def test_smc_beats_the_pid_at_its_defaults_on_sine_iae(runs):
    """Measured: 0.783 against the PID's 0.492 deg.s (1.589x)."""
    _beats_the_pid_at_its_defaults(runs, "sine", "iae_deg_s")


@known_loss("tests/test_closed_loop_claims.py::test_smc_beats_the_pid_at_its_defaults_on_sine_rms")
def test_smc_beats_the_pid_at_its_defaults_on_sine_rms(runs):
    """Measured: 0.652 against the PID's 0.522 deg (1.248x)."""
    _beats_the_pid_at_its_defaults(runs, "sine", "rms_error_deg")


@known_loss("tests/test_closed_loop_claims.py::test_smc_beats_the_pid_at_its_defaults_on_sine_ise")
def test_smc_beats_the_pid_at_its_defaults_on_sine_ise(runs):
    """Measured: 4.11 against the PID's 2.59 deg2.s (1.588x)."""
    _beats_the_pid_at_its_defaults(runs, "sine", "ise_deg2_s")


@known_loss("tests/test_closed_loop_claims.py::test_smc_beats_the_pid_at_its_defaults_on_step_iae")
def test_smc_beats_the_pid_at_its_defaults_on_step_iae(runs):
    """Measured: 1.768 against the PID's 1.278 deg.s (1.383x)."""
    _beats_the_pid_at_its_defaults(runs, "step", "iae_deg_s")


@known_loss("tests/test_closed_loop_claims.py::test_smc_beats_the_pid_at_its_defaults_on_step_rms")
def test_smc_beats_the_pid_at_its_defaults_on_step_rms(runs):
    """Measured: 1.976 against the PID's 1.630 deg (1.212x)."""
    _beats_the_pid_at_its_defaults(runs, "step", "rms_error_deg")


@known_loss("tests/test_closed_loop_claims.py::test_smc_beats_the_pid_at_its_defaults_on_step_ise")
def test_smc_beats_the_pid_at_its_defaults_on_step_ise(runs):
    """Measured: 18.98 against the PID's 12.74 deg2.s (1.490x)."""
    _beats_the_pid_at_its_defaults(runs, "step", "ise_deg2_s")


@known_loss("tests/test_closed_loop_claims.py::test_smc_beats_the_pid_at_its_defaults_on_step_itae")
def test_smc_beats_the_pid_at_its_defaults_on_step_itae(runs):
    """Measured: 0.130 against the PID's 0.081 deg.s2 (1.594x)."""
    _beats_the_pid_at_its_defaults(runs, "step", "itae_deg_s2")


def test_smc_against_the_pid_at_its_defaults_stays_within_its_floor(runs):
    """The floor of the known losses to the PID at its defaults: each lost metric at most
    AT_ITS_DEFAULTS_FLOORS times the PID's."""
    for (scenario, metric), floor in AT_ITS_DEFAULTS_FLOORS.items():
        smc, pid = runs[scenario, "smc"][1][metric], runs[scenario, "pid"][1][metric]
        assert smc <= floor * pid, (scenario, metric, smc, pid)


# Against the PID told the oil the SMC loses the integrated and squared errors, which the first
# 0.3 s set: both close the paper's initial error within the same metered deceleration, but the
# SMC's start changes its acceleration in half-cosine ramps (65 ms, from the start's rule) planned
# for 1.5 M at 80 % with 10 bar in reserve (docs/controller.md 7.3), where the PID's braking curve
# asks for the deceleration at once and its rate limit bounds the acceleration but not the jerk:
# it gets there sooner and spends pressure margin the SMC keeps (lowest chamber pressure on the
# step 9.3 bar, SMC 18.4). Each loss is a known loss (tests/known_losses.py) with the floor
# below, about a tenth above the ratio measured on the merge of issue 26's PID and start (the
# SMC's metric at most this many times the PID told the oil's); the metrics the SMC still wins
# are asserted by the parametrized test.
TOLD_THE_OIL_FLOORS = {
    ("sine", "iae_deg_s"): 1.75,  # measured 1.590x
    ("sine", "rms_error_deg"): 1.40,  # measured 1.252x
    ("sine", "ise_deg2_s"): 1.80,  # measured 1.598x
    ("step", "iae_deg_s"): 1.55,  # measured 1.382x
    ("step", "rms_error_deg"): 1.35,  # measured 1.213x
    ("step", "ise_deg2_s"): 1.65,  # measured 1.492x
    ("step", "itae_deg_s2"): 1.75,  # measured 1.581x
}
TOLD_THE_OIL_LOSSES = set(TOLD_THE_OIL_FLOORS)


@pytest.mark.parametrize("metric, scenario", [(m, s) for m in TRACKING_METRICS for s in ("sine", "step")
                                              if (s, m) not in TOLD_THE_OIL_LOSSES], ids=lambda v: v)
def test_smc_against_the_pid_told_the_oil(runs, metric, scenario):
    """Where the SMC wins against the better baseline (measured, SMC vs PID told the oil, sine /
    step): max error after 0.5 s 0.0022 vs 0.0069 deg / 0.0002 vs 0.0123; ITAE on the sine 0.062
    vs 0.077 deg.s2; overshoot 0.0022 vs 0.163 deg / 0.0016 vs 1.41."""
    assert runs[scenario, "smc"][1][metric] < runs[scenario, "pid_told"][1][metric]


def _beats_the_pid_told_the_oil(runs, scenario, metric):
    assert runs[scenario, "smc"][1][metric] < runs[scenario, "pid_told"][1][metric]


@known_loss("tests/test_closed_loop_claims.py::test_smc_beats_the_pid_told_the_oil_on_sine_iae")
def test_smc_beats_the_pid_told_the_oil_on_sine_iae(runs):
    """Measured: 0.783 against the PID told the oil's 0.492 deg.s (1.590x)."""
    _beats_the_pid_told_the_oil(runs, "sine", "iae_deg_s")


@known_loss("tests/test_closed_loop_claims.py::test_smc_beats_the_pid_told_the_oil_on_sine_rms")
def test_smc_beats_the_pid_told_the_oil_on_sine_rms(runs):
    """Measured: 0.652 against the PID told the oil's 0.521 deg (1.252x)."""
    _beats_the_pid_told_the_oil(runs, "sine", "rms_error_deg")


@known_loss("tests/test_closed_loop_claims.py::test_smc_beats_the_pid_told_the_oil_on_sine_ise")
def test_smc_beats_the_pid_told_the_oil_on_sine_ise(runs):
    """Measured: 4.11 against the PID told the oil's 2.57 deg2.s (1.598x)."""
    _beats_the_pid_told_the_oil(runs, "sine", "ise_deg2_s")


@known_loss("tests/test_closed_loop_claims.py::test_smc_beats_the_pid_told_the_oil_on_step_iae")
def test_smc_beats_the_pid_told_the_oil_on_step_iae(runs):
    """Measured: 1.768 against the PID told the oil's 1.280 deg.s (1.382x)."""
    _beats_the_pid_told_the_oil(runs, "step", "iae_deg_s")


@known_loss("tests/test_closed_loop_claims.py::test_smc_beats_the_pid_told_the_oil_on_step_rms")
def test_smc_beats_the_pid_told_the_oil_on_step_rms(runs):
    """Measured: 1.976 against the PID told the oil's 1.629 deg (1.213x)."""
    _beats_the_pid_told_the_oil(runs, "step", "rms_error_deg")


@known_loss("tests/test_closed_loop_claims.py::test_smc_beats_the_pid_told_the_oil_on_step_ise")
def test_smc_beats_the_pid_told_the_oil_on_step_ise(runs):
    """Measured: 18.98 against the PID told the oil's 12.72 deg2.s (1.492x)."""
    _beats_the_pid_told_the_oil(runs, "step", "ise_deg2_s")


@known_loss("tests/test_closed_loop_claims.py::test_smc_beats_the_pid_told_the_oil_on_step_itae")
def test_smc_beats_the_pid_told_the_oil_on_step_itae(runs):
    """Measured: 0.130 against the PID told the oil's 0.082 deg.s2 (1.581x)."""
    _beats_the_pid_told_the_oil(runs, "step", "itae_deg_s2")


def test_smc_against_the_pid_told_the_oil_stays_within_its_floor(runs):
    """The floor of the known losses to the PID told the oil: each lost metric at most
    TOLD_THE_OIL_FLOORS times the PID's."""
    for (scenario, metric), floor in TOLD_THE_OIL_FLOORS.items():
        smc, pid = runs[scenario, "smc"][1][metric], runs[scenario, "pid_told"][1][metric]
        assert smc <= floor * pid, (scenario, metric, smc, pid)


def _settles_before_the_pid(runs, scenario):
    smc, pid = runs[scenario, "smc"][1]["settling_time_s"], runs[scenario, "pid"][1]["settling_time_s"]
    assert smc is not None and (pid is None or smc < pid)


def test_smc_settles_before_pid_on_step(runs):
    """Measured: SMC 0.285 s into +-0.02 deg, the PID at its defaults 0.37 s (told the oil: 0.37 s)."""
    _settles_before_the_pid(runs, "step")


@known_loss("tests/test_closed_loop_claims.py::test_smc_settles_before_pid_on_sine")
def test_smc_settles_before_pid_on_sine(runs):
    """Measured: SMC 0.25 s into +-0.02 deg, the PID at its defaults 0.20 s (told the oil: 0.325 s)."""
    _settles_before_the_pid(runs, "sine")


def test_smc_settles_on_sine_within_its_floor(runs):
    """The known loss's floor: the SMC in the band by 0.3 s on the sine (measured 0.25 s) and within
    0.1 s of the PID at its defaults (measured 0.05 s)."""
    smc, pid = runs["sine", "smc"][1]["settling_time_s"], runs["sine", "pid"][1]["settling_time_s"]
    assert smc is not None and pid is not None and smc <= 0.3 and smc <= pid + 0.1


# --- the envelope of issue 10: plant M x beta_e (3 x 3) and b1 x3, controllers nominal ----------
# Measured max error after 0.5 s (deg), SMC / PID: docs/controller.md section 9. Every point
# holds: SMC at most 0.0042 deg (M 11 kg / 30e9 sine), better than the PID at its defaults
# everywhere, by 1.59x at the closest (M 33 kg / 30e9 sine: 0.0041 against 0.0065 deg). Until the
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
