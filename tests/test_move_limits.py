"""What the valve can make the arm follow (controller_fmu/move_limits.py), against hand numbers,
and users' moves within 70 % of it on oils nobody designed on (docs/controller.md section 9).

Hand numbers, nominal plant at mid-stroke (22.5 deg): J = 0.833 sin 122.5 deg / 1.605628 =
0.437553 m/rad; the hold p_hold = 627.84 cos 22.5 deg / (0.002 J) = 6.6283 bar; at full spool
x = K_I 200 mA = 0.1 m, kq x / J = 1.537e-6 / 0.437553 = 3.51272e-6, A1^2 + r A2^2 = 4.5e-6 m4:
extending sqrt((315e5 - 6.6283e5) / 4.5e-6) 3.51272e-6 = 9.1955 rad/s, retracting
sqrt((6.6283e5 + 0.5 315e5) / 4.5e-6) 3.51272e-6 = 6.7085 rad/s. Acceleration: the extending stop
with the head side at 10 bar reaches p_L = 10 - 0.5 (315 - 10)/4 = -28.125 bar, (6.6283 + 28.125)
bar x A1 J / C1 (0.76317 rad/s2 per bar) = 26.523 rad/s2; the other three levels are 116.7 (down,
starting), 145.2 (down, stopping) and 201.0 (up, starting).
"""
import math

import numpy as np
import pytest
from known_losses import known_loss

from controller_fmu import move_limits
from bench.monolithic import simulate_monolithic
from plant_fmu import arm_model

DEG = math.pi / 180.0


def test_velocity_and_acceleration_limits_by_hand():
    p = arm_model.default_parameters()
    v = move_limits.velocity_limits(p, 200.0)
    assert v[1] == pytest.approx(9.1955, rel=1e-4)
    assert v[-1] == pytest.approx(6.7085, rel=1e-4)
    assert move_limits.acceleration_limit(p) == pytest.approx(26.523, rel=1e-4)
    assert move_limits.following_limits(p, 200.0) == pytest.approx((6.7085, 26.523), rel=1e-4)
    # Half the current, half the spool: half the speed; the pressures are what they were.
    assert move_limits.velocity_limits(p, 100.0)[-1] == pytest.approx(0.5 * 6.7085, rel=1e-4)
    # A heavier payload holds more load pressure and has more inertia: it stops slower.
    assert move_limits.acceleration_limit(dict(p, M=33.0)) < 26.0


def test_move_peaks_by_hand():
    # 1 Hz, 7.5 deg: 0.1309 rad x 2 pi = 0.8225 rad/s and x (2 pi)^2 = 5.168 rad/s2, a fifth of 26.5.
    assert move_limits.sine_peaks(7.5 * DEG, 1.0) == pytest.approx((0.82247, 5.16771), rel=1e-4)
    assert move_limits.move_usage(0.82247, 5.16771, arm_model.default_parameters(), 200.0) == pytest.approx(5.16771 / 26.523, rel=1e-4)
    # Quintic 15 deg in 0.4 s: 15/8 x 0.2618 / 0.4 = 1.2272 rad/s and 5.7735 x 0.2618 / 0.16 = 9.4469 rad/s2;
    # septic 20 deg in 0.5 s: 35/16 x 0.34907 / 0.5 = 1.5272 and 7.51319 x 0.34907 / 0.25 = 10.4904.
    assert move_limits.point_to_point_peaks(15.0 * DEG, 0.4, "quintic") == pytest.approx((1.22718, 9.44687), rel=1e-4)
    assert move_limits.point_to_point_peaks(20.0 * DEG, 0.5, "septic") == pytest.approx((1.52716, 10.4904), rel=1e-4)


def _max_error_deg(plant, trajectory, t_from, t_to):
    r = simulate_monolithic(t_to, 0.005, plant=plant, trajectory=trajectory)
    keep = r["time"] >= t_from
    return float(np.max(np.abs(r["theta"] - r["theta_ref"])[keep]) / DEG)


# Oils nobody chose anything on (the table of docs/controller.md section 9 runs 1e9, 3e9, 1e10 and
# 3e10 with 0, 0.5 and 1 % air); moves within 70 % of the limit (shares 0.20, 0.35, 0.24, 0.29).
# Measured: 0.0052, 0.0141, 0.0094, 0.0089 deg.
HOLDING = (
    ({"beta_e": 2.2e9, "air_fraction": 0.003}, {"shape": "sine", "frequency": 1.0, "amplitude": 7.5 * DEG}, 0.5, 2.5),
    ({"beta_e": 4.7e9, "air_fraction": 0.007}, {"shape": "sine", "frequency": 1.5, "amplitude": 6.0 * DEG}, 0.5, 2.5),
    ({"beta_e": 1.7e9, "air_fraction": 0.008}, {"shape": "quintic", "theta_start": 15.0 * DEG, "theta_end": 28.0 * DEG,
                                                 "t_start": 1.0, "duration": 0.45}, 1.0, 2.45),
    ({"beta_e": 6.1e9, "air_fraction": 0.002}, {"shape": "septic", "theta_start": 15.0 * DEG, "theta_end": 33.0 * DEG,
                                                 "t_start": 1.0, "duration": 0.55}, 1.0, 2.55),
)


@pytest.mark.parametrize("plant, trajectory, t_from, t_to", HOLDING, ids=["sine1Hz-2.2e9", "sine1.5Hz-4.7e9", "quintic-1.7e9", "septic-6.1e9"])
def test_moves_within_70_percent_hold_the_band_on_soft_oil(plant, trajectory, t_from, t_to):
    assert _max_error_deg(plant, trajectory, t_from, t_to) <= 0.02


# Stiff, aerated oil: within 70 % of the limit the band does not hold (docs/controller.md section
# 9: at each reversal the chambers swing from one direction's metering to the other's, about
# 100..200 bar on both, within a sample or two on stiff oil). A point off the table's grid.
STIFF_AERATED = ({"beta_e": 2.0e10, "air_fraction": 0.006}, {"shape": "sine", "frequency": 2.0, "amplitude": 5.0 * DEG}, 0.5, 2.5)
STIFF_FLOOR_DEG = 0.06  # the bound the loss must stay within (measured 0.037 deg)


@known_loss("tests/test_move_limits.py::test_a_move_within_70_percent_holds_the_band_on_stiff_aerated_oil")
def test_a_move_within_70_percent_holds_the_band_on_stiff_aerated_oil():
    """The claim of issue 26 on a stiff, aerated oil: a 2 Hz, 5 deg sine (0.52 of the limit) within 0.02 deg."""
    assert _max_error_deg(*STIFF_AERATED) <= 0.02


def test_a_move_within_70_percent_on_stiff_aerated_oil_stays_within_its_floor():
    """The strict xfail above has a floor: 0.06 deg (measured 0.037; before the flow lead of
    docs/controller.md section 9 such moves were at 0.05..0.1 deg)."""
    assert _max_error_deg(*STIFF_AERATED) <= STIFF_FLOOR_DEG
