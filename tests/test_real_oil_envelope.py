"""Issue 18 through the FMUs, with both controllers at their shipped defaults: real oil (and
stiffer), payload, friction and entrained air drawn from a seeded Latin hypercube
(bench/real_oil_envelope.py), the model told the plant's oil, and a torque step at the
envelope's corners. The bench runs the whole draw (docs/controller.md section 9); this test a
subset of its own draw (seed TEST_SEED) and the stiff end of another (seed STIFF_SEED), on
neither of which any gain or option was chosen."""
import numpy as np
import pytest

from bench.real_oil_envelope import CORNERS, latin_hypercube
from orchestrator.core.simulation import simulate

TEST_SEED = 1812
SUBSET = 3  # points of the draw run here, each on both scenarios, Gauss-Seidel and Jacobi
# Seed 1812's three points have beta_e of at most 9.51e9. The stiff, aerated points: a draw of
# STIFF_DRAW points with STIFF_SEED, and of it the points in the top STIFF_STRATA beta_e strata
# (the hypercube puts exactly one point in each of its log strata, so these are the two points
# with beta_e >= 30e9 * 30**-0.2 = 15.1e9), chosen by that rule alone, before any was run. They
# came out at beta_e 2.52e10 and 2.06e10 with air_fraction 0.77 % and 0.40 %.
STIFF_SEED = 20261222
STIFF_DRAW = 10
STIFF_STRATA = 2
BOUND_DEG = 0.02  # the paper's band
MATCHED_BOUND_DEG = 0.005  # issue 18: the model told the plant's beta_e, no gain given
PRESSURE_FLOOR = -1e5  # Pa, the plant's p_vapor


def _run(fmu_dir, scenarios_dir, scenario, controller, plant, algorithm=None, controller_overrides=None):
    overrides = {"plant": plant}
    if controller_overrides:
        overrides["controller"] = controller_overrides
    run = simulate(scenarios_dir / f"{scenario}.toml", fmus={"controller": fmu_dir / controller}, fmu_dir=fmu_dir,
                   algorithm=algorithm, overrides=overrides)
    assert run.complete, run.message
    r = run.result
    late = r["time"] > 0.5
    error = float(np.max(np.abs(r["plant.theta"] - r["trajectory.theta_ref"])[late]) * 180.0 / np.pi)
    return r, error


def stiff_points() -> list:
    """The STIFF_STRATA stiffest points of the STIFF_SEED draw, in draw order."""
    draw = latin_hypercube(STIFF_DRAW, STIFF_SEED)
    threshold = sorted(plant["beta_e"] for plant in draw)[-STIFF_STRATA]
    return [plant for plant in draw if plant["beta_e"] >= threshold]


def _cases():
    points = [(f"lhs{k}", plant) for k, plant in enumerate(latin_hypercube(SUBSET * 10, TEST_SEED)[:SUBSET])]
    points += [(f"stiff{k}", plant) for k, plant in enumerate(stiff_points())]
    return [pytest.param(plant, scenario, id=f"{name}-{scenario}") for name, plant in points for scenario in ("sine", "step")]


def test_the_stiff_points_are_the_top_strata_of_their_draw():
    """The rule above, by hand: the top two log strata of beta_e in [1e9, 30e9] cut in ten start at
    30e9 / 30**0.2 = 15.09e9 Pa, and the hypercube has exactly one point in each stratum."""
    points = stiff_points()
    assert len(points) == STIFF_STRATA
    assert all(15.09e9 <= plant["beta_e"] <= 30e9 and plant["air_fraction"] > 0.0 for plant in points), points
    assert sum(plant["beta_e"] >= 21.22e9 for plant in points) == 1, points  # one in each of the two strata


@pytest.mark.parametrize("plant, scenario", _cases())
def test_smc_holds_the_band_beats_the_pid_and_never_cavitates(fmu_dir, scenarios_dir, plant, scenario):
    """Measured on the three points of seed 1812 (sine / step, deg): see docs/controller.md
    section 9; on the stiff points: see there too."""
    pid_result, pid_error = _run(fmu_dir, scenarios_dir, scenario, "PIDController.fmu", plant)
    for algorithm in ("gauss-seidel", "jacobi"):
        r, error = _run(fmu_dir, scenarios_dir, scenario, "SlidingModeController.fmu", plant, algorithm)
        assert error <= BOUND_DEG, (algorithm, plant, error)
        assert error < pid_error, (algorithm, plant, error, pid_error)
        lowest = min(r["plant.p1"].min(), r["plant.p2"].min())
        assert lowest > PRESSURE_FLOOR + 1e5, (algorithm, plant, lowest)  # at least 1 bar above the floor


@pytest.mark.parametrize("beta_e", [1e9, 1.5e9, 3e9, 15e9, 30e9])
@pytest.mark.parametrize("scenario", ["sine", "step"])
def test_model_told_the_oil_no_gain_given(fmu_dir, scenarios_dir, beta_e, scenario):
    """controller.beta_e = plant.beta_e and nothing else: the gains follow from the model
    (measured 0.0006..0.0022 deg, bench/real_oil_envelope.py matched)."""
    _, error = _run(fmu_dir, scenarios_dir, scenario, "SlidingModeController.fmu", {"beta_e": beta_e},
                    controller_overrides={"beta_e": beta_e})
    assert error <= MATCHED_BOUND_DEG


@pytest.mark.parametrize("corner", [CORNERS[0], CORNERS[7], CORNERS[8], CORNERS[15]],
                         ids=["soft-light-clean", "soft-heavy-air-friction", "stiff-light-clean", "stiff-heavy-air-friction"])
def test_torque_step_recovered_at_the_corners(fmu_dir, scenarios_dir, corner):
    """scenarios/sine_disturbance.toml (200 N.m at 5 s) on four of the envelope's sixteen corners
    (the bench runs all): back within 0.02 deg by 5.5 s."""
    r, _ = _run(fmu_dir, scenarios_dir, "sine_disturbance", "SlidingModeController.fmu", corner)
    after = r["time"] >= 5.5
    assert float(np.max(np.abs(r["plant.theta"] - r["trajectory.theta_ref"])[after]) * 180.0 / np.pi) <= BOUND_DEG
