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


def rk4(f, state, h, substeps=1, post_step=None, args=()):
    """Classical fourth-order Runge-Kutta with `substeps` equal steps over h (s)."""
    dt = h / substeps
    half = 0.5 * dt
    sixth = dt / 6.0
    y = state
    for _ in range(substeps):
        k1 = f(y, *args)
        k2 = f([a + half * b for a, b in zip(y, k1)], *args)
        k3 = f([a + half * b for a, b in zip(y, k2)], *args)
        k4 = f([a + dt * b for a, b in zip(y, k3)], *args)
        y = tuple([a + sixth * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(y, k1, k2, k3, k4)])
        if post_step is not None:
            y = post_step(y)
    return y


def dopri5(f, state, h, rtol, scale, h_try, post_step=None, max_steps=100000, args=()):
    """Adaptive Dormand-Prince 5(4) over an interval of length h (s).

    The local error of component i is measured against rtol * (scale[i] + |y_i|), so `scale`
    gives each state its absolute-tolerance floor in its own unit. Returns
    (state at the end, step size to try next, accepted steps, rejected steps).
    """
    y = state
    t = 0.0
    k1 = f(y, *args)
    dt_natural = min(h_try, h)
    accepted = rejected = 0
    while True:
        if accepted + rejected >= max_steps:
            raise StepFailure(f"more than {max_steps} internal steps in one communication step")
        last = t + dt_natural >= h * (1.0 - 1e-12)
        dt = h - t if last else dt_natural
        k2 = f([a + dt * _A21 * b for a, b in zip(y, k1)], *args)
        k3 = f([a + dt * (_A31 * b + _A32 * c) for a, b, c in zip(y, k1, k2)], *args)
        k4 = f([a + dt * (_A41 * b + _A42 * c + _A43 * d) for a, b, c, d in zip(y, k1, k2, k3)], *args)
        k5 = f([a + dt * (_A51 * b + _A52 * c + _A53 * d + _A54 * e) for a, b, c, d, e in zip(y, k1, k2, k3, k4)], *args)
        k6 = f([a + dt * (_A61 * b + _A62 * c + _A63 * d + _A64 * e + _A65 * g) for a, b, c, d, e, g in zip(y, k1, k2, k3, k4, k5)], *args)
        y_new = tuple([a + dt * (_B1 * b + _B3 * d + _B4 * e + _B5 * g + _B6 * h) for a, b, d, e, g, h in zip(y, k1, k3, k4, k5, k6)])
        k7 = f(y_new, *args)
        err = max([abs(dt * (_E1 * b + _E3 * d + _E4 * e + _E5 * g + _E6 * h + _E7 * j)) / (rtol * (s + abs(yn)))
                   for b, d, e, g, h, j, s, yn in zip(k1, k3, k4, k5, k6, k7, scale, y_new)])
        if err != err:  # NaN: reject and shrink hard
            err = 1e10
        if err <= 1.0:
            accepted += 1
            factor = 5.0 if err == 0.0 else min(5.0, 0.9 * err ** -0.2)
            y = y_new if post_step is None else post_step(y_new)
            if last:
                # A step cut short to land on h says nothing against the natural step size.
                return y, max(dt_natural, dt * factor), accepted, rejected
            k1 = k7 if y is y_new else f(y, *args)
            t += dt
            dt_natural = dt * factor
        else:
            rejected += 1
            dt_natural = dt * max(0.2, 0.9 * err ** -0.2)
            if dt_natural < 1e-14 * h:
                raise StepFailure(f"step size underflow ({dt_natural:.3g} s) at {t:.6g} s into the step")
