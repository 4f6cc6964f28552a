"""The plant's default integrator against a tight scipy solution of the same equations, in closed
loop with the paper's controller (the pure law stands in for the controller FMU), 5 ms period."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from controller_fmu import sliding_mode_law
from controller_fmu.controller_interface import SampledController
from plant_fmu import arm_model
from plant_fmu.arm_integration import ArmIntegrator
from trajectory_fmu import trajectory_shapes

TC = 0.005
ATOL = np.array([1e-12, 1e-11, 1e-3, 1e-3, 1e-15])


# The loop this test integrates: the SMC with the gains, the acceleration model and the timing it
# had before issue 10, under which the paper's sine has no cavitation (a loop that reaches the
# cavitation floor lets the default solver differ from scipy by 2.4e-5 rad: that measures the
# non-smooth event, not the integrator). Pinned so that the bounds below keep their meaning.
LOOP_WITHOUT_CAVITATION = {"w1": 50.0, "w2": 625.0, "w3": 7.6e-6, "lam": 200.0, "phi": 100.0, "tau_obs": 0.0,
                           "accel_model": "pressure", "startup": "none"}


def closed_loop(advance, state0, stop_time):
    params = sliding_mode_law.default_parameters()
    params.update(LOOP_WITHOUT_CAVITATION)
    law = sliding_mode_law.SlidingModeController(params, TC)
    ctrl = SampledController(law, 200.0, "measured", "same_instant")
    ref = trajectory_shapes.make_reference(trajectory_shapes.default_parameters())  # the paper's sine
    state = state0
    thetas = [state[0]]
    for k in range(int(round(stop_time / TC))):
        r = ref(k * TC)
        i, _ = ctrl.command(r, *state[:4])
        ctrl.advance(r, *state[:4])
        state = advance(state, i)
        thetas.append(state[0])
    return np.array(thetas)


def scipy_reference(params, stop_time, method="LSODA"):
    f = arm_model.make_derivatives(params)

    def advance(state, i):
        sol = solve_ivp(lambda t, y: f(tuple(y), i, 0.0), (0.0, TC), state, method=method, rtol=1e-10, atol=ATOL)
        assert sol.success
        return tuple(sol.y[:, -1])

    return closed_loop(advance, arm_model.initial_state(params), stop_time)


def ours(params, stop_time, **solver):
    arm = ArmIntegrator(params, **solver)

    def advance(state, i):
        arm.state = state
        return arm.advance(TC, i, 0.0)

    return closed_loop(advance, arm.state, stop_time)


@pytest.mark.parametrize("stop_time", [pytest.param(2.0, id="2s"), pytest.param(10.0, id="10s", marks=pytest.mark.slow)])
def test_default_solver_within_1e6_rad_of_scipy(stop_time):
    params = arm_model.default_parameters()
    reference = scipy_reference(params, stop_time)
    default = ours(params, stop_time)
    error = np.max(np.abs(default - reference))
    # The requirement is 1e-6 rad (docs/model.md). Measured: 1.25e-8 rad (2 s), 1.4e-8 (10 s).
    # The bound sits 4 times above that: a decade of lost accuracy (rtol 1e-5 instead of 1e-6,
    # measured 1.3e-7 rad) fails it, while the requirement alone would let it pass.
    assert error < 5e-8, f"max |theta - theta_scipy| = {error:.3g} rad"


def test_paper_rk4_is_measurably_worse():
    """The paper's plain RK4 at the 5 ms period: reported in docs/model.md; it must differ, by
    as much as measured: over 1 s it was 0.045 rad off with the relief sized for 10 mA, and since
    issue 24's relief (sized for 200 mA) it diverges before 1 s (its state overflows into a math
    domain error at 0.63 s). An rk4 option that quietly substeps (5 substeps: 4.6e-6 rad over
    10 s, docs/model.md) or falls back on dopri5 (1e-8 rad) fails the 0.02 rad bound."""
    params = arm_model.default_parameters()
    reference = scipy_reference(params, 1.0)
    try:
        with np.errstate(all="ignore"):
            rk4 = ours(params, 1.0, solver="rk4")
        error = np.nanmax(np.abs(rk4 - reference)) if np.all(np.isfinite(rk4)) else math.inf
    except (ValueError, OverflowError):  # cos(inf) of a diverged state: the integration failed
        error = math.inf
    assert error > 0.02, f"max |theta - theta_scipy| = {error:.3g} rad"
