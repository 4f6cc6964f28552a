"""The plant's pure equations and integrators (plant_fmu.arm_model, arm_integration)."""
import math

import numpy as np

import pytest

from plant_fmu import arm_model
from plant_fmu.arm_integration import ArmIntegrator
from slave_support.specs import ParameterError


def nominal(**changes):
    params = arm_model.default_parameters()
    params.update(changes)
    return params


def balancing_pressures(params, theta, p2=150e5):
    """p1 for which the cylinder torque balances gravity at theta with the arm at rest."""
    C1, C2 = arm_model.inertia_and_gravity(params)
    lever = arm_model.cylinder_lever(params, theta)
    force = C2 * math.cos(theta) / lever
    return (force + p2 * params["A2"]) / params["A1"], p2


def test_lever_matches_finite_difference():
    params = nominal()
    for theta in (-0.2, 0.1, 0.4, 0.9, 1.2):
        h = 1e-6
        fd = (arm_model.cylinder_length(params, theta + h) - arm_model.cylinder_length(params, theta - h)) / (2 * h)
        assert arm_model.cylinder_lever(params, theta) == pytest.approx(fd, rel=1e-8, abs=1e-10)
        fd2 = (arm_model.cylinder_lever(params, theta + h) - arm_model.cylinder_lever(params, theta - h)) / (2 * h)
        assert arm_model.cylinder_lever_derivative(params, theta) == pytest.approx(fd2, rel=1e-6, abs=1e-9)


def test_static_equilibrium_stays_still():
    theta0 = math.radians(15)
    params = nominal(Clm=0.0, b1=0.0)
    p1, p2 = balancing_pressures(params, theta0)
    params.update(theta0=theta0, p1_0=p1, p2_0=p2)
    arm = ArmIntegrator(params, rtol=1e-10)
    for _ in range(200):
        arm.advance(0.005, 0.0, 0.0)
    theta, omega, q1, q2, xv = arm.state
    assert abs(theta - theta0) < 1e-9
    assert abs(omega) < 1e-8
    assert abs(q1 - p1) < 1.0 and abs(q2 - p2) < 1.0


def test_unbalanced_arm_rings_on_the_oil_column():
    """The same arm with 1 % too little head pressure must move (so the test above can fail),
    and exactly as the oil column's spring says, worked out by hand at 15 deg:
    k_h = beta (A1^2 / V1 + A2^2 / V2) = 5.77e7 N/m, K = k_h lever^2 = 1.38e7 N.m/rad; the missing
    0.01 p1 A1 moves the equilibrium by d = -0.01 p1 A1 lever / K = -5.76e-6 rad, and the arm,
    released at rest, swings undamped between 0 and 2 d at omega_h = sqrt(K / C1) = 346 rad/s.
    Measured: peak 0.9998 x 2 d, half period 9.05 ms for 9.07 ms. A 1 % bound on each: a bulk
    modulus, area, volume or inertia error of a few per cent moves one of them out."""
    theta0 = math.radians(15)
    params = nominal(Clm=0.0, b1=0.0)
    p1, p2 = balancing_pressures(params, theta0)
    params.update(theta0=theta0, p1_0=0.99 * p1, p2_0=p2)
    phase = theta0 + math.radians(100)
    y = math.sqrt(0.98 ** 2 + 0.85 ** 2 - 2 * 0.98 * 0.85 * math.cos(phase))
    lever = 0.98 * 0.85 * math.sin(phase) / y
    y_mid = math.sqrt(0.98 ** 2 + 0.85 ** 2 - 2 * 0.98 * 0.85 * math.cos(math.radians(122.5)))
    x = y - (y_mid - 0.5)
    V1, V2 = 5e-4 + 0.002 * x, 5e-4 + 0.001 * (1.0 - x)
    K = 15e9 * (0.002 ** 2 / V1 + 0.001 ** 2 / V2) * lever ** 2
    shift = -0.01 * p1 * 0.002 * lever / K
    omega_h = math.sqrt(K / ((22 + 20 / 3) * 2.0 ** 2))
    arm = ArmIntegrator(params, rtol=1e-10)
    dt = 0.00025
    swing = [0.0]
    for _ in range(200):  # 50 ms, about three periods
        arm.advance(dt, 0.0, 0.0)
        swing.append(arm.state[0] - theta0)
    swing = np.array(swing)
    assert min(swing) == pytest.approx(2 * shift, rel=0.01)
    assert max(swing) <= 0.01 * abs(shift)
    crossings = np.nonzero(np.diff(np.sign(swing - shift)))[0] * dt
    half_period = (crossings[-1] - crossings[0]) / (len(crossings) - 1)
    assert half_period == pytest.approx(math.pi / omega_h, rel=0.01)


def test_chamber_mass_balance_with_valve_closed():
    """With no valve flow and no leakage, the oil mass in each chamber is constant:
    V(p) * rho(p) with rho ~ exp(p / beta) -> d/dt [V exp(p/beta)] = 0, i.e. beta ln-term; for the
    linear model used, V dp/beta + dV = 0 exactly, so V1 (1 + p1/beta) drifts only at 2nd order."""
    params = nominal(Clm=0.0, b1=0.0, p1_0=150e5, p2_0=100e5)
    arm = ArmIntegrator(params, rtol=1e-11)
    beta = params["beta_e"]

    def invariants():
        theta, _, p1, p2, _ = arm.state
        x = arm_model.piston_position(params, theta)
        V1, V2 = arm_model.chamber_volumes(params, x)
        # dp = -beta dV / V  =>  ln V + p / beta is conserved.
        return math.log(V1) + p1 / beta, math.log(V2) + p2 / beta

    before = invariants()
    moved = 0.0
    for _ in range(100):
        arm.advance(0.005, 0.0, 0.0)
        moved = max(moved, abs(arm.state[0] - params["theta0"]))
    after = invariants()
    assert moved > 1e-4  # the arm really moved, so volumes changed
    assert after[0] == pytest.approx(before[0], abs=1e-9)
    assert after[1] == pytest.approx(before[1], abs=1e-9)


@pytest.mark.parametrize("name,value", [("m", -1.0), ("M", -0.1), ("L", 0.0), ("A1", 0.0), ("V0", -1e-4),
                                        ("beta_e", 0.0), ("tau_v", 0.0), ("Ps", 0.0), ("L0", -1.0),
                                        ("theta0", math.radians(-60)), ("kq", math.nan), ("K_I", math.inf)])
def test_non_physical_parameters_are_rejected(name, value):
    params = nominal(**{name: value})
    with pytest.raises(ParameterError) as info:
        arm_model.validate_parameters(params)
    assert info.value.name == name


def test_end_stop_keeps_volumes_positive():
    """Drive the arm hard towards x = 0: no NaN, the stop force appears, and the head chamber
    is compressed below V0 only by the stop's compliance (about F / k_stop, far from zero)."""
    params = nominal(theta0=math.radians(-20))
    arm = ArmIntegrator(params)
    for _ in range(400):
        arm.advance(0.005, -200.0, 0.0)
        assert all(map(math.isfinite, arm.state))
    out = arm.outputs(-200.0, 0.0)
    assert out["x_cyl"] < 0.0  # pressed into the stop
    assert out["f_stop"] > 0.0
    assert out["V1"] == pytest.approx(params["V0"] + params["A1"] * out["x_cyl"], rel=1e-12)
    assert 0.99 * params["V0"] < out["V1"] < params["V0"]
    assert out["V2"] > params["V0"]


def test_cavitation_floor_holds():
    params = nominal(theta0=math.radians(20))
    arm = ArmIntegrator(params)
    low = math.inf
    for _ in range(200):
        arm.advance(0.005, 100.0, 0.0)
        low = min(low, arm.state[2], arm.state[3])
    # The floor is reached (measured: exactly p_vapor) and never passed.
    assert low == pytest.approx(params["p_vapor"], abs=1e-6)


def test_rk4_option_matches_dopri_when_substepped():
    params = nominal()
    a = ArmIntegrator(params, solver="rk4", rk4_substeps=50)
    b = ArmIntegrator(params, rtol=1e-10)
    for _ in range(100):
        a.advance(0.005, 2.0, 0.0)
        b.advance(0.005, 2.0, 0.0)
    # Measured 9.9e-12 rad: RK4's error at 1e-4 s steps. A wrong stage weight makes RK4 first
    # or second order and moves this by orders of magnitude.
    assert a.state[0] == pytest.approx(b.state[0], abs=1e-9)
