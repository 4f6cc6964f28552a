"""Integrators for the plant between two communication points, pure Python (standard library only).

The inputs are held constant over a communication step (zero-order hold), so the right-hand side
is autonomous there: f(state) -> rates, with the inputs bound by the caller.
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


def rk4(f, state, h, substeps=1, post_step=None):
    """Classical fourth-order Runge-Kutta with `substeps` equal steps over h (s)."""
    dt = h / substeps
    half = 0.5 * dt
    sixth = dt / 6.0
    y = state
    n = len(y)
    rng = range(n)
    for _ in range(substeps):
        k1 = f(y)
        k2 = f(tuple(y[i] + half * k1[i] for i in rng))
        k3 = f(tuple(y[i] + half * k2[i] for i in rng))
        k4 = f(tuple(y[i] + dt * k3[i] for i in rng))
        y = tuple(y[i] + sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) for i in rng)
        if post_step is not None:
            y = post_step(y)
    return y


def dopri5(f, state, h, rtol, scale, h_try, post_step=None, max_steps=100000):
    """Adaptive Dormand-Prince 5(4) over an interval of length h (s).

    The local error of component i is measured against rtol * (scale[i] + |y_i|), so `scale`
    gives each state its absolute-tolerance floor in its own unit. Returns
    (state at the end, step size to try next, accepted steps, rejected steps).
    """
    y = state
    rng = range(len(y))
    t = 0.0
    k1 = f(y)
    dt_natural = min(h_try, h)
    accepted = rejected = 0
    while True:
        if accepted + rejected >= max_steps:
            raise StepFailure(f"more than {max_steps} internal steps in one communication step")
        last = t + dt_natural >= h * (1.0 - 1e-12)
        dt = h - t if last else dt_natural
        k2 = f(tuple(y[i] + dt * _A21 * k1[i] for i in rng))
        k3 = f(tuple(y[i] + dt * (_A31 * k1[i] + _A32 * k2[i]) for i in rng))
        k4 = f(tuple(y[i] + dt * (_A41 * k1[i] + _A42 * k2[i] + _A43 * k3[i]) for i in rng))
        k5 = f(tuple(y[i] + dt * (_A51 * k1[i] + _A52 * k2[i] + _A53 * k3[i] + _A54 * k4[i]) for i in rng))
        k6 = f(tuple(y[i] + dt * (_A61 * k1[i] + _A62 * k2[i] + _A63 * k3[i] + _A64 * k4[i] + _A65 * k5[i]) for i in rng))
        y_new = tuple(y[i] + dt * (_B1 * k1[i] + _B3 * k3[i] + _B4 * k4[i] + _B5 * k5[i] + _B6 * k6[i]) for i in rng)
        k7 = f(y_new)
        err = 0.0
        for i in rng:
            e = dt * (_E1 * k1[i] + _E3 * k3[i] + _E4 * k4[i] + _E5 * k5[i] + _E6 * k6[i] + _E7 * k7[i])
            e = abs(e) / (rtol * (scale[i] + abs(y_new[i])))
            if e > err:
                err = e
        if err != err:  # NaN: reject and shrink hard
            err = 1e10
        if err <= 1.0:
            accepted += 1
            factor = 5.0 if err == 0.0 else min(5.0, 0.9 * err ** -0.2)
            y = y_new if post_step is None else post_step(y_new)
            if last:
                # A step cut short to land on h says nothing against the natural step size.
                return y, max(dt_natural, dt * factor), accepted, rejected
            k1 = k7 if y is y_new else f(y)
            t += dt
            dt_natural = dt * factor
        else:
            rejected += 1
            dt_natural = dt * max(0.2, 0.9 * err ** -0.2)
            if dt_natural < 1e-14 * h:
                raise StepFailure(f"step size underflow ({dt_natural:.3g} s) at {t:.6g} s into the step")
