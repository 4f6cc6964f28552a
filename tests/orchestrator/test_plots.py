"""The run figures (orchestrator/core/plots.py): the tracking error has a second panel from the
settle time on, scaled to the error that remains there, with the paper's band drawn."""
import matplotlib.image
import numpy as np
import pytest

from orchestrator.core.metrics import SETTLING_BAND_DEG
from orchestrator.core.plots import after_settle_scale_deg, plot_runs


def _result(t, error_deg):
    out = np.zeros(len(t), dtype=[(n, float) for n in ("time", "plant.theta", "trajectory.theta_ref", "plant.p1",
                                                           "plant.p2", "controller.i_valve")])
    out["time"] = t
    out["trajectory.theta_ref"] = 0.4
    out["plant.theta"] = 0.4 + np.radians(error_deg)
    return out


def test_after_settle_scale_follows_the_remaining_error():
    t = np.linspace(0.0, 2.0, 401)
    start = np.where(t < 0.5, -7.5, 0.0)  # a large initial error, gone by the settle time
    small = _result(t, start + 0.004 * np.sin(5 * t))
    large = _result(t, start + 0.3 * np.sin(5 * t))
    assert after_settle_scale_deg({"a": small}, 0.5) == pytest.approx(1.15 * np.abs(0.004 * np.sin(5 * t[t >= 0.5])).max())
    assert after_settle_scale_deg({"a": _result(t, start)}, 0.5) == pytest.approx(1.15 * SETTLING_BAND_DEG)  # nothing remains
    assert after_settle_scale_deg({"a": small, "b": large}, 0.5) == pytest.approx(1.15 * np.abs(0.3 * np.sin(5 * t[t >= 0.5])).max())
    assert after_settle_scale_deg({"a": small}, 3.0) is None  # the run ends before the settle time


def test_tracking_error_figure_gets_the_after_settle_panel(tmp_path):
    t = np.linspace(0.0, 2.0, 401)
    run = {"r": _result(t, np.where(t < 0.5, -7.5, 0.01))}
    (tmp_path / "one").mkdir()
    (tmp_path / "two").mkdir()
    plot_runs(run, tmp_path / "one")
    plot_runs(run, tmp_path / "two", settle_time_s=0.5)
    one = matplotlib.image.imread(tmp_path / "one" / "tracking_error.png")
    two = matplotlib.image.imread(tmp_path / "two" / "tracking_error.png")
    assert two.shape[0] > 1.5 * one.shape[0]  # a second panel below the whole-run one
    same = matplotlib.image.imread(tmp_path / "two" / "tracking.png")
    assert same.shape == matplotlib.image.imread(tmp_path / "one" / "tracking.png").shape
