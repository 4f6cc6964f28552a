"""What issue 3 asks to be shown, through the FMUs and the orchestrator: nominal plant,
beta_e = 15e9 as printed, 5 ms period. A claim that does not hold is an xfail(strict) with
the measured numbers in docs/controller.md, so that it is noticed the day it starts to hold."""
import numpy as np
import pytest

from bench.tune_controllers import reference_current
from orchestrator.core.metrics import compute_metrics
from orchestrator.core.simulation import simulate

BOUND_DEG = 0.02


@pytest.fixture(scope="module")
def runs(fmu_dir, scenarios_dir):
    out = {}
    for scenario in ("sine", "step"):
        for label, fmu in (("smc", "SlidingModeController.fmu"), ("pid", "PIDController.fmu")):
            run = simulate(scenarios_dir / f"{scenario}.toml", fmus={"controller": fmu_dir / fmu}, fmu_dir=fmu_dir)
            assert run.complete, run.message
            out[scenario, label] = (run.result, compute_metrics(run.result, 0.5))
    return out


@pytest.mark.parametrize("scenario", ["sine", "step"])
def test_smc_error_after_half_a_second_within_paper_bound(runs, scenario):
    _, m = runs[scenario, "smc"]
    assert m["max_abs_error_after_settle_deg"] <= BOUND_DEG
    assert m["settling_time_s"] is not None and m["settling_time_s"] < 0.5


def test_smc_current_unsaturated(runs):
    for key in (("sine", "smc"), ("step", "smc")):
        assert runs[key][1]["max_abs_current"] < 200.0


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
    current the reference itself needs (measured: 1.0x)."""
    result, _ = runs["sine", "smc"]
    assert _tv_per_s(result, 0.5) <= 2.0 * _reference_tv(0.5)


@pytest.mark.xfail(strict=True, reason="measured 2.4x: removing the initial 7.5 deg error in the first 0.5 s costs current variation (docs/controller.md)")
def test_sine_current_smooth_including_initial_transient(runs):
    result, _ = runs["sine", "smc"]
    assert _tv_per_s(result, 0.0) <= 2.0 * _reference_tv(1e-9)


@pytest.mark.parametrize("scenario", ["sine", "step"])
def test_smc_beats_pid_on_max_error(runs, scenario):
    assert runs[scenario, "smc"][1]["max_abs_error_after_settle_deg"] < runs[scenario, "pid"][1]["max_abs_error_after_settle_deg"]


def test_smc_beats_pid_on_iae_sine(runs):
    assert runs["sine", "smc"][1]["iae_deg_s"] < runs["sine", "pid"][1]["iae_deg_s"]


@pytest.mark.xfail(strict=True, reason="measured: PID step IAE 1.13 deg.s < SMC 1.54 deg.s (docs/controller.md)")
def test_smc_beats_pid_on_iae_step(runs):
    assert runs["step", "smc"][1]["iae_deg_s"] < runs["step", "pid"][1]["iae_deg_s"]
