"""Integrators for the plant between two communication points, pure Python (standard library only).

The inputs are held constant over a communication step (zero-order hold), so the right-hand side
is autonomous there: f(state, *args) -> rates, with the inputs passed in args (as scipy does;
a star-call is cheaper than a wrapping lambda in this innermost loop).
"""

# Dormand-Prince 5(4) tableau (Hairer, Norsett & Wanner, Solving ODEs I, table 5.2).
_A21 = 1 / 5
_A31, _A32 = 3 / 40, 9 / 40
_A41, _A42, _A43 = 44 / 45, -56 / 15, 32 / 9
_A51, _A52, _A53, _A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
_A61, _A62, _A63, _A64, _A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
_B1, _B3, _B4, _B5, _B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
# Error coefficients: 5th-order weights minus the embedded 4th-order ones.
_E1, _E3, _E4, _E5, _E6, _E7 = 71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40


class StepFailure(RuntimeError):
    """The integrator could not reach the end of the communication step."""


def rk4(f, state, h, substeps=1, post_step=None, args=(), on_accept=None):
    """Classical fourth-order Runge-Kutta with `substeps` equal steps over h (s), for the arm's
    five states. Written out as dopri5 is: the controller's one-period prediction runs it at every
    sample, and the loops over zip() cost as much as the right-hand sides (docs/performance.md).

    post_step(y) -> y is applied to the end state of every substep; then on_accept(dt, y), if
    given, is called with the substep's length dt = h / substeps (s) and that (post_step'd) end
    state, once per substep, in order."""
    dt = h / substeps
    half = 0.5 * dt
    sixth = dt / 6.0
    y = state
    for _ in range(substeps):
        y0, y1, y2, y3, y4 = y
        a0, a1, a2, a3, a4 = f(y, *args)
        b0, b1, b2, b3, b4 = f((y0 + half * a0, y1 + half * a1, y2 + half * a2, y3 + half * a3, y4 + half * a4), *args)
        c0, c1, c2, c3, c4 = f((y0 + half * b0, y1 + half * b1, y2 + half * b2, y3 + half * b3, y4 + half * b4), *args)
        d0, d1, d2, d3, d4 = f((y0 + dt * c0, y1 + dt * c1, y2 + dt * c2, y3 + dt * c3, y4 + dt * c4), *args)
        y = (
            y0 + sixth * (a0 + 2.0 * (b0 + c0) + d0),
            y1 + sixth * (a1 + 2.0 * (b1 + c1) + d1),
            y2 + sixth * (a2 + 2.0 * (b2 + c2) + d2),
            y3 + sixth * (a3 + 2.0 * (b3 + c3) + d3),
            y4 + sixth * (a4 + 2.0 * (b4 + c4) + d4),
        )
        if post_step is not None:
            y = post_step(y)
        if on_accept is not None:
            on_accept(dt, y)
    return y


def dopri5(f, state, h, rtol, scale, h_try, post_step=None, max_steps=100000, args=(), on_accept=None):
    """Adaptive Dormand-Prince 5(4) over an interval of length h (s), for the arm's five states.

    The local error of component i is measured against rtol * (scale[i] + |y_i|), so `scale`
    gives each state its absolute-tolerance floor in its own unit. Returns
    (state at the end, step size to try next, accepted steps, rejected steps).
    post_step(y) -> y is applied to the end state of every accepted step; then on_accept(dt, y),
    if given, is called with that step's length dt (s; the steps' dt sum to h) and that
    (post_step'd) end state, once per accepted step, in order; never for a rejected step.
    The stages are written out for five states: this is the innermost loop of every run, and
    the written-out arithmetic costs a third of the same loops over zip() (docs/performance.md).
    """
    floor0, floor1, floor2, floor3, floor4 = scale
    y = state
    t = 0.0
    k1_0, k1_1, k1_2, k1_3, k1_4 = f(y, *args)
    dt_natural = min(h_try, h)
    accepted = rejected = 0
    while True:
        if accepted + rejected >= max_steps:
            raise StepFailure(f"more than {max_steps} internal steps in one communication step")
        last = t + dt_natural >= h * (1.0 - 1e-12)
        dt = h - t if last else dt_natural
        y0, y1, y2, y3, y4 = y
        w1 = dt * _A21
        k2_0, k2_1, k2_2, k2_3, k2_4 = f((
            y0 + w1 * k1_0,
            y1 + w1 * k1_1,
            y2 + w1 * k1_2,
            y3 + w1 * k1_3,
            y4 + w1 * k1_4,
        ), *args)
        w1, w2 = dt * _A31, dt * _A32
        k3_0, k3_1, k3_2, k3_3, k3_4 = f((
            y0 + w1 * k1_0 + w2 * k2_0,
            y1 + w1 * k1_1 + w2 * k2_1,
            y2 + w1 * k1_2 + w2 * k2_2,
            y3 + w1 * k1_3 + w2 * k2_3,
            y4 + w1 * k1_4 + w2 * k2_4,
        ), *args)
        w1, w2, w3 = dt * _A41, dt * _A42, dt * _A43
        k4_0, k4_1, k4_2, k4_3, k4_4 = f((
            y0 + w1 * k1_0 + w2 * k2_0 + w3 * k3_0,
            y1 + w1 * k1_1 + w2 * k2_1 + w3 * k3_1,
            y2 + w1 * k1_2 + w2 * k2_2 + w3 * k3_2,
            y3 + w1 * k1_3 + w2 * k2_3 + w3 * k3_3,
            y4 + w1 * k1_4 + w2 * k2_4 + w3 * k3_4,
        ), *args)
        w1, w2, w3, w4 = dt * _A51, dt * _A52, dt * _A53, dt * _A54
        k5_0, k5_1, k5_2, k5_3, k5_4 = f((
            y0 + w1 * k1_0 + w2 * k2_0 + w3 * k3_0 + w4 * k4_0,
            y1 + w1 * k1_1 + w2 * k2_1 + w3 * k3_1 + w4 * k4_1,
            y2 + w1 * k1_2 + w2 * k2_2 + w3 * k3_2 + w4 * k4_2,
            y3 + w1 * k1_3 + w2 * k2_3 + w3 * k3_3 + w4 * k4_3,
            y4 + w1 * k1_4 + w2 * k2_4 + w3 * k3_4 + w4 * k4_4,
        ), *args)
        w1, w2, w3, w4, w5 = dt * _A61, dt * _A62, dt * _A63, dt * _A64, dt * _A65
        k6_0, k6_1, k6_2, k6_3, k6_4 = f((
            y0 + w1 * k1_0 + w2 * k2_0 + w3 * k3_0 + w4 * k4_0 + w5 * k5_0,
            y1 + w1 * k1_1 + w2 * k2_1 + w3 * k3_1 + w4 * k4_1 + w5 * k5_1,
            y2 + w1 * k1_2 + w2 * k2_2 + w3 * k3_2 + w4 * k4_2 + w5 * k5_2,
            y3 + w1 * k1_3 + w2 * k2_3 + w3 * k3_3 + w4 * k4_3 + w5 * k5_3,
            y4 + w1 * k1_4 + w2 * k2_4 + w3 * k3_4 + w4 * k4_4 + w5 * k5_4,
        ), *args)
        w1, w2, w3, w4, w5 = dt * _B1, dt * _B3, dt * _B4, dt * _B5, dt * _B6
        y_new = (
            y0 + w1 * k1_0 + w2 * k3_0 + w3 * k4_0 + w4 * k5_0 + w5 * k6_0,
            y1 + w1 * k1_1 + w2 * k3_1 + w3 * k4_1 + w4 * k5_1 + w5 * k6_1,
            y2 + w1 * k1_2 + w2 * k3_2 + w3 * k4_2 + w4 * k5_2 + w5 * k6_2,
            y3 + w1 * k1_3 + w2 * k3_3 + w3 * k4_3 + w4 * k5_3 + w5 * k6_3,
            y4 + w1 * k1_4 + w2 * k3_4 + w3 * k4_4 + w4 * k5_4 + w5 * k6_4,
        )
        k7_0, k7_1, k7_2, k7_3, k7_4 = k7 = f(y_new, *args)
        w1, w2, w3, w4, w5, w6 = dt * _E1, dt * _E3, dt * _E4, dt * _E5, dt * _E6, dt * _E7
        err = max(
            abs(w1 * k1_0 + w2 * k3_0 + w3 * k4_0 + w4 * k5_0 + w5 * k6_0 + w6 * k7_0) / (rtol * (floor0 + abs(y_new[0]))),
            abs(w1 * k1_1 + w2 * k3_1 + w3 * k4_1 + w4 * k5_1 + w5 * k6_1 + w6 * k7_1) / (rtol * (floor1 + abs(y_new[1]))),
            abs(w1 * k1_2 + w2 * k3_2 + w3 * k4_2 + w4 * k5_2 + w5 * k6_2 + w6 * k7_2) / (rtol * (floor2 + abs(y_new[2]))),
            abs(w1 * k1_3 + w2 * k3_3 + w3 * k4_3 + w4 * k5_3 + w5 * k6_3 + w6 * k7_3) / (rtol * (floor3 + abs(y_new[3]))),
            abs(w1 * k1_4 + w2 * k3_4 + w3 * k4_4 + w4 * k5_4 + w5 * k6_4 + w6 * k7_4) / (rtol * (floor4 + abs(y_new[4]))),
        )

        if err != err:  # NaN: reject and shrink hard
            err = 1e10
        if err <= 1.0:
            accepted += 1
            factor = 5.0 if err == 0.0 else min(5.0, 0.9 * err ** -0.2)
            y = y_new if post_step is None else post_step(y_new)
            if on_accept is not None:
                on_accept(dt, y)
            if last:
                # A step cut short to land on h says nothing against the natural step size.
                return y, max(dt_natural, dt * factor), accepted, rejected
            k1_0, k1_1, k1_2, k1_3, k1_4 = k7 if y is y_new else f(y, *args)
            t += dt
            dt_natural = dt * factor
        else:
            rejected += 1
            dt_natural = dt * max(0.2, 0.9 * err ** -0.2)
            if dt_natural < 1e-14 * h:
                raise StepFailure(f"step size underflow ({dt_natural:.3g} s) at {t:.6g} s into the step")
