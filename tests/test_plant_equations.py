"""Each equation of docs/model.md pinned against values worked out by hand (issue 14).

The expected numbers are written here as numbers or as a few lines of arithmetic from the paper's
equations (eqs. 1-12); nothing in this file asks plant_fmu for an expected value. Where a term
is pinned, the other terms are switched off (g = 0, zero pressures, valve closed, Clm = 0) or
added by hand, so that a wrong sign or factor in any one term moves the checked number.

Hand geometry used below: the 3-4-5 triangle (l = 3 m, l0 = 4 m, alpha = 90 deg), where at
theta = 0 the cylinder is y = 5 m long with a lever of l l0 / y = 2.4 m.
"""
import math

import pytest

from plant_fmu import arm_model

DEG = math.pi / 180.0
BETA = 15e9          # Pa, the paper's printed bulk modulus (default)
KQ = 1.5370e-5       # m2/(s.Pa0.5)
PS = 315e5           # Pa
# The relief defaults by hand (docs/model.md, "Pressure relief"): setting Pr + 1.1 (Ps - Pr) =
# 346.5e5 Pa; the valve at 200 mA across Ps passes kq K_I 200 sqrt(315e5) = 1.537e-5 * 0.1 *
# 5612.486 = 8.62639e-3 m3/s, which drives the piston at most at 8.62639e-3 / A2 = 8.626 m/s
# (all of it into the annulus), where the head side's displacement is A1 8.626 = 1.72528e-2 m3/s;
# together 2.58792e-2 m3/s, passed at 10 % override (34.65e5 Pa): k = 7.46874e-9 m3/(s.Pa).
P_RELIEF = 346.5e5                                                  # Pa
Q_RELIEF = KQ * 5e-4 * 200.0 * math.sqrt(315e5) * (1.0 + 0.002 / 0.001)  # m3/s, 2.587917e-2
K_RELIEF = Q_RELIEF / (0.1 * 346.5e5)                                   # m3/(s.Pa), 7.468737e-9
C1_NOMINAL = (22.0 + 20.0 / 3.0) * 2.0 ** 2      # kg.m2 = 114.666...
C2_NOMINAL = (22.0 + 20.0 / 2.0) * 9.81 * 2.0    # N.m   = 627.84


def plant(**changes):
    params = arm_model.default_parameters()
    params.update(changes)
    return params


def rates(params, theta=22.5 * DEG, omega=0.0, p1=0.0, p2=0.0, xv=0.0, i_valve=0.0, tau_ext=0.0):
    """(d(state)/dt, details) of the plant at one state."""
    f = arm_model.make_derivatives(params)
    return f((theta, omega, p1, p2, xv), i_valve, tau_ext, details=True)


def hand_y(l, l0, phase):
    """Law of cosines, eq. (6), by hand."""
    return math.sqrt(l * l + l0 * l0 - 2.0 * l * l0 * math.cos(phase))


def hand_lever(l, l0, phase):
    return l * l0 * math.sin(phase) / hand_y(l, l0, phase)


# Nominal geometry (l = 0.98 m, l0 = 0.85 m, alpha = 100 deg), stroke centred on 22.5 deg.
Y_MID = hand_y(0.98, 0.85, 122.5 * DEG)          # 1.60563 m
Y_RETRACTED = Y_MID - 0.5                         # 1.10563 m (docs/model.md: 1.1056 m)
LEVER_MID = hand_lever(0.98, 0.85, 122.5 * DEG)   # 0.43755 m/rad


# ---------------------------------------------------------------- nominal parameters (paper)

def test_defaults_are_the_papers_printed_parameters():
    """Section IV of the paper, with the one documented deviation b2 = +3 (docs/model.md)."""
    p = arm_model.default_parameters()
    printed = dict(L=2.0, l=0.98, l0=0.85, alpha=100 * DEG, m=20.0, M=22.0, b1=2.0, Ps=315e5, beta_e=15e9,
                   A1=0.002, A2=0.001, V0=5e-4, L0=1.0, Clm=2e-12, kq=1.5370e-5, K_I=5e-4, tau_v=0.0025,
                   theta0=15 * DEG, omega0=0.0, p1_0=200e5, p2_0=300e5, x_spool0=0.0)
    for name, value in printed.items():
        assert p[name] == pytest.approx(value, rel=1e-15), name
    assert p["b2"] == 3.0  # the paper prints -3 (anti-damping); docs/model.md, "Friction"
    assert p["g"] == 9.81 and p["Pr"] == 0.0 and p["p_vapor"] == -1e5
    # Not in the paper (docs/model.md): pure oil, and a relief valve per chamber cracking at
    # Pr + 1.1 (Ps - Pr) = 346.5e5 Pa whose gain passes, at 10 % override (381.15e5 Pa), the
    # valve's flow at 200 mA across Ps plus the piston's displacement at the valve's top speed.
    assert p["air_fraction"] == 0.0 and p["air_polytropic_index"] == 1.0
    assert p["relief_ratio"] == 1.1 and p["relief_capacity"] == 1.0
    assert arm_model.relief_setting(p) == pytest.approx(P_RELIEF, rel=1e-15)
    assert arm_model.relief_sizing_flow(p) == pytest.approx(2.587917e-2, rel=1e-6) == Q_RELIEF
    assert arm_model.relief_gain(p) == pytest.approx(7.468737e-9, rel=1e-6) == K_RELIEF
    assert arm_model.initial_state(p) == (15 * DEG, 0.0, 200e5, 300e5, 0.0)


# ---------------------------------------------------------------- rigid arm, eqs. (1), (8), (15)

def test_inertia_and_gravity_constants():
    C1, C2 = arm_model.inertia_and_gravity(plant())
    assert C1 == pytest.approx(114.66666666666667, rel=1e-14)
    assert C2 == pytest.approx(627.84, rel=1e-14)
    # A rod alone (no payload): m L^2 / 3 and m g L / 2.
    C1, C2 = arm_model.inertia_and_gravity(plant(M=0.0, m=6.0, L=1.5, g=10.0))
    assert C1 == pytest.approx(6.0 * 1.5 ** 2 / 3.0, rel=1e-14)
    assert C2 == pytest.approx(6.0 * 10.0 * 1.5 / 2.0, rel=1e-14)


@pytest.mark.parametrize("theta_deg", [0.0, 15.0, 30.0, 60.0])
def test_gravity_alone_pulls_the_arm_down(theta_deg):
    """No pressure, no motion: C1 theta'' = -C2 cos(theta), eq. (8)."""
    theta = theta_deg * DEG
    (d_theta, d_omega, *_), _ = rates(plant(), theta=theta)
    assert d_theta == 0.0
    assert d_omega == pytest.approx(-C2_NOMINAL * math.cos(theta) / C1_NOMINAL, rel=1e-13)


def test_external_torque_and_payload_inertia():
    """tau_ext enters eq. (8) with a plus sign; the payload adds M L^2 to the inertia."""
    (_, d_omega, *_), _ = rates(plant(g=0.0), tau_ext=100.0)
    assert d_omega == pytest.approx(100.0 / C1_NOMINAL, rel=1e-13)
    (_, d_omega, *_), _ = rates(plant(g=0.0, M=0.0), tau_ext=10.0)
    assert d_omega == pytest.approx(10.0 / (20.0 * 4.0 / 3.0), rel=1e-13)  # 0.375 rad/s2


def test_state_derivative_of_theta_is_omega():
    (d_theta, *_), _ = rates(plant(), omega=-0.37)
    assert d_theta == -0.37


# ---------------------------------------------------------------- geometry, eqs. (5), (6)

def test_cylinder_geometry_on_a_3_4_5_triangle():
    p = plant(l=3.0, l0=4.0, alpha=90 * DEG)
    y, lever, curvature = arm_model.cylinder_geometry(p, 0.0)
    assert y == pytest.approx(5.0, rel=1e-14)
    assert lever == pytest.approx(2.4, rel=1e-14)                       # 3 * 4 * sin 90 / 5
    assert curvature == pytest.approx((12.0 * 0.0 - 2.4 ** 2) / 5.0, abs=1e-14)   # -1.152
    # Folded flat (theta + alpha = 180 deg): y = l + l0 and no lever at all.
    y, lever, _ = arm_model.cylinder_geometry(p, 90 * DEG)
    assert y == pytest.approx(7.0, rel=1e-14) and lever == pytest.approx(0.0, abs=1e-14)
    # theta + alpha = 60 deg: y^2 = 9 + 16 - 24 cos 60 = 13.
    y, lever, curvature = arm_model.cylinder_geometry(p, -30 * DEG)
    assert y == pytest.approx(math.sqrt(13.0), rel=1e-14)
    assert lever == pytest.approx(12.0 * math.sqrt(3.0) / 2.0 / math.sqrt(13.0), rel=1e-14)
    assert curvature == pytest.approx((12.0 * 0.5 - lever ** 2) / math.sqrt(13.0), rel=1e-13)
    assert arm_model.cylinder_length(p, 0.0) == pytest.approx(5.0, rel=1e-14)
    assert arm_model.cylinder_lever(p, 0.0) == pytest.approx(2.4, rel=1e-14)
    assert arm_model.cylinder_lever_derivative(p, 0.0) == pytest.approx(-1.152, rel=1e-14)


def test_stroke_placement_on_the_nominal_geometry():
    """docs/model.md: mid-stroke at 22.5 deg, y_retracted = 1.1056 m, x = 0 near -26 deg."""
    p = plant()
    assert Y_RETRACTED == pytest.approx(1.1056, abs=1e-4)  # the hand value agrees with the doc
    assert arm_model.retracted_length(p) == pytest.approx(Y_RETRACTED, rel=1e-14)
    assert arm_model.piston_position(p, 22.5 * DEG) == pytest.approx(0.5, rel=1e-14)
    assert arm_model.piston_position(p, 0.0) == pytest.approx(hand_y(0.98, 0.85, 100 * DEG) - Y_RETRACTED, rel=1e-14)
    assert arm_model.piston_position(p, -26.0 * DEG) == pytest.approx(0.0, abs=1e-3)
    _, details = rates(p, theta=0.0)
    assert details["y_cyl"] == pytest.approx(math.sqrt(0.98 ** 2 + 0.85 ** 2 - 2 * 0.98 * 0.85 * math.cos(100 * DEG)), rel=1e-14)
    assert details["x_cyl"] == pytest.approx(details["y_cyl"] - Y_RETRACTED, rel=1e-14)
    assert details["lever"] == pytest.approx(0.98 * 0.85 * math.sin(100 * DEG) / details["y_cyl"], rel=1e-14)


def test_cylinder_force_acts_through_the_lever():
    """Eqs. (5), (7): tau = (P1 A1 - P2 A2) dy/dtheta. 3-4-5 geometry, no gravity, at rest."""
    p = plant(l=3.0, l0=4.0, alpha=90 * DEG, theta_mid_stroke=0.0, g=0.0)
    (_, d_omega, *_), d = rates(p, theta=0.0, p1=1e7)
    assert d["force"] == pytest.approx(1e7 * 0.002, rel=1e-14)
    assert d_omega == pytest.approx(2e4 * 2.4 / C1_NOMINAL, rel=1e-13)      # 418.6 rad/s2
    (_, d_omega, *_), d = rates(p, theta=0.0, p2=1e7)
    assert d["force"] == pytest.approx(-1e7 * 0.001, rel=1e-14)
    assert d_omega == pytest.approx(-1e4 * 2.4 / C1_NOMINAL, rel=1e-13)
    (_, d_omega, *_), d = rates(p, theta=0.0, p1=3e6, p2=4e6)
    assert d_omega == pytest.approx((3e6 * 0.002 - 4e6 * 0.001) * 2.4 / C1_NOMINAL, rel=1e-13)
    assert d["p_load"] == pytest.approx(3e6 - 0.5 * 4e6, rel=1e-14)        # eq. (16)


# ---------------------------------------------------------------- servo valve, eqs. (9)-(11)

def valve_flows(xv, p1, p2, **changes):
    """(q1, q2) at mid-stroke, at rest."""
    _, d = rates(plant(**changes), p1=p1, p2=p2, xv=xv)
    return d["q1"], d["q2"]


def test_orifice_flows_spool_positive():
    """x_v >= 0: supply -> chamber 1, chamber 2 -> tank, eq. (11)."""
    q1, q2 = valve_flows(1e-3, 115e5, 100e5)
    assert q1 == pytest.approx(KQ * math.sqrt(315e5 - 115e5) * 1e-3, rel=1e-14)   # 6.874e-5 m3/s
    assert q2 == pytest.approx(KQ * math.sqrt(100e5 - 0.0) * 1e-3, rel=1e-14)     # 4.860e-5 m3/s
    q1, q2 = valve_flows(1e-3, 115e5, 100e5, Pr=5e5)  # a tank pressure above atmosphere
    assert q1 == pytest.approx(KQ * math.sqrt(200e5) * 1e-3, rel=1e-14)
    assert q2 == pytest.approx(KQ * math.sqrt(95e5) * 1e-3, rel=1e-14)


def test_orifice_flows_spool_negative():
    """x_v < 0: chamber 1 -> tank, supply -> chamber 2; both flows come out negative."""
    q1, q2 = valve_flows(-2e-3, 115e5, 100e5)
    assert q1 == pytest.approx(KQ * math.sqrt(115e5 - 0.0) * -2e-3, rel=1e-14)
    assert q2 == pytest.approx(KQ * math.sqrt(315e5 - 100e5) * -2e-3, rel=1e-14)
    q1, q2 = valve_flows(-2e-3, 115e5, 100e5, Pr=5e5)
    assert q1 == pytest.approx(KQ * math.sqrt(110e5) * -2e-3, rel=1e-14)
    q1, q2 = valve_flows(-2e-3, 115e5, 100e5, Ps=215e5)
    assert q2 == pytest.approx(KQ * math.sqrt(115e5) * -2e-3, rel=1e-14)


def test_orifice_laminar_region_and_reversal():
    """Below p_laminar = 1e4 Pa the flow is linear in dp (slope 1/sqrt(p_laminar) = 1/100);
    past the supply pressure the flow reverses as the signed square root."""
    xv = 1e-3
    q1, _ = valve_flows(xv, PS - 2500.0, 100e5)             # dp1 = 2500 Pa inside the region
    assert q1 == pytest.approx(KQ * 2500.0 / 100.0 * xv, rel=1e-9)
    q1, _ = valve_flows(xv, PS + 2500.0, 100e5)             # dp1 = -2500 Pa
    assert q1 == pytest.approx(-KQ * 25.0 * xv, rel=1e-9)
    q1, _ = valve_flows(xv, PS + 4e6, 100e5)                # dp1 = -4e6 Pa: outside, reversed root
    assert q1 == pytest.approx(-KQ * 2000.0 * xv, rel=1e-12)
    _, q2 = valve_flows(xv, 115e5, 2500.0)                  # dp2 = 2500 Pa
    assert q2 == pytest.approx(KQ * 25.0 * xv, rel=1e-9)
    _, q2 = valve_flows(xv, 115e5, -2500.0)                 # rod chamber below tank: flow back in
    assert q2 == pytest.approx(-KQ * 25.0 * xv, rel=1e-9)
    _, q2 = valve_flows(xv, 115e5, -4e4)                    # dp2 = -4e4 Pa: reversed root
    assert q2 == pytest.approx(-KQ * 200.0 * xv, rel=1e-12)
    _, q2 = valve_flows(-xv, 115e5, PS - 2500.0)            # negative spool, dp2 = Ps - p2
    assert q2 == pytest.approx(-KQ * 25.0 * xv, rel=1e-9)
    q1, _ = valve_flows(-xv, 2500.0, 100e5)                 # negative spool, dp1 = p1 - Pr
    assert q1 == pytest.approx(-KQ * 25.0 * xv, rel=1e-9)
    # The region's width is the parameter: p_laminar = 1e6 Pa, dp = 2.5e5 Pa -> 2.5e5 / 1e3.
    q1, _ = valve_flows(xv, PS - 2.5e5, 100e5, p_laminar=1e6)
    assert q1 == pytest.approx(KQ * 250.0 * xv, rel=1e-9)
    # Both sides of each edge of the region meet: sqrt(p_laminar) = p_laminar / sqrt(p_laminar).
    for dp in (1e4 * (1 - 1e-9), 1e4 * (1 + 1e-9)):
        q1, _ = valve_flows(xv, PS - dp, 100e5)
        assert q1 == pytest.approx(KQ * 100.0 * xv, rel=1e-8)
        q1, _ = valve_flows(xv, PS + dp, 100e5)
        assert q1 == pytest.approx(-KQ * 100.0 * xv, rel=1e-8)


def test_closed_valve_passes_no_flow():
    for p1, p2 in ((115e5, 100e5), (PS + 1e6, -5e4)):
        assert valve_flows(0.0, p1, p2) == (0.0, 0.0)


def test_valve_lag():
    """Eq. (9): tau_v x_v' = -x_v + K_I i, with K_I = 5e-4 m/mA and tau_v = 2.5 ms."""
    (*_, d_xv), _ = rates(plant(), xv=0.0, i_valve=4.0)
    assert d_xv == pytest.approx(4.0 * 5e-4 / 0.0025, rel=1e-14)     # 0.8 m/s
    (*_, d_xv), _ = rates(plant(), xv=1e-3, i_valve=0.0)
    assert d_xv == pytest.approx(-1e-3 / 0.0025, rel=1e-14)          # -0.4 m/s
    (*_, d_xv), _ = rates(plant(), xv=2e-3, i_valve=4.0)
    assert d_xv == pytest.approx(0.0, abs=1e-15)                     # at K_I i: steady
    (*_, d_xv), _ = rates(plant(tau_v=0.01, K_I=1e-3), xv=0.0, i_valve=-3.0)
    assert d_xv == pytest.approx(-3.0 * 1e-3 / 0.01, rel=1e-14)


def test_valve_step_response_is_first_order():
    """Integrated: x_v(t) = K_I i (1 - exp(-t / tau_v)), whatever the arm does meanwhile."""
    from plant_fmu.arm_integration import ArmIntegrator

    arm = ArmIntegrator(plant(), rtol=1e-10)
    for t_end in (0.0025, 0.005, 0.0075, 0.01):
        arm.advance(0.0025, 4.0, 0.0)
        assert arm.state[4] == pytest.approx(2e-3 * (1.0 - math.exp(-t_end / 0.0025)), abs=1e-11)


# ---------------------------------------------------------------- chambers, eq. (12)

def test_chamber_volumes():
    p = plant()
    assert arm_model.chamber_volumes(p, 0.5) == pytest.approx((5e-4 + 0.002 * 0.5, 5e-4 + 0.001 * 0.5), rel=1e-14)
    assert arm_model.chamber_volumes(p, 0.0) == pytest.approx((5e-4, 1.5e-3), rel=1e-14)
    assert arm_model.chamber_volumes(p, 1.0) == pytest.approx((2.5e-3, 5e-4), rel=1e-14)
    # Past a stop the piston keeps moving with the rod: a chamber shrinks below V0 ...
    assert arm_model.chamber_volumes(p, -0.1) == pytest.approx((5e-4 - 2e-4, 1.5e-3 + 1e-4), rel=1e-14)
    assert arm_model.chamber_volumes(p, 1.2) == pytest.approx((2.5e-3 + 4e-4, 5e-4 - 2e-4), rel=1e-14)
    # ... down to a floor of V0 / 10, so that no volume reaches zero.
    assert arm_model.chamber_volumes(p, -0.3) == pytest.approx((5e-5, 1.8e-3), rel=1e-14)
    assert arm_model.chamber_volumes(p, 1.6) == pytest.approx((3.7e-3, 5e-5), rel=1e-14)


def test_internal_leakage_at_rest():
    """Mid-stroke (V1 = 1.5e-3 m3, V2 = 1e-3 m3), valve closed, at rest: only the leakage
    Clm (P1 - P2) = 2e-12 * 1e7 = 2e-5 m3/s flows, from the high to the low chamber."""
    (_, _, d_p1, d_p2, _), d = rates(plant(), p1=200e5, p2=100e5)
    assert d["V1"] == pytest.approx(1.5e-3, rel=1e-12) and d["V2"] == pytest.approx(1e-3, rel=1e-12)
    assert d_p1 == pytest.approx(-BETA * 2e-5 / 1.5e-3, rel=1e-11)   # -2e8 Pa/s
    assert d_p2 == pytest.approx(+BETA * 2e-5 / 1e-3, rel=1e-11)     # +3e8 Pa/s
    (_, _, d_p1, d_p2, _), _ = rates(plant(Clm=4e-12, beta_e=1.5e9), p1=100e5, p2=250e5)
    assert d_p1 == pytest.approx(+1.5e9 * 4e-12 * 150e5 / 1.5e-3, rel=1e-11)
    assert d_p2 == pytest.approx(-1.5e9 * 4e-12 * 150e5 / 1e-3, rel=1e-11)


def test_piston_motion_compresses_and_expands_the_chambers():
    """Extending (omega > 0, y' = lever omega > 0) grows V1 (p1 falls) and shrinks V2 (p2
    rises): p1' = -beta A1 y' / V1, p2' = +beta A2 y' / V2."""
    omega = 0.1
    y_dot = LEVER_MID * omega
    (_, _, d_p1, d_p2, _), _ = rates(plant(Clm=0.0), omega=omega, p1=100e5, p2=100e5)
    assert d_p1 == pytest.approx(-BETA * 0.002 * y_dot / 1.5e-3, rel=1e-11)
    assert d_p2 == pytest.approx(+BETA * 0.001 * y_dot / 1e-3, rel=1e-11)


def test_continuity_adds_valve_flow_motion_and_leakage():
    """All three terms of eq. (12) at once, each with its own sign."""
    omega, xv, p1, p2 = -0.05, 1.5e-3, 120e5, 90e5
    q1 = KQ * math.sqrt(PS - p1) * xv
    q2 = KQ * math.sqrt(p2) * xv
    y_dot = LEVER_MID * omega
    leak = 2e-12 * (p1 - p2)
    (_, _, d_p1, d_p2, _), _ = rates(plant(), omega=omega, p1=p1, p2=p2, xv=xv)
    assert d_p1 == pytest.approx(BETA / 1.5e-3 * (q1 - 0.002 * y_dot - leak), rel=1e-11)
    assert d_p2 == pytest.approx(BETA / 1e-3 * (0.001 * y_dot - q2 + leak), rel=1e-11)


# ---------------------------------------------------------------- friction, eq. (4)

@pytest.mark.parametrize("omega,b1,b2,friction", [
    (0.2, 2.0, 3.0, 2.0 * math.tanh(200.0) + 3.0 * 0.2),     # 2.6 N.m: both oppose the motion
    (-0.5, 2.0, 3.0, -2.0 - 1.5),
    (0.2, 0.0, 3.0, 0.6),                                   # viscous alone
    (-0.2, 0.0, 3.0, -0.6),
    (0.2, 2.0, 0.0, 2.0),                                   # Coulomb alone
    (1e-3, 2.0, 3.0, 2.0 * math.tanh(1.0) + 3e-3),          # at the regularisation scale
    (0.0, 2.0, 3.0, 0.0),
])
def test_friction_opposes_the_motion(omega, b1, b2, friction):
    """T_f = b1 tanh(omega / 1e-3) + b2 omega, and C1 theta'' = ... - T_f (eq. 8)."""
    (_, d_omega, *_), d = rates(plant(g=0.0, b1=b1, b2=b2), omega=omega)
    assert d["friction"] == pytest.approx(friction, rel=1e-13, abs=1e-300)
    assert d_omega == pytest.approx(-friction / C1_NOMINAL, rel=1e-13, abs=1e-300)


def test_coulomb_regularisation_scale_is_the_parameter():
    (_, d_omega, *_), _ = rates(plant(g=0.0, b2=0.0, omega_coulomb=0.1), omega=0.05)
    assert d_omega == pytest.approx(-2.0 * math.tanh(0.5) / C1_NOMINAL, rel=1e-13)


def test_nominal_viscous_friction_dissipates():
    """With the default parameters the friction torque has the sign of omega at every speed
    (b2 = -3 as printed would feed energy into the arm above b1 / 3 = 0.67 rad/s)."""
    for omega in (-3.0, -1.0, -0.01, 0.01, 1.0, 3.0):
        _, d = rates(plant(), omega=omega)
        assert d["friction"] * omega > 0.0
        assert d["friction"] == pytest.approx(2.0 * math.tanh(omega / 1e-3) + 3.0 * omega, rel=1e-13)


# ---------------------------------------------------------------- end stops

def test_retracted_stop_pushes_back_with_spring_and_damper():
    """theta = -30 deg puts the piston 5 cm past x = 0: F_stop = -k x - c y' > 0."""
    theta = -30 * DEG
    y = hand_y(0.98, 0.85, 70 * DEG)
    lever = hand_lever(0.98, 0.85, 70 * DEG)
    x = y - Y_RETRACTED                                          # -0.0506 m
    assert x < -0.05
    params = plant(g=0.0, b1=0.0, b2=0.0)
    (_, d_omega, d_p1, d_p2, _), d = rates(params, theta=theta)
    assert d["f_stop"] == pytest.approx(-1e8 * x, rel=1e-10)     # 5.06e6 N
    assert d_omega == pytest.approx(-1e8 * x * lever / C1_NOMINAL, rel=1e-10)
    # Moving further in adds the damper: omega = -0.1 rad/s, y' = lever * omega.
    (_, d_omega, *_), d = rates(params, theta=theta, omega=-0.1)
    assert d["f_stop"] == pytest.approx(-1e8 * x - 1e5 * lever * -0.1, rel=1e-10)
    # Past the stop the piston still moves with the rod: the head chamber is smaller than V0
    # by A1 |x| and keeps being compressed (until docs/model.md's fix it was frozen, and the
    # oil force did work for nothing: tests/test_plant_properties.py).
    (_, _, d_p1, d_p2, _), d = rates(plant(Clm=0.0), theta=theta, omega=-0.1, p1=50e5, p2=50e5)
    V1, V2 = 5e-4 + 0.002 * x, 5e-4 + 0.001 * (1.0 - x)
    assert d["V1"] == pytest.approx(V1, rel=1e-12) and d["V2"] == pytest.approx(V2, rel=1e-12)
    assert d_p1 == pytest.approx(-BETA * 0.002 * lever * -0.1 / V1, rel=1e-11)
    assert d_p2 == pytest.approx(+BETA * 0.001 * lever * -0.1 / V2, rel=1e-11)


def test_stop_does_not_stick():
    """Leaving the stop faster than the spring pushes: -k x - c y' < 0, so no force at all."""
    theta = -27 * DEG
    x = hand_y(0.98, 0.85, 73 * DEG) - Y_RETRACTED
    lever = hand_lever(0.98, 0.85, 73 * DEG)
    assert x < 0.0
    omega = 2.0 * 1e8 * -x / (1e5 * lever)         # damper force twice the spring force
    (_, d_omega, *_), d = rates(plant(g=0.0, b1=0.0, b2=0.0), theta=theta, omega=omega)
    assert d["f_stop"] == 0.0 and d_omega == 0.0
    (_, _, _, _, _), d = rates(plant(g=0.0), theta=theta, omega=0.25 * omega)   # slower: it pushes
    assert d["f_stop"] == pytest.approx(-1e8 * x - 1e5 * lever * 0.25 * omega, rel=1e-10)


def test_extended_stop():
    """A 0.3 m stroke centred on 22.5 deg ends at y = Y_MID + 0.15 m, reached near 47 deg;
    at 50 deg the piston is past it and the stop pulls back: F_stop = -k (x - L0) - c y' < 0."""
    y_retracted = Y_MID - 0.15
    x = hand_y(0.98, 0.85, 150 * DEG) - y_retracted
    lever = hand_lever(0.98, 0.85, 150 * DEG)
    assert x > 0.3
    params = plant(L0=0.3, g=0.0, b1=0.0, b2=0.0, Clm=0.0)
    (_, d_omega, d_p1, _, _), d = rates(params, theta=50 * DEG, omega=0.02, p1=50e5, p2=50e5)
    assert d["f_stop"] == pytest.approx(-1e8 * (x - 0.3) - 1e5 * lever * 0.02, rel=1e-10)
    assert d_omega == pytest.approx(d["f_stop"] * lever / C1_NOMINAL + (50e5 * 0.002 - 50e5 * 0.001) * lever / C1_NOMINAL, rel=1e-10)
    assert d["V1"] == pytest.approx(5e-4 + 0.002 * x, rel=1e-12)
    assert d["V2"] == pytest.approx(5e-4 + 0.001 * (0.3 - x), rel=1e-12)
    assert d_p1 == pytest.approx(-BETA * 0.002 * lever * 0.02 / d["V1"], rel=1e-11)
    # Leaving it fast: no pull.
    (_, _, _, _, _), d = rates(params, theta=50 * DEG, omega=-2.0 * 1e8 * (x - 0.3) / (1e5 * lever))
    assert d["f_stop"] == 0.0
    # Inside the stroke there is no stop force.
    _, d = rates(params, theta=40 * DEG, omega=1.0)
    assert d["f_stop"] == 0.0


# ---------------------------------------------------------------- cavitation floor

def test_cavitation_floor_holds_a_chamber_at_vapour_pressure():
    """Extending at the floor: p1 would fall (p1' = -beta A1 y' / V1 < 0) but stays; a chamber
    just above the floor still falls; a chamber at the floor that fills rises."""
    (_, _, d_p1, d_p2, _), _ = rates(plant(Clm=0.0), omega=0.1, p1=-1e5, p2=100e5)
    assert d_p1 == 0.0
    assert d_p2 == pytest.approx(BETA * 0.001 * LEVER_MID * 0.1 / 1e-3, rel=1e-11)
    (_, _, d_p1, _, _), _ = rates(plant(Clm=0.0), omega=0.1, p1=-0.99e5, p2=100e5)
    assert d_p1 == pytest.approx(-BETA * 0.002 * LEVER_MID * 0.1 / 1.5e-3, rel=1e-11)
    (_, _, d_p1, _, _), _ = rates(plant(Clm=0.0), omega=0.0, p1=-1e5, p2=100e5, xv=1e-3)
    assert d_p1 == pytest.approx(BETA / 1.5e-3 * KQ * math.sqrt(PS + 1e5) * 1e-3, rel=1e-11)
    # The rod side while retracting, with a floor of -0.5e5 Pa.
    (_, _, d_p1, d_p2, _), _ = rates(plant(Clm=0.0, p_vapor=-0.5e5), omega=-0.1, p1=100e5, p2=-0.5e5)
    assert d_p2 == 0.0
    assert d_p1 == pytest.approx(BETA * 0.002 * LEVER_MID * 0.1 / 1.5e-3, rel=1e-11)
    (_, _, _, d_p2, _), _ = rates(plant(Clm=0.0, p_vapor=-0.5e5), omega=-0.1, p1=100e5, p2=-0.4e5)
    assert d_p2 == pytest.approx(-BETA * 0.001 * LEVER_MID * 0.1 / 1e-3, rel=1e-11)


def test_clamp_to_floor():
    p = plant()
    assert arm_model.clamp_to_floor(p, (0.1, 0.2, -2e5, 3e5, 1e-4)) == (0.1, 0.2, -1e5, 3e5, 1e-4)
    assert arm_model.clamp_to_floor(p, (0.1, 0.2, 3e5, -3e5, 1e-4)) == (0.1, 0.2, 3e5, -1e5, 1e-4)
    assert arm_model.clamp_to_floor(p, (0.1, 0.2, -1e5, 5.0, 1e-4)) == (0.1, 0.2, -1e5, 5.0, 1e-4)
    assert arm_model.clamp_to_floor(plant(p_vapor=-5e4), (0.0, 0.0, -6e4, -7e4, 0.0)) == (0.0, 0.0, -5e4, -5e4, 0.0)


def test_a_weak_stop_still_pushes_and_never_pulls():
    """k_stop = 1 N/m: 5 cm past the retracted end the stop pushes with 0.05 N, and past the
    extended end, leaving it, a net 0.5 N outwards from the damper is cut to zero."""
    x = hand_y(0.98, 0.85, 70 * DEG) - Y_RETRACTED
    _, d = rates(plant(k_stop=1.0, c_stop=0.0), theta=-30 * DEG)
    assert d["f_stop"] == pytest.approx(-x, rel=1e-10)
    y_retracted = Y_MID - 0.15
    past = hand_y(0.98, 0.85, 150 * DEG) - y_retracted - 0.3
    lever = hand_lever(0.98, 0.85, 150 * DEG)
    leaving = -(0.5 + 1.0 * past) / (1e5 * lever)      # -k d - c y' = +0.5 N
    _, d = rates(plant(L0=0.3, k_stop=1.0), theta=50 * DEG, omega=leaving)
    assert d["f_stop"] == 0.0
    _, d = rates(plant(L0=0.3, k_stop=1.0), theta=50 * DEG, omega=0.0)
    assert d["f_stop"] == pytest.approx(-past, rel=1e-9)


def test_chamber_volume_floor_far_past_a_stop():
    """At -50 deg the piston would be 0.33 m past the retracted end: V0 + A1 x < 0, so the head
    chamber is held at V0 / 10 (a guard against NaN, docs/model.md)."""
    x = hand_y(0.98, 0.85, 50 * DEG) - Y_RETRACTED
    assert 5e-4 + 0.002 * x < 0.0
    _, d = rates(plant(), theta=-50 * DEG)
    assert d["V1"] == pytest.approx(5e-5, rel=1e-14)
    assert d["V2"] == pytest.approx(5e-4 + 0.001 * (1.0 - x), rel=1e-12)
    # Far past the extended end of a short stroke, with a (made-up) wide annulus A2 = 0.01 m2:
    # V0 + A2 (L0 - x) = 5e-4 - 0.01 * 0.074 < 0.
    _, d = rates(plant(L0=0.3, A2=0.01), theta=80 * DEG)
    assert d["V2"] == pytest.approx(5e-5, rel=1e-14)


def test_a_chamber_at_the_floor_fills_however_slowly():
    """A chamber at the floor with a tiny inflow (p1' = 0.5 Pa/s) rises; only a falling
    pressure is held."""
    xv = 0.5 * 1.5e-3 / BETA / (KQ * math.sqrt(PS + 1e5))
    (_, _, d_p1, _, _), _ = rates(plant(Clm=0.0), p1=-1e5, p2=100e5, xv=xv)
    assert d_p1 == pytest.approx(0.5, rel=1e-9)
    (_, _, _, d_p2, _), _ = rates(plant(Clm=0.0), p1=100e5, p2=-1e5, xv=-xv)
    assert d_p2 == pytest.approx(0.5 * 1.5e-3 / 1e-3, rel=1e-9)


# ---------------------------------------------------------------- entrained air

P_ATM = 101325.0  # Pa: absolute = gauge + P_ATM


def hand_beta_eff(eps, beta_oil, p_abs, n=1.0):
    """docs/model.md, "Entrained air": per unit mixture volume at atmosphere the oil is 1 - eps,
    the air eps (P_ATM / P)^(1/n); beta_eff = (oil + air) / (oil / beta_oil + air / (n P))."""
    air = eps * (P_ATM / p_abs) ** (1.0 / n)
    return (1.0 - eps + air) / ((1.0 - eps) / beta_oil + air / (n * p_abs))


def test_effective_bulk_modulus_with_one_percent_air():
    """1 % air by volume at atmosphere in oil of 1.5e9 Pa, isothermal (n = 1), at 1, 100 and
    300 bar absolute. The air at P takes 0.01 * 101325 / P of the atmospheric volume:
    1 bar:   air 0.0101325,  beta = 1.0001325 / (0.99 / 1.5e9 + 0.0101325 / 1e5) = 9.8067e6 Pa;
    100 bar: air 1.01325e-4, beta = 0.990101325 / (6.6e-10 + 1.01325e-11) = 1.47747e9 Pa;
    300 bar: air 3.3775e-5,  beta = 0.990033775 / (6.6e-10 + 1.125833e-12) = 1.49750e9 Pa."""
    beta = arm_model.make_effective_bulk_modulus(plant(beta_e=1.5e9, air_fraction=0.01))
    assert beta(1e5 - P_ATM) == pytest.approx(1.0001325 / (0.99 / 1.5e9 + 0.0101325 / 1e5), rel=1e-12)
    assert beta(1e5 - P_ATM) == pytest.approx(9.8067e6, rel=1e-4)
    assert beta(1e7 - P_ATM) == pytest.approx(0.990101325 / (0.99 / 1.5e9 + 1.01325e-4 / 1e7), rel=1e-12)
    assert beta(1e7 - P_ATM) == pytest.approx(1.47747e9, rel=1e-5)
    assert beta(3e7 - P_ATM) == pytest.approx(0.990033775 / (0.99 / 1.5e9 + 3.3775e-5 / 3e7), rel=1e-12)
    assert beta(3e7 - P_ATM) == pytest.approx(1.49750e9, rel=1e-5)
    # The paper's stiff oil loses far more to the same air: 1.3005e10 instead of 1.5e10 at 100 bar.
    stiff = arm_model.make_effective_bulk_modulus(plant(beta_e=15e9, air_fraction=0.01))
    assert stiff(1e7 - P_ATM) == pytest.approx(0.990101325 / (0.99 / 15e9 + 1.01325e-4 / 1e7), rel=1e-12)
    assert stiff(1e7 - P_ATM) == pytest.approx(1.30050e10, rel=1e-5)


def test_effective_bulk_modulus_adiabatic_air():
    """n = 1.4 at 100 bar absolute: the air shrinks less (0.01 * 0.0101325^(1/1.4) = 3.7628e-4)
    and is stiffer per volume (n P): beta = 0.99037628 / (6.6e-10 + 3.7628e-4 / 1.4e7) = 1.44185e9."""
    beta = arm_model.make_effective_bulk_modulus(plant(beta_e=1.5e9, air_fraction=0.01, air_polytropic_index=1.4))
    assert beta(1e7 - P_ATM) == pytest.approx(hand_beta_eff(0.01, 1.5e9, 1e7, n=1.4), rel=1e-12)
    assert beta(1e7 - P_ATM) == pytest.approx(1.44185e9, rel=1e-5)


def test_effective_bulk_modulus_at_and_below_the_cavitation_floor():
    """At the floor p_vapor = -1e5 Pa gauge the air is at 1325 Pa absolute: it has expanded to
    0.01 * 101325 / 1325 = 0.76472 of the atmospheric volume and beta = 1.75472 / (6.6e-10 +
    0.76472 / 1325) = 3040.3 Pa: tiny, but finite and positive. Below the floor (a trial state of
    the integrator) it stays at the floor's value."""
    beta = arm_model.make_effective_bulk_modulus(plant(beta_e=1.5e9, air_fraction=0.01))
    at_floor = (0.99 + 0.01 * P_ATM / 1325.0) / (0.99 / 1.5e9 + 0.01 * P_ATM / 1325.0 / 1325.0)
    assert beta(-1e5) == pytest.approx(at_floor, rel=1e-9)
    assert beta(-1e5) == pytest.approx(3040.3, rel=1e-4)
    assert beta(-3e5) == beta(-1e5) and beta(-1e6) == beta(-1e5)
    # A floor of -0.5e5 Pa: the air is at 51325 Pa absolute there.
    beta = arm_model.make_effective_bulk_modulus(plant(beta_e=1.5e9, air_fraction=0.01, p_vapor=-0.5e5))
    assert beta(-0.8e5) == pytest.approx(hand_beta_eff(0.01, 1.5e9, 51325.0), rel=1e-12)


def test_no_air_leaves_the_oils_bulk_modulus():
    """air_fraction = 0 (the default): no pressure dependence at all, beta_e in every chamber."""
    assert arm_model.make_effective_bulk_modulus(plant()) is None
    (_, _, d_p1, d_p2, _), _ = rates(plant(air_fraction=0.0), p1=1e5, p2=300e5)
    assert d_p1 == pytest.approx(BETA * 2e-12 * 299e5 / 1.5e-3, rel=1e-11)
    assert d_p2 == pytest.approx(-BETA * 2e-12 * 299e5 / 1e-3, rel=1e-11)


def test_each_chamber_uses_the_bulk_modulus_at_its_own_pressure():
    """Mid-stroke, at rest, valve closed, 1 % air in oil of 1.5e9 Pa: p1 at 100 bar and p2 at
    300 bar absolute, so the leakage 2e-12 * 2e7 = 4e-5 m3/s flows from 2 to 1 and
    p1' = beta(100 bar) 4e-5 / 1.5e-3, p2' = -beta(300 bar) 4e-5 / 1e-3."""
    params = plant(beta_e=1.5e9, air_fraction=0.01)
    (_, _, d_p1, d_p2, _), _ = rates(params, p1=1e7 - P_ATM, p2=3e7 - P_ATM)
    assert d_p1 == pytest.approx(1.47747e9 * 4e-5 / 1.5e-3, rel=1e-5)      # 3.940e7 Pa/s
    assert d_p2 == pytest.approx(-1.49750e9 * 4e-5 / 1e-3, rel=1e-5)       # -5.990e7 Pa/s
    assert d_p1 == pytest.approx(hand_beta_eff(0.01, 1.5e9, 1e7) * 4e-5 / 1.5e-3, rel=1e-11)
    assert d_p2 == pytest.approx(-hand_beta_eff(0.01, 1.5e9, 3e7) * 4e-5 / 1e-3, rel=1e-11)
    # Swapped pressures swap the moduli (each chamber its own pressure, not a shared one).
    (_, _, d_p1, d_p2, _), _ = rates(params, p1=3e7 - P_ATM, p2=1e7 - P_ATM)
    assert d_p1 == pytest.approx(-hand_beta_eff(0.01, 1.5e9, 3e7) * 4e-5 / 1.5e-3, rel=1e-11)
    assert d_p2 == pytest.approx(hand_beta_eff(0.01, 1.5e9, 1e7) * 4e-5 / 1e-3, rel=1e-11)


def test_entrained_air_softens_the_piston_motion_term():
    """Extending at 0.1 rad/s, Clm = 0, both chambers at 1 bar absolute with 1 % air: the
    motion term of eq. (12) is scaled by beta(1 bar) = 9.8067e6 Pa instead of 15e9."""
    y_dot = LEVER_MID * 0.1
    (_, _, d_p1, d_p2, _), _ = rates(plant(Clm=0.0, air_fraction=0.01), omega=0.1, p1=1e5 - P_ATM, p2=1e5 - P_ATM)
    beta_1bar = hand_beta_eff(0.01, BETA, 1e5)
    assert beta_1bar == pytest.approx(1.0001325 / (0.99 / 15e9 + 0.0101325 / 1e5), rel=1e-12)  # 9.8641e6 Pa
    assert d_p1 == pytest.approx(-beta_1bar * 0.002 * y_dot / 1.5e-3, rel=1e-11)
    assert d_p2 == pytest.approx(+beta_1bar * 0.001 * y_dot / 1e-3, rel=1e-11)


# ---------------------------------------------------------------- pressure relief



def test_relief_valve_is_closed_up_to_its_setting():
    """At rest, valve closed, no leakage: no pressure moves at or below the setting."""
    for p in (300e5, P_RELIEF):
        (_, _, d_p1, d_p2, _), d = rates(plant(Clm=0.0), p1=p, p2=p)
        assert (d_p1, d_p2, d["q_relief"]) == (0.0, 0.0, 0.0)
    # Half a pascal above it, it opens: q = 0.5 * 7.46874e-9 = 3.73437e-9 m3/s,
    # p1' = -15e9 / 1.5e-3 * 3.73437e-9 = -37343.7 Pa/s, p2' = -15e9 / 1e-3 * 3.73437e-9 = -56015.6 Pa/s.
    (_, _, d_p1, d_p2, _), d = rates(plant(Clm=0.0), p1=P_RELIEF + 0.5, p2=P_RELIEF + 0.5)
    assert d_p1 == pytest.approx(-37343.7, rel=1e-5) and d_p2 == pytest.approx(-56015.6, rel=1e-5)
    assert d["q_relief"] == pytest.approx(2 * 3.73437e-9, rel=1e-5)


def test_relief_valve_flow_above_its_setting():
    """p1 = 360 bar: q = 7.46874e-9 (360e5 - 346.5e5) = 1.008280e-2 m3/s to tank, p1' = -15e9 /
    1.5e-3 * 1.008280e-2 = -1.008280e11 Pa/s; p2 = 400 bar: q = 7.46874e-9 * 53.5e5 = 3.995776e-2
    m3/s, p2' = -15e9 / 1e-3 * 3.995776e-2 = -5.993664e11 Pa/s. q_relief is the sum of both."""
    (_, _, d_p1, d_p2, _), d = rates(plant(Clm=0.0), p1=360e5, p2=100e5)
    assert d_p1 == pytest.approx(-1.008280e11, rel=1e-6) and d_p2 == 0.0
    assert d["q_relief"] == pytest.approx(1.008280e-2, rel=1e-6)
    (_, _, d_p1, d_p2, _), d = rates(plant(Clm=0.0), p1=100e5, p2=400e5)
    assert d_p1 == 0.0 and d_p2 == pytest.approx(-5.993664e11, rel=1e-6)
    (_, _, d_p1, d_p2, _), d = rates(plant(Clm=0.0), p1=360e5, p2=400e5)
    assert d["q_relief"] == pytest.approx(1.008280e-2 + 3.995776e-2, rel=1e-6)
    assert (d_p1, d_p2) == pytest.approx((-1.008280e11, -5.993664e11), rel=1e-6)


def test_relief_setting_follows_supply_and_tank_and_the_gain_its_sizing():
    """Ps = 250 bar, Pr = 10 bar, relief_ratio = 1.2: the setting is 10e5 + 1.2 * 240e5 = 298e5 Pa,
    above Ps (a fixed gauge setting would have had to be moved by hand). relief_capacity = 0.5:
    the sizing flow is 3 kq K_I 200 sqrt(240e5) = 3 * 1.537e-5 * 0.1 * 4898.979 = 2.258919e-2 m3/s,
    half of it at 10 % of 288e5 Pa: k = 1.129460e-2 / 28.8e5 = 3.921735e-9 m3/(s.Pa). At p2 = 320
    bar, q = 3.921735e-9 * 22e5 = 8.627817e-3 m3/s and p2' = -15e9 / 1e-3 * q = -1.294173e11 Pa/s;
    at 297 bar (above Ps, below the setting) nothing; with relief_capacity = 0 no relief at all."""
    params = plant(Clm=0.0, Ps=250e5, Pr=10e5, relief_ratio=1.2, relief_capacity=0.5)
    assert arm_model.relief_setting(params) == pytest.approx(298e5, rel=1e-15)
    assert arm_model.relief_gain(params) == pytest.approx(3.921735e-9, rel=1e-6)
    (_, _, _, d_p2, _), d = rates(params, p1=10e5, p2=320e5)
    assert d_p2 == pytest.approx(-1.294173e11, rel=1e-6) and d["q_relief"] == pytest.approx(8.627817e-3, rel=1e-6)
    (_, _, _, d_p2, _), d = rates(params, p1=10e5, p2=297e5)
    assert d_p2 == 0.0 and d["q_relief"] == 0.0
    (_, _, _, d_p2, _), d = rates(plant(Clm=0.0, relief_capacity=0.0), p2=400e5)
    assert d_p2 == 0.0 and d["q_relief"] == 0.0


def test_relief_adds_to_the_other_flows_and_sees_the_air():
    """All of eq. (12) plus the relief outflow, with the valve open and the arm moving; with
    1 % air the relieving chamber's modulus is beta(p) at its own pressure."""
    omega, xv, p1, p2 = -0.05, 1.5e-3, 120e5, 380e5
    q1 = KQ * math.sqrt(PS - p1) * xv
    q2 = KQ * math.sqrt(p2) * xv
    y_dot = LEVER_MID * omega
    leak = 2e-12 * (p1 - p2)
    relief2 = K_RELIEF * (p2 - P_RELIEF)                     # 2.50140e-2 m3/s
    (_, _, d_p1, d_p2, _), _ = rates(plant(), omega=omega, p1=p1, p2=p2, xv=xv)
    assert d_p1 == pytest.approx(BETA / 1.5e-3 * (q1 - 0.002 * y_dot - leak), rel=1e-11)
    assert d_p2 == pytest.approx(BETA / 1e-3 * (0.001 * y_dot - q2 + leak - relief2), rel=1e-11)
    (_, _, d_p1, d_p2, _), _ = rates(plant(air_fraction=0.01), omega=omega, p1=p1, p2=p2, xv=xv)
    assert d_p2 == pytest.approx(hand_beta_eff(0.01, BETA, p2 + P_ATM) / 1e-3 * (0.001 * y_dot - q2 + leak - relief2), rel=1e-11)
    assert d_p1 == pytest.approx(hand_beta_eff(0.01, BETA, p1 + P_ATM) / 1.5e-3 * (q1 - 0.002 * y_dot - leak), rel=1e-11)


def test_relief_holds_a_blocked_chamber_near_its_setting():
    """Integrated: the head chamber starts at 400 bar with the valve closed and no leakage, the
    arm held still by a huge payload (M = 1e9 kg, g = 0, at mid-stroke). Only the relief valve
    moves p1: p1' = -(beta / V1) k_relief (p1 - p_relief), so p1 - p_relief = 53.5e5 Pa decays
    with the time constant V1 / (beta k_relief) = 1.5e-3 / (15e9 * 7.46874e-9) = 13.39 us."""
    from plant_fmu.arm_integration import ArmIntegrator

    params = plant(Clm=0.0, g=0.0, M=1e9, b1=0.0, b2=0.0, theta0=22.5 * DEG, p1_0=400e5, p2_0=0.0)
    arm = ArmIntegrator(params, rtol=1e-10)
    arm.advance(2e-5, 0.0, 0.0)
    tau = 13.3891e-6
    assert arm.state[2] == pytest.approx(P_RELIEF + 53.5e5 * math.exp(-2e-5 / tau), rel=1e-6)
