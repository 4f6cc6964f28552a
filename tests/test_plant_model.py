"""The plant's pure equations and integrators (plant_fmu.arm_model, arm_integration)."""
import math
import random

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
                                        ("theta0", math.radians(-60)), ("kq", math.nan), ("K_I", math.inf),
                                        ("air_fraction", -0.01), ("air_polytropic_index", 0.0), ("relief_capacity", -0.1),
                                        ("relief_ratio", math.nan), ("relief_ratio", 0.0)])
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


@pytest.mark.parametrize("changes,name,message", [
    ({"Ps": 0.0}, "Ps", "Ps = 0.0: supply pressure must exceed tank pressure Pr = 0.0"),
    ({"Pr": 2e5, "Ps": 2e5, "p_vapor": -1e5}, "Ps", "Ps = 200000.0: supply pressure must exceed tank pressure Pr = 200000.0"),
    ({"p_vapor": 1e4}, "p_vapor", "p_vapor = 10000.0: cavitation floor must not exceed tank pressure Pr = 0.0"),
    ({"p1_0": -2e5}, "p1_0", "p1_0 = -200000.0: is below the cavitation floor p_vapor = -100000.0 Pa"),
    ({"p2_0": -1.5e5}, "p2_0", "p2_0 = -150000.0: is below the cavitation floor p_vapor = -100000.0 Pa"),
    ({"theta0": math.radians(-60)}, "theta0",
     "theta0 = -1.0471975511965976: puts the piston at x = -0.467921 m, outside the stroke [0, 1.0] m"),
    ({"air_fraction": 1.0}, "air_fraction", "air_fraction = 1.0: must be below 1 (it is the air's share of the oil's volume)"),
    ({"air_fraction": 0.01, "p_vapor": -101325.0, "p1_0": 0.0, "p2_0": 0.0}, "p_vapor",
     "p_vapor = -101325.0: must be above absolute vacuum (-101325.0 Pa gauge) when air_fraction > 0: "
     "the entrained air's bulk modulus is its absolute pressure"),
])
def test_cross_parameter_checks_name_the_variable_value_and_reason(changes, name, message):
    with pytest.raises(ParameterError) as info:
        arm_model.validate_parameters(nominal(**changes))
    assert (info.value.name, str(info.value)) == (name, message)
    assert info.value.value == changes[name]


def test_retracted_length_must_be_positive():
    """A 4 m stroke centred on 22.5 deg (y = 1.6056 m there) would start at y = -0.394 m."""
    with pytest.raises(ParameterError) as info:
        arm_model.validate_parameters(nominal(L0=4.0))
    assert info.value.name == "theta_mid_stroke" and info.value.value == math.radians(22.5)
    assert str(info.value).startswith(f"theta_mid_stroke = {math.radians(22.5)!r}: places the retracted cylinder length at -0.3943")
    assert str(info.value).endswith(" m, which is not positive")
    y_mid = arm_model.cylinder_length(nominal(), math.radians(22.5))
    with pytest.raises(ParameterError, match="theta_mid_stroke"):  # exactly zero is not positive either
        arm_model.validate_parameters(nominal(L0=2.0 * y_mid))
    arm_model.validate_parameters(nominal(L0=1.4))  # y_retracted = 0.906 m: a valid, shorter geometry


def test_boundaries_that_are_accepted():
    """Equality is allowed where the model allows it: the floor at tank pressure, an initial
    pressure at the floor, the piston starting exactly at either end of its stroke."""
    arm_model.validate_parameters(nominal(p_vapor=0.0))
    arm_model.validate_parameters(nominal(p1_0=-1e5, p2_0=-1e5))
    # Air at the default floor (1325 Pa absolute), pure oil with the floor at absolute zero or
    # below (nothing then needs an absolute pressure), a relief set below the supply, no relief.
    arm_model.validate_parameters(nominal(air_fraction=0.01))
    arm_model.validate_parameters(nominal(air_fraction=0.0, p_vapor=-2e5))
    arm_model.validate_parameters(nominal(relief_ratio=0.3, relief_capacity=0.0))
    params = nominal()
    y_mid = arm_model.cylinder_length(params, params["theta_mid_stroke"])
    y_15 = arm_model.cylinder_length(params, math.radians(15))
    at_retracted_end = nominal(L0=2.0 * (y_mid - y_15))
    assert arm_model.piston_position(at_retracted_end, math.radians(15)) == 0.0
    arm_model.validate_parameters(at_retracted_end)
    y_40 = arm_model.cylinder_length(params, math.radians(40))
    at_extended_end = nominal(theta0=math.radians(40), L0=2.0 * (y_40 - y_mid))
    assert arm_model.piston_position(at_extended_end, math.radians(40)) == at_extended_end["L0"]
    arm_model.validate_parameters(at_extended_end)
    # The stroke is L0 (here 1.4 m), not the base distance l0 = 0.85 m: x0 = 0.905 m is inside.
    long_stroke = nominal(L0=1.4, theta0=math.radians(60))
    assert 0.85 < arm_model.piston_position(long_stroke, math.radians(60)) < 1.4
    arm_model.validate_parameters(long_stroke)


def test_unknown_solver_is_rejected_by_name():
    with pytest.raises(ValueError) as info:
        ArmIntegrator(nominal(), solver="euler")
    assert str(info.value) == "solver = 'euler': must be one of dopri5, rk4"


def test_integrator_bookkeeping():
    """The step counters add up the integrator's own counts; the first step guess is 0.1 ms."""
    from plant_fmu import arm_integration, ode_solvers

    params = nominal()
    arm = ArmIntegrator(params)
    assert (arm.internal_steps, arm.rejected_steps, arm.h_next) == (0, 0, 1e-4)
    f = arm_model.make_derivatives(params)
    state, h_next, accepted, rejected, total = arm_model.initial_state(params), 1e-4, 0, 0, [0, 0]
    for current in (40.0, -40.0):
        state, h_next, accepted, rejected = ode_solvers.dopri5(
            f, state, 0.005, 1e-6, arm_integration.ERROR_FLOORS, h_next, post_step=lambda s: arm_model.clamp_to_floor(params, s), args=(current, 0.0))
        total = [total[0] + accepted, total[1] + rejected]
        arm.advance(0.005, current, 0.0)
        assert arm.state == state and arm.h_next == h_next
    assert [arm.internal_steps, arm.rejected_steps] == total and total[1] > 0
    rk = ArmIntegrator(params, solver="rk4", rk4_substeps=3)
    rk.advance(0.005, 1.0, 0.0)
    rk.advance(0.005, 1.0, 0.0)
    assert (rk.internal_steps, rk.rejected_steps) == (6, 0)


@pytest.mark.parametrize("solver", ["dopri5", "rk4"])
def test_integrator_clamps_pressures_to_the_floor_after_each_step(solver):
    """A state below the floor (as a step can overshoot to) is lifted back onto it."""
    params = nominal()
    for below in ((-3e5, 1e7), (1e7, -3e5)):
        arm = ArmIntegrator(params, solver=solver)
        arm.state = (0.3, 0.0) + below + (0.0,)
        arm.advance(1e-6, 0.0, 0.0)
        assert min(arm.state[2], arm.state[3]) == params["p_vapor"]


def test_clamp_returns_the_same_state_when_nothing_is_below_the_floor():
    """Identity matters: dopri5 reuses its last stage (FSAL) only when post_step returns the
    very state it was given; a state exactly on the floor needs no clamp either."""
    params = nominal()
    state = (0.3, 0.0, -1e5, -1e5, 0.0)
    assert arm_model.clamp_to_floor(params, state) is state
    assert ArmIntegrator(params)._clamp(state) is state


def test_outputs_are_the_state_and_the_derived_quantities():
    params = nominal()
    arm = ArmIntegrator(params)
    arm.advance(0.005, 3.0, 10.0)
    out = arm.outputs(3.0, 10.0)
    assert [out[name] for name in ("theta", "omega", "p1", "p2", "x_spool")] == list(arm.state)
    assert set(out) == {"theta", "omega", "p1", "p2", "x_spool", "y_cyl", "x_cyl", "lever", "q1", "q2", "force",
                        "p_load", "V1", "V2", "friction", "f_stop", "q_relief"}
    theta, _, p1, p2, x_spool = arm.state
    assert out["force"] == pytest.approx(p1 * 0.002 - p2 * 0.001, rel=1e-14)
    assert out["q1"] == pytest.approx(1.537e-5 * math.sqrt(315e5 - p1) * x_spool, rel=1e-12)
    assert out["x_cyl"] == pytest.approx(arm_model.piston_position(params, theta), rel=1e-14)


def test_published_quantities_equal_the_derivatives_details_bit_for_bit():
    """The plant publishes y_cyl .. f_stop from make_published_quantities, not from the
    right-hand side's details: the two must give the same floats at every kind of state (both
    end stops, moving in and out of them, spool either way, pressures inside, near and beyond
    the laminar band, outside [Pr, Ps] and past the relief setting p_relief = 346.5e5 Pa)."""
    checked, stops, relieving = 0, set(), set()
    for params in (nominal(), nominal(L0=0.4)):  # the nominal stroke is never overrun by geometry alone
        f = arm_model.make_derivatives(params)
        published = arm_model.make_published_quantities(params)
        states = []
        for theta_deg in (-60.0, -25.0, -5.0, 0.0, 15.0, 40.0, 75.0, 110.0, 200.0):
            for omega in (-0.7, 0.0, 0.3):
                for p1 in (-1e5, 0.0, 100.0, 150e5, 315e5 - 50.0, 320e5, 346.5e5, 400e5):
                    for p2 in (-2e5, 30.0, 80e5, 315e5, 360e5):
                        for xv in (-2e-3, 0.0, 1e-4):
                            states.append((math.radians(theta_deg), omega, p1, p2, xv))
        rng = random.Random(11)  # and states anywhere in and around the stroke, where rounding differs
        states += [(rng.uniform(-1.5, 3.5), rng.uniform(-2.0, 2.0), rng.uniform(-1e5, 400e5),
                    rng.uniform(-1e5, 400e5), rng.uniform(-3e-3, 3e-3)) for _ in range(5000)]
        for state in states:
            _, details = f(state, 1.0, 5.0, details=True)
            expected = tuple(details[name] for name in arm_model.PUBLISHED_QUANTITIES)
            got = published(state)
            assert got == expected, (state, got, expected)
            checked += 1
            stops.add((details["x_cyl"] < 0.0, details["x_cyl"] > params["L0"]))
            relieving.add(details["q_relief"] > 0.0)
    assert checked == 2 * (9 * 3 * 8 * 5 * 3 + 5000) and relieving == {True, False} and stops == {(True, False), (False, False), (False, True)}
