"""The plant facts that the controllers' rules are built on (plant_fmu/arm_model.py, issue 26: the
lever and volumes at mid-stroke, the oil columns' stiffness, the valve's steady metering, the
holding load pressure, the spool for a velocity, the metered accelerations) against values
worked out by hand from eqs. (6), (11), (12), (14b) of docs/model.md.

Geometry, nominal (theta_mid_stroke = 22.5 deg, alpha = 100 deg, so the phase is 122.5 deg;
cos 122.5 deg = -0.537300, sin 122.5 deg = 0.843391):
y = sqrt(0.98^2 + 0.85^2 - 2 0.98 0.85 (-0.537300)) = sqrt(1.6829 + 0.895142) = 1.605628 m,
J = 0.98 0.85 0.843391 / 1.605628 = 0.702545 / 1.605628 = 0.437552 m/rad.
C1 = (22 + 20/3) 2^2 = 114.667 kg.m2, C2 = (22 + 20/2) 9.81 2 = 627.84 N.m, cos 22.5 deg = 0.923880.

The second cylinder (ANOTHER) moves every default that would hide a mutant: A2/A1 = 0.6 (at the
nominal 0.5, (A1/A2)^2 = (A1/A2) 2 = 4), a tank pressure of 3 bar (at Pr = 0, Pr + x = Pr - x),
a stroke of 0.8 m (at L0 = 1, 0.5 L0 = 0.5 / L0).
"""
import math

import pytest

from plant_fmu import arm_model

# The lever at mid-stroke from the law of cosines, eq. (6), written out apart from arm_model.
PHASE = math.radians(122.5)
Y_MID = math.sqrt(0.98 ** 2 + 0.85 ** 2 - 2.0 * 0.98 * 0.85 * math.cos(PHASE))
J_MID = 0.98 * 0.85 * math.sin(PHASE) / Y_MID
COS_MID = math.cos(math.radians(22.5))
ANOTHER = dict(arm_model.default_parameters(), A2=0.0012, V0=4e-4, L0=0.8, Pr=3e5, p_laminar=2e4)


def test_hand_values_of_the_lever():
    assert Y_MID == pytest.approx(1.605628, rel=1e-6)
    assert J_MID == pytest.approx(0.437552, rel=1e-6)


def test_lever_and_volumes_at_mid_stroke_by_hand():
    """Nominal: V1 = 5e-4 + 0.002 0.5 = 1.5e-3 m3, V2 = 5e-4 + 0.001 0.5 = 1.0e-3 m3. ANOTHER (x = 0.4 m):
    V1 = 4e-4 + 0.002 0.4 = 1.2e-3 m3, V2 = 4e-4 + 0.0012 0.4 = 8.8e-4 m3; the lever is the
    geometry's (l, l0, alpha unchanged)."""
    assert arm_model.mid_stroke_lever_and_volumes(arm_model.default_parameters()) == pytest.approx(
        (J_MID, 1.5e-3, 1.0e-3), rel=1e-12)
    assert arm_model.mid_stroke_lever_and_volumes(ANOTHER) == pytest.approx((J_MID, 1.2e-3, 8.8e-4), rel=1e-12)


def test_hydraulic_stiffness_by_hand():
    """K_h = beta_e J^2 (A1^2/V1 + A2^2/V2). Nominal at 15e9 Pa: J^2 = 0.191452,
    A1^2/V1 + A2^2/V2 = 4e-6/1.5e-3 + 1e-6/1e-3 = 2.666667e-3 + 1e-3 = 3.666667e-3 m (m4/m3),
    K_h = 15e9 0.191452 3.666667e-3 = 1.052983e7 N.m/rad. ANOTHER at 15e9 Pa:
    4e-6/1.2e-3 + 1.44e-6/8.8e-4 = 3.333333e-3 + 1.636364e-3 = 4.969697e-3 m,
    K_h = 15e9 0.191452 4.969697e-3 = 1.427188e7 N.m/rad. Linear in beta_e."""
    nominal = arm_model.default_parameters()
    assert arm_model.hydraulic_stiffness(nominal, 15e9) == pytest.approx(1.052983e7, rel=1e-5)
    assert arm_model.hydraulic_stiffness(nominal, 15e9) == pytest.approx(
        15e9 * J_MID ** 2 * (0.002 ** 2 / 1.5e-3 + 0.001 ** 2 / 1.0e-3), rel=1e-12)
    assert arm_model.hydraulic_stiffness(ANOTHER, 15e9) == pytest.approx(1.427188e7, rel=1e-5)
    assert arm_model.hydraulic_stiffness(ANOTHER, 1.5e9) == pytest.approx(
        1.5e9 * J_MID ** 2 * (0.002 ** 2 / 1.2e-3 + 0.0012 ** 2 / 8.8e-4), rel=1e-12)


def test_hydraulic_natural_frequency_is_the_stiffness_over_the_inertia():
    """omega_h = sqrt(K_h / C1): nominal sqrt(1.052983e7 / 114.667) = sqrt(91830) = 303.03 rad/s;
    ANOTHER (C1 unchanged) sqrt(1.427188e7 / 114.667) = sqrt(124464) = 352.79 rad/s."""
    assert arm_model.hydraulic_natural_frequency(arm_model.default_parameters(), 15e9) == pytest.approx(303.03, rel=1e-4)
    assert arm_model.hydraulic_natural_frequency(ANOTHER, 15e9) == pytest.approx(352.79, rel=1e-4)


def test_metering_pressure_drop_by_hand():
    """ANOTHER (r = 0.6, Ps 315 bar, Pr 3 bar), p_load = 50 bar: extending Ps - r Pr - p_load =
    315 - 1.8 - 50 = 263.2 bar; retracting p_load + r Ps - Pr = 50 + 189 - 3 = 236 bar. A load of
    320 bar the valve cannot lift (315 - 1.8 - 320 < 0) gets p_laminar (2e4 Pa), and so does a
    pull of -240 bar it cannot lower (-240 + 189 - 3 < 0)."""
    assert arm_model.metering_pressure_drop(ANOTHER, 50e5, True) == pytest.approx(263.2e5, rel=1e-12)
    assert arm_model.metering_pressure_drop(ANOTHER, 50e5, False) == pytest.approx(236e5, rel=1e-12)
    assert arm_model.metering_pressure_drop(ANOTHER, 320e5, True) == 2e4
    assert arm_model.metering_pressure_drop(ANOTHER, -240e5, False) == 2e4


def test_spool_for_velocity_by_hand():
    """ANOTHER (r = 0.6, sqrt(1 + r^3) = sqrt(1.216) = 1.102724), at mid-stroke,
    kq = 1.537e-5, Clm = 2e-12 m3/(s.Pa). Up at 0.3 rad/s with p1 - p2 = 100 bar, p_load = 50 bar:
    flow = 0.002 0.437552 0.3 + 2e-12 1e7 = 2.625312e-4 + 2e-5 = 2.825312e-4 m3/s, dp = 263.2 bar
    (sqrt 5130.30 Pa^0.5): x_v = 2.825312e-4 1.102724 / (1.537e-5 5130.30) = 3.115541e-4 / 0.0788527
    = 3.95108e-3 m. Down at 0.3 rad/s, no leakage: flow = -2.625312e-4 m3/s, dp = 236 bar
    (sqrt 4857.98): x_v = -2.894992e-4 / 0.0746672 = -3.87719e-3 m. At rest with no leakage: 0."""
    p = ANOTHER
    theta = math.radians(22.5)
    assert arm_model.spool_for_velocity(p, theta, 0.3, 50e5, 1e7) == pytest.approx(3.95108e-3, rel=1e-5)
    assert arm_model.spool_for_velocity(p, theta, 0.3, 50e5, 1e7) == pytest.approx(
        (0.002 * J_MID * 0.3 + 2e-12 * 1e7) * math.sqrt(1.216) / (1.537e-5 * math.sqrt(263.2e5)), rel=1e-12)
    assert arm_model.spool_for_velocity(p, theta, -0.3, 50e5) == pytest.approx(-3.87719e-3, rel=1e-5)
    assert arm_model.spool_for_velocity(p, theta, -0.3, 50e5) == pytest.approx(
        -0.002 * J_MID * 0.3 * math.sqrt(1.216) / (1.537e-5 * math.sqrt(236e5)), rel=1e-12)
    assert arm_model.spool_for_velocity(p, theta, 0.0, 50e5) == 0.0


def test_holding_load_pressure_by_hand():
    """p_L = (C1 alpha + C2 cos theta) / (A1 J), nominal, at mid-stroke: held (alpha = 0),
    627.84 0.923880 / (0.002 0.437552) = 580.049 / 8.75104e-4 = 662,834 Pa; at alpha = 0.5 rad/s2,
    (57.333 + 580.049) / 8.75104e-4 = 728,351 Pa."""
    p = arm_model.default_parameters()
    theta = math.radians(22.5)
    assert arm_model.holding_load_pressure(p, theta) == pytest.approx(662834.0, rel=1e-5)
    assert arm_model.holding_load_pressure(p, theta, 0.5) == pytest.approx(728351.0, rel=1e-5)
    assert arm_model.holding_load_pressure(p, theta, 0.5) == pytest.approx(
        ((22.0 + 20.0 / 3.0) * 4.0 * 0.5 + 32.0 * 9.81 * 2.0 * COS_MID) / (0.002 * J_MID), rel=1e-12)


def test_metered_accelerations_by_hand():
    """ANOTHER (r = 0.6, (A1/A2)^2 = 25/9), p_margin 12 bar, derating 0.8, payload
    margin 0.5 (M = 33 kg). Load pressures in bar:
    extending, at most (315 - 25/9 (12 - 3)) - 0.6 12 = 315 - 25 - 7.2 = 282.8, at least
    12 - 0.6 (3 + (315 - 12) 9/25) = 12 - 0.6 112.08 = -55.248;
    retracting, at most 315 - 0.6 (315 - 312 9/25) = 315 - 0.6 202.68 = 193.392, at least
    12 - 0.6 (315 - 9 9/25) = 12 - 0.6 311.76 = -175.056.
    C1 = (33 + 20/3) 4 = 158.667 kg.m2, C2 = 43 9.81 2 = 843.66 N.m: p_hold = 843.66 0.923880 /
    8.75104e-4 = 8.90684 bar, 0.8 8.75104e-4 / 158.667 = 0.441228 rad/s2 per bar, so
    up (282.8 - 8.90684) 0.441228 = 120.849 and (8.90684 + 55.248) 0.441228 = 28.307,
    down (8.90684 + 175.056) 0.441228 = 81.170 and (193.392 - 8.90684) 0.441228 = 81.400 rad/s2."""
    p = ANOTHER
    limits = arm_model.metered_accelerations(p, 12e5, 0.8, payload_margin=0.5)
    assert limits[1] == pytest.approx((120.849, 28.307), rel=1e-4)
    assert limits[-1] == pytest.approx((81.170, 81.400), rel=1e-4)
    p_hold = 43.0 * 9.81 * 2.0 * COS_MID / (0.002 * J_MID)
    per_pa = 0.8 * 0.002 * J_MID / ((33.0 + 20.0 / 3.0) * 4.0)
    assert limits == {1: pytest.approx(((282.8e5 - p_hold) * per_pa, (p_hold + 55.248e5) * per_pa), rel=1e-12),
                      -1: pytest.approx(((p_hold + 175.056e5) * per_pa, (193.392e5 - p_hold) * per_pa), rel=1e-12)}
    # The model's own payload when none is asked for: M = 22 kg, C1 = 114.667, C2 = 627.84.
    own = arm_model.metered_accelerations(p, 12e5, 0.8)
    p_hold, per_pa = 32.0 * 9.81 * 2.0 * COS_MID / (0.002 * J_MID), 0.8 * 0.002 * J_MID / ((22.0 + 20.0 / 3.0) * 4.0)
    assert own[1][0] == pytest.approx((282.8e5 - p_hold) * per_pa, rel=1e-12)
