"""The plant's integrators against independent references (issue 14): RK4's and Dormand-Prince's
steps against a plain Butcher-tableau stepper with the published coefficients (Hairer, Norsett &
Wanner, Solving ODEs I, table 5.2, typed here anew), the step-size control against its formula,
and the failure paths."""
import math

import pytest

from plant_fmu.ode_solvers import StepFailure, dopri5, rk4

# Dormand-Prince 5(4): stage matrix, 5th-order weights (also the 7th stage: FSAL) and the
# embedded 4th-order weights.
DP_A = [
    [],
    [1 / 5],
    [3 / 40, 9 / 40],
    [44 / 45, -56 / 15, 32 / 9],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
    [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
]
DP_B = [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0]
DP_B_HAT = [5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40]
RK4_A = [[], [0.5], [0.0, 0.5], [0.0, 0.0, 1.0]]
RK4_B = [1 / 6, 1 / 3, 1 / 3, 1 / 6]


def tableau_step(f, y, h, A, b, args=()):
    """One explicit Runge-Kutta step from a Butcher tableau; returns (y_new, stages)."""
    stages = []
    for row in A:
        point = [yi + h * sum(a * k[i] for a, k in zip(row, stages)) for i, yi in enumerate(y)]
        stages.append(f(point, *args))
    return [yi + h * sum(bj * k[i] for bj, k in zip(b, stages)) for i, yi in enumerate(y)], stages


def coupled(y, gain=1.0):
    """A nonlinear, fully coupled five-state right-hand side (every stage weight matters)."""
    y0, y1, y2, y3, y4 = y
    return (y1, -gain * math.sin(y0) - 0.1 * y1, -y2 * y2 + 0.3 * y4, y3 * y4 - y0, math.cos(y0) + 0.2 * y3)


Y0 = (0.4, -0.3, 1.2, 0.7, -0.5)
SCALE = (1.0, 1.0, 1.0, 1.0, 1.0)


def test_rk4_step_is_the_classical_tableau():
    h = 0.1
    expected, _ = tableau_step(coupled, Y0, h, RK4_A, RK4_B, args=(2.0,))
    assert rk4(coupled, Y0, h, args=(2.0,)) == pytest.approx(expected, rel=1e-14, abs=1e-15)


def test_rk4_substeps_and_post_step():
    """n substeps are n steps of h / n; post_step is applied after each of them."""
    y = list(Y0)
    for _ in range(4):
        y, _ = tableau_step(coupled, y, 0.05, RK4_A, RK4_B)
        y[2] = min(y[2], 1.0)
    calls = []

    def cap(state):
        calls.append(state)
        return state[:2] + (min(state[2], 1.0),) + state[3:]

    got = rk4(coupled, Y0, 0.2, substeps=4, post_step=cap)
    assert len(calls) == 4
    assert got == pytest.approx(y, rel=1e-14, abs=1e-15)


def test_rk4_on_a_linear_equation_is_the_taylor_polynomial():
    """y' = lambda y: one step multiplies by 1 + z + z^2/2 + z^3/6 + z^4/24, z = lambda h."""
    lambdas = (-1.0, -3.0, 0.5, 2.0, -0.2)
    h = 0.3
    got = rk4(lambda y: tuple(l * v for l, v in zip(lambdas, y)), (1.0,) * 5, h)
    for value, lam in zip(got, lambdas):
        z = lam * h
        assert value == pytest.approx(1 + z + z * z / 2 + z ** 3 / 6 + z ** 4 / 24, rel=1e-14)


def single_step(h, rtol, h_try=None, post_step=None):
    return dopri5(coupled, Y0, h, rtol, SCALE, h if h_try is None else h_try, post_step=post_step)


def test_dopri5_step_is_the_dormand_prince_tableau():
    """A step accepted at once (loose rtol) is the 5th-order solution of the tableau."""
    h = 0.05
    expected, _ = tableau_step(coupled, Y0, h, DP_A, DP_B)
    y, h_next, accepted, rejected = single_step(h, rtol=1.0)
    assert (accepted, rejected) == (1, 0)
    assert y == pytest.approx(expected, rel=1e-14, abs=1e-16)
    assert h_next == pytest.approx(5.0 * h, rel=1e-14)  # tiny error: the growth cap of 5


def embedded_error(h, scale=SCALE):
    """max_i |y5_i - y4_i| / (scale_i + |y5_i|), the tableau's own error estimate (rtol = 1);
    y5 - y4 = h sum (b_j - b_hat_j) k_j, summed from the stages to avoid cancellation."""
    high, stages = tableau_step(coupled, Y0, h, DP_A, DP_B)
    stages.append(coupled(high))  # FSAL: the 7th stage is f at the new state
    weights = [b - b_hat for b, b_hat in zip(DP_B, DP_B_HAT)]
    diff = [h * sum(w * k[i] for w, k in zip(weights, stages)) for i in range(5)]
    return max(abs(d) / (s + abs(a)) for d, a, s in zip(diff, high, scale))


@pytest.mark.parametrize("target_err", [0.5, 0.05])
def test_dopri5_step_size_control(target_err):
    """rtol chosen so that the scaled error of the step is target_err: the step is accepted and
    the next one is h * 0.9 err^(-1/5) (the usual 5th-order controller, capped at 5)."""
    h = 0.05
    rtol = embedded_error(h) / target_err
    y, h_next, accepted, rejected = single_step(h, rtol=rtol)
    assert (accepted, rejected) == (1, 0)
    # rel 1e-6: both sums of the error estimate cancel to ~1e-8 of their terms, differently.
    assert h_next == pytest.approx(h * 0.9 * target_err ** -0.2, rel=1e-6)


@pytest.mark.parametrize("component", range(5))
def test_dopri5_error_norm_of_each_component(component):
    """Each state's error is measured against its own floor plus its own magnitude: with the
    other floors huge, this component alone sets the next step."""
    h = 0.05
    scale = tuple(0.5 if i == component else 1e9 for i in range(5))
    rtol = embedded_error(h, scale) / 0.5
    _, h_next, accepted, rejected = dopri5(coupled, Y0, h, rtol, scale, h)
    assert (accepted, rejected) == (1, 0)
    assert h_next == pytest.approx(h * 0.9 * 0.5 ** -0.2, rel=1e-6)


def test_dopri5_zero_error_grows_the_step_fivefold():
    """A state at rest (all rates zero): the error is exactly 0 and the step grows by the cap."""
    _, h_next, accepted, _ = dopri5(lambda y: (0.0,) * 5, Y0, 0.01, 1e-6, SCALE, 0.01)
    assert (accepted, h_next) == (1, 0.05)


@pytest.mark.parametrize("scaled_error", [4.0, 1.5])
def test_dopri5_rejects_a_step_with_too_large_an_error(scaled_error):
    """Scaled error 4 (or 1.5): rejected, retried with h * max(0.2, 0.9 err^(-1/5))."""
    h = 0.05
    rtol = embedded_error(h) / scaled_error
    f, calls = counted(coupled)
    y, h_next, accepted, rejected = dopri5(f, Y0, h, rtol, SCALE, h)
    assert rejected >= 1 and accepted >= 2
    assert len(calls) == 1 + 6 * (accepted + rejected)
    # The retry's second stage is evaluated at y0 + dt / 5 * k1: read the retried step off it.
    k1 = coupled(Y0)
    retried_dt = (calls[7][0] - Y0[0]) / (0.2 * k1[0])
    assert retried_dt == pytest.approx(h * 0.9 * scaled_error ** -0.2, rel=1e-6)
    if scaled_error != 4.0:
        return
    first_retry = h * 0.9 * 4.0 ** -0.2
    expected, _ = tableau_step(coupled, Y0, first_retry, DP_A, DP_B)
    # The retried first step, from the same start, is what the run continued from: recompute the
    # solution to the end with a tight rtol and compare.
    fine, *_ = dopri5(coupled, Y0, h, 1e-12, SCALE, 1e-3)
    assert y == pytest.approx(fine, abs=10 * rtol)
    partial, *_ = dopri5(coupled, Y0, first_retry, rtol, SCALE, first_retry)
    assert partial == pytest.approx(expected, rel=1e-14, abs=1e-16)


def test_dopri5_integrates_to_the_end_of_the_interval_accurately():
    """Harmonic oscillator and exponential, 2 s, rtol 1e-9: within 1e-8 of the exact solution."""
    def f(y):
        return (y[1], -4.0 * y[0], -0.5 * y[2], 1.0, y[0])

    y, _, accepted, _ = dopri5(f, (1.0, 0.0, 2.0, 0.0, 0.0), 2.0, 1e-9, SCALE, 1e-3)
    exact = (math.cos(4.0), -2.0 * math.sin(4.0), 2.0 * math.exp(-1.0), 2.0, math.sin(4.0) / 2.0)
    assert y == pytest.approx(exact, abs=1e-8)
    assert accepted > 10


def test_dopri5_step_size_carries_over():
    """The returned step is the natural one, not the last step cut short to land on h."""
    y, h_next, accepted, _ = dopri5(coupled, Y0, 0.0101, 1e-6, SCALE, 0.01)
    assert accepted == 2
    assert h_next > 0.01  # the 1e-4 s remainder says nothing against 0.01 s


def test_dopri5_post_step_and_restart_from_the_changed_state():
    """post_step is applied after every accepted step; when it changes the state the next step
    starts from f of the changed state: here a cap holds y2 at 1, so y2' = -1 + 0.3 y4 there."""
    def cap(state):
        return state[:2] + (min(state[2], 1.05),) + state[3:]

    y, *_ = dopri5(coupled, Y0, 0.5, 1e-10, SCALE, 0.01, post_step=cap)
    free, *_ = dopri5(coupled, Y0, 0.5, 1e-10, SCALE, 0.01)
    assert y[2] <= 1.05
    assert free[2] < 1.05  # without the cap y2 falls below it anyway (y2' < 0 here) ...
    capped_from_start, *_ = dopri5(coupled, (0.4, -0.3, 1.05, 0.7, -0.5), 0.5, 1e-10, SCALE, 0.01, post_step=cap)
    # ... and starting at the cap, the cap is applied once (at the first step) and then idle.
    uncapped_from_start, *_ = dopri5(coupled, (0.4, -0.3, 1.05, 0.7, -0.5), 0.5, 1e-10, SCALE, 0.01)
    assert capped_from_start == pytest.approx(uncapped_from_start, abs=1e-9)


def test_dopri5_uses_its_args():
    a, *_ = dopri5(coupled, Y0, 0.2, 1e-9, SCALE, 0.01, args=(1.0,))
    b, *_ = dopri5(coupled, Y0, 0.2, 1e-9, SCALE, 0.01, args=(3.0,))
    bound, *_ = dopri5(lambda y: coupled(y, 3.0), Y0, 0.2, 1e-9, SCALE, 0.01)
    assert a != b
    assert b == bound


def test_dopri5_error_scale_is_per_component():
    """A huge floor on every state but one: only that one limits the step."""
    loose = (1e9, 1e9, 1e9, 1e9, 1e9)
    _, _, few, _ = dopri5(coupled, Y0, 1.0, 1e-8, loose, 0.01)
    for i in range(5):
        tight = loose[:i] + (1.0,) + loose[i + 1:]
        _, _, many, _ = dopri5(coupled, Y0, 1.0, 1e-8, tight, 0.01)
        assert many > few, i


def test_dopri5_failures():
    with pytest.raises(StepFailure, match="more than 3 internal steps"):
        dopri5(coupled, Y0, 1.0, 1e-12, SCALE, 1e-3, max_steps=3)

    def explodes(y):
        return (math.nan,) * 5 if abs(y[0]) > 1e-300 else (0.0,) * 5

    # Every try is rejected and shrinks the step fivefold: 0.5 s * 0.2^k first falls below
    # 1e-14 of the interval at k = 21.
    with pytest.raises(StepFailure, match=f"step size underflow \\({0.5 * 0.2 ** 21:.3g} s\\) at 0 s into the step"):
        dopri5(explodes, (1.0, 0, 0, 0, 0), 0.5, 1e-6, SCALE, 0.5)


def test_dopri5_counts_every_rejection():
    f, calls = counted(coupled)
    _, _, accepted, rejected = dopri5(f, Y0, 1.0, 1e-9, SCALE, 1.0)  # a 1 s first guess
    assert rejected >= 2
    assert len(calls) == 1 + 6 * (accepted + rejected)


def test_dopri5_restarts_from_the_state_post_step_returns():
    """Two steps of 25 ms (loose rtol: both accepted, the second lands on h). After each, a cap
    lowers y2: the second step must start from f(capped state), not from the last stage of the
    first (FSAL), and must reuse that last stage when post_step leaves the state alone."""
    def cap(state):
        return state[:2] + (state[2] - 0.01,) + state[3:]

    expected = list(Y0)
    for _ in range(2):
        expected, _ = tableau_step(coupled, expected, 0.025, DP_A, DP_B)
        expected = cap(tuple(expected))
    f, calls = counted(coupled)
    y, _, accepted, _ = dopri5(f, Y0, 0.05, 1.0, SCALE, 0.025, post_step=cap)
    assert accepted == 2
    assert y == pytest.approx(expected, rel=1e-14, abs=1e-16)
    assert len(calls) == 1 + 2 * 6 + 1   # one fresh evaluation after the changed state
    f, calls = counted(coupled)
    dopri5(f, Y0, 0.05, 1.0, SCALE, 0.025, post_step=lambda state: state)
    assert len(calls) == 1 + 2 * 6       # unchanged state: the last stage is reused


def test_dopri5_rejects_nan_and_recovers():
    """A right-hand side that is NaN for large steps only: the NaN step is rejected, not kept."""
    def stiff_guard(y):
        if abs(y[0]) > 2.0:
            return (math.nan,) * 5
        return (-10.0 * y[0], 0.0, 0.0, 0.0, 0.0)

    y, _, accepted, rejected = dopri5(stiff_guard, (1.0, 0, 0, 0, 0), 1.0, 1e-8, SCALE, 1.0)
    assert rejected >= 1
    assert y[0] == pytest.approx(math.exp(-10.0), abs=1e-8)


def counted(f):
    calls = []

    def wrapped(y, *args):
        calls.append(y)
        return f(y, *args)

    return wrapped, calls


def test_dopri5_step_limit_counts_accepted_and_rejected_steps():
    """max_steps = 3: three steps are tried (1 + 3 x 6 evaluations, FSAL), the fourth raises,
    whether the steps were accepted or rejected."""
    f, calls = counted(coupled)
    with pytest.raises(StepFailure, match="more than 3 internal steps"):
        dopri5(f, Y0, 1.0, 1e-12, SCALE, 1e-3, max_steps=3)   # accepted ones
    assert len(calls) == 1 + 3 * 6
    f, calls = counted(coupled)
    with pytest.raises(StepFailure, match="more than 3 internal steps"):
        dopri5(f, Y0, 1.0, 1e-12, SCALE, 1.0, max_steps=3)    # a 1 s first guess: rejected ones
    assert len(calls) == 1 + 3 * 6
