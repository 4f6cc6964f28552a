"""The start-up moves of the sliding-mode controller (docs/controller.md section 7), pure Python.

At the first sample, and where the reference's angle jumps, the law tracks the user's reference
plus an offset delta(t) that starts at the arm's error (e0 rad, e0_dot rad/s and, on the first
sample, a0 rad/s2) and reaches 0 with zero velocity and acceleration. Two shapes:

- startup_offset: the quintic fade (e0 + e0_dot t) q(t / t_blend) over a given duration.
- pressure_limited_plan / pressure_limited_offset: as fast as the chamber pressures allow.
  delta'' goes from a0 to a level P1 towards the reference, holds it, returns to 0, then to a
  level P2 against it, holds it and returns to 0, each change of level a half cosine of a fixed
  duration (acceleration and jerk continuous), with the levels the pressures allow for the
  direction of the move (arm_model.metered_accelerations): a move of this cylinder is fast to
  start and slow to stop, since stopping an extending piston empties the head side.
- startup_ramp_duration: that fixed duration, from the model: long enough that the load-pressure
  transient a change of level leaves to the feedback stays within the reserve the plan keeps
  between its stop and the one that puts the head side at the vapour floor (section 7.3).

StartupMove composes them into the shaping of the reference the sliding-mode law tracks: when a
move starts (the first sample, a jump of the reference), with which errors, and the reference
plus the move's offset at each sample.
"""
import math

from plant_fmu import arm_model


def startup_offset(t, t_blend, e0, e0_dot):
    """The quintic blend added to the reference at time t (s): (value rad, rad/s, rad/s2, rad/s3).

    delta(t) = (e0 + e0_dot t) q(t / t_blend), with the quintic q(u) = 1 - 10u^3 + 15u^4 - 6u^5
    (q = 1, q' = q'' = 0 at u = 0; q = q' = q'' = 0 at u = 1): the reference plus delta starts at
    the measured angle and velocity (initial errors e0 rad, e0_dot rad/s) and joins the reference
    with its velocity and acceleration at t_blend."""
    if t_blend <= 0.0 or t >= t_blend:
        return 0.0, 0.0, 0.0, 0.0
    u = t / t_blend
    q = 1.0 - u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
    q1 = -30.0 * u * u * (1.0 - u) * (1.0 - u) / t_blend
    q2 = -60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (t_blend * t_blend)
    q3 = (-60.0 + 360.0 * u - 360.0 * u * u) / (t_blend * t_blend * t_blend)
    a = e0 + e0_dot * t
    return a * q, e0_dot * q + a * q1, 2.0 * e0_dot * q1 + a * q2, 3.0 * e0_dot * q2 + a * q3


def pressure_limited_plan(e0, e0_dot, limits, ramp, a0=0.0):
    """The plan that takes the offset from (e0 rad, e0_dot rad/s, a0 rad/s2) to rest at 0: a tuple
    of segments (t_start s, duration s, delta rad and delta' rad/s at the segment's start, delta''
    from and to, rad/s2), or None where no plan exists (no error, an arm that cannot be moved that
    way, or a start already past what the deceleration stops).

    Two halves meet at delta'' = 0 and the peak velocity v1: a0 -> P1, hold P1, P1 -> 0 towards
    the reference, then 0 -> P2, hold P2, P2 -> 0 against it. Every change of level is a half
    cosine lasting `ramp` s (the load pressure swings from one level to the next at the pressure
    loop's own rate; acceleration and jerk stay continuous). |P1| <= accel and |P2| <= decel of
    limits = arm_model.metered_accelerations(...), held at the bound wherever the move is long
    enough. a0 is the offset's acceleration at the start (the arm's less the reference's): the
    load pressure cannot jump, so the plan starts from it. v1 is found by bisection: the distance
    the two halves cover grows with it."""
    if not ramp > 0.0:
        raise ValueError(f"ramp = {ramp!r} s: a change of level needs a positive duration")
    if e0 == 0.0:
        return None
    toward = -1.0 if e0 > 0.0 else 1.0
    accel, decel = limits[1 if toward > 0.0 else -1]
    if not (accel > 0.0 and decel > 0.0):
        return None

    def plan_at(speed):
        v1 = toward * speed
        P1, hold1 = _level_and_hold(v1 - e0_dot - 0.5 * a0 * ramp, toward * accel, ramp)
        P2, hold2 = _level_and_hold(-v1, -toward * decel, ramp)
        levels = ((a0, P1, ramp), (P1, P1, hold1), (P1, 0.0, ramp), (0.0, P2, ramp), (P2, P2, hold2), (P2, 0.0, ramp))
        return (P1, *_segments(e0, e0_dot, levels))

    def overshoot(speed):
        return toward * plan_at(speed)[2]

    if overshoot(0.0) >= 0.0:
        return None
    high = 1.0
    while overshoot(high) < 0.0:
        high *= 2.0
        if high > _MAX_PLAN_SPEED:
            return None
    low = 0.0
    for _ in range(_BISECTIONS):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if overshoot(mid) < 0.0 else (low, mid)
    P1, segments, _ = plan_at(high)
    if -toward * P1 > max(decel, abs(a0)) * (1.0 + 1e-9):
        return None  # the start can only be stopped harder than the pressures allow
    return segments


_MAX_PLAN_SPEED = 1e3  # rad/s
_BISECTIONS = 60  # to a relative 1e-18 of the speed bracket: below the arithmetic's own error


def _level_and_hold(dv, bound, ramp):
    """(P rad/s2, hold s): a level P reached and left by ramps of `ramp` s and held for `hold`
    between them, so that the velocity changes by dv = P (ramp + hold) (rad/s): at the bound
    (signed) and held where |dv| asks for at least |bound| ramp in the bound's direction, else
    ramped only, at dv / ramp."""
    if dv * bound > 0.0 and abs(dv) >= abs(bound) * ramp:
        return bound, abs(dv / bound) - ramp
    return dv / ramp, 0.0


def _segments(x, v, levels):
    """(segments, delta rad at their end): the plan's segments from delta = x (rad), delta' = v
    (rad/s) through levels, a tuple of (delta'' from, delta'' to, duration s); zero-length ones are
    left out."""
    out, t = [], 0.0
    for a, b, duration in levels:
        if duration <= 0.0:
            continue
        out.append((t, duration, x, v, a, b))
        x, v, _, _ = _state_in_segment(x, v, a, b, duration, duration)
        t += duration
    return tuple(out), x


def _state_in_segment(x0, v0, a, b, t, duration):
    """(delta rad, delta' rad/s, delta'' rad/s2, delta''' rad/s3) at t (s) into a segment that
    starts at x0, v0 and whose delta'' goes from a to b as a half cosine over duration (s):
    delta'' = a + (b - a) (1 - cos(pi t / duration)) / 2 (a hold where b = a)."""
    w = math.pi / duration
    c, s = math.cos(w * t), math.sin(w * t)
    d = b - a
    return (x0 + v0 * t + 0.5 * a * t * t + d * (0.25 * t * t - (1.0 - c) / (2.0 * w * w)),
            v0 + a * t + 0.5 * d * (t - s / w),
            a + 0.5 * d * (1.0 - c),
            0.5 * d * w * s)


def pressure_limited_offset(t, plan):
    """The offset (rad, rad/s, rad/s2, rad/s3) at time t (s) after the start of the plan
    (pressure_limited_plan(...)); 0 before it and from its end on."""
    if t >= 0.0:
        for t0, duration, x, v, a, b in plan:
            if t < t0 + duration:
                return _state_in_segment(x, v, a, b, t - t0, duration)
    return 0.0, 0.0, 0.0, 0.0


def feedforward_error_share(params: dict, payload_margin: float) -> float:
    """The share of a planned load-pressure swing that the law's feed-forward can get wrong
    towards the vapour floor (docs/controller.md section 7.3): a payload up to (1 + payload_margin)
    M needs C1(M (1 + payload_margin)) / C1(M) times the model's swing, and an oil up to the
    estimate's bound beta_e_max (Pa) gives (beta_e_max / beta_e) times the pressure rate per mA that
    the model (beta_e, the initial estimate) expects, i.e. (omega_h(beta_e_max) / omega_h(beta_e))^2.
    Both make the arm outrun a deceleration the model plans, the one that empties the head side;
    the share is the sum of the two excesses, in 1 (a lighter arm or softer oil errs the other way)."""
    C1, _ = arm_model.inertia_and_gravity(params)
    C1_heavy, _ = arm_model.inertia_and_gravity(dict(params, M=params["M"] * (1.0 + payload_margin)))
    return (C1_heavy / C1 - 1.0) + (1.0 - params["beta_e"] / params["beta_e_max"])


def pressure_feedback_lag(params: dict, Tc: float, reaching_per_sample: float) -> float:
    """tau_fb (s): the time the sampled law takes to remove a load-pressure error it did not plan:
    the reaching law's time constant Tc / reaching_per_sample (ds/dt = -(K/phi) s inside the
    boundary layer), the period by which the current is computed ahead (predictive timing) and the
    zero-order hold's mean delay Tc/2, and the servo valve's lag tau_v (s), which the law's static
    valve model does not compensate."""
    return Tc / reaching_per_sample + 1.5 * Tc + params["tau_v"]


def startup_ramp_duration(params: dict, Tc: float, reaching_per_sample: float) -> float:
    """The duration (s) of each change of level of the pressure-limited start-up's acceleration,
    from the controller's model params (docs/controller.md section 7.3 derives it):

        T_r = (pi/2) eps tau_fb D / (D_floor - D), rounded up to a whole number of periods Tc,

    with D the extending move's planned deceleration (arm_model.metered_accelerations at p_margin,
    startup_derating and payload_margin: the head side, which feeds the piston, at p_margin) and
    D_floor the one at which the head side reaches the vapour floor p_vapor (full derating, no
    reserve). A half-cosine change of the level by D over T_r asks the load pressure to move at up
    to (pi/2) D / T_r (in rad/s2 per s, times C1/(A1 J)); the share eps of that rate that the
    feed-forward gets wrong (feedforward_error_share) is left to the feedback, which lags it by
    tau_fb (pressure_feedback_lag): the head side then falls below its plan by about
    eps tau_fb (pi/2) D / T_r, which the reserve D_floor - D must hold. The other levels' bounds
    are set by a chamber the moving piston compresses (the rod side accelerating upwards, the head
    side going down) or by the supply, not by the chamber that feeds the piston."""
    p_vapor = params.get("p_vapor", arm_model.default_parameters()["p_vapor"])
    payload_margin = params["payload_margin"]
    planned = arm_model.metered_accelerations(params, params["p_margin"], params["startup_derating"], payload_margin)[1][1]
    floor = arm_model.metered_accelerations(params, p_vapor, 1.0, payload_margin)[1][1]
    if not (planned > 0.0 and floor > planned):
        raise ValueError(f"the planned deceleration {planned!r} rad/s2 leaves no reserve to the vapour floor's {floor!r} rad/s2")
    lag = feedforward_error_share(params, payload_margin) * pressure_feedback_lag(params, Tc, reaching_per_sample)
    duration = 0.5 * math.pi * lag * planned / (floor - planned)
    return max(1.0, math.ceil(duration / Tc - 1e-9)) * Tc


# A reference that leaves its own one-period Taylor extrapolation by more than this has jumped
# (a step; a ramp's corner too, where the restart only fades the small angle error): the
# start-up move restarts there. A smooth reference stays far
# below it (1e-10 rad for the paper's sine, ~1e-9 rad for a quintic 15 deg move in 1 s).
REFERENCE_JUMP = 1e-6  # rad


class StartupMove:
    """The start-up move of the sliding-mode controller's reference (params["startup"]:
    pressure_limited, quintic or none), for the controller's model params and sample period Tc (s).

    Its memory between samples is the controller's state (sliding_mode_law.SmcState): samples,
    theta_ref_next and the move in force, e0, e0_dot, t0 and a0; the plan of that move is kept
    here, computed once per move."""

    def __init__(self, params: dict, Tc: float, reaching_per_sample: float):
        self.kind = params["startup"]
        self.Tc = Tc
        self._params = params
        self._inertia_and_gravity = arm_model.inertia_and_gravity(params)
        self._t_blend = params["t_blend"]
        self._limits = arm_model.metered_accelerations(params, params["p_margin"], params["startup_derating"],
                                                       params["payload_margin"])
        self.plan = (None, None)  # ((e0, e0_dot, a0), pressure_limited_plan) of the move in force
        # The duration of each change of level of the start's acceleration: from the model, the
        # reserve its plan keeps to the vapour floor and the loop's lag (docs/controller.md 7.3).
        self.ramp = startup_ramp_duration(params, Tc, reaching_per_sample)

    def start(self, ref, meas, state):
        """(e0 rad, e0_dot rad/s, t0 s, a0 rad/s2): the move in force at this sample, for the
        reference ref = (theta_d, omega_d, alpha_d, jerk_d), the measurements meas = (theta, omega,
        p1, p2) and the controller's state before it. It starts on the first sample with the
        angle, velocity and acceleration errors (the arm's acceleration from the measured load
        pressure through the model), and restarts where the reference jumps (REFERENCE_JUMP) with
        the angle error only: a jump of the reference's velocity (a ramp's corner) is followed as
        it is, since blending it would carry the old velocity past the corner (docs/controller.md)."""
        samples = state.samples
        if samples == 0.0:
            return meas[0] - ref[0], meas[1] - ref[1], 0.0, self._model_acceleration(meas) - ref[2]
        if abs(ref[0] - state.theta_ref_next) > REFERENCE_JUMP:
            return meas[0] - ref[0], 0.0, samples * self.Tc, 0.0
        return state.e0, state.e0_dot, state.t0, state.a0

    def _model_acceleration(self, meas):
        """The arm's angular acceleration (rad/s2) that the measured load pressure gives in the
        controller's model (payload M, no friction; on the first sample, where it is asked for,
        there is no torque estimate yet)."""
        theta, _, p1, p2 = meas
        _, J, _ = arm_model.cylinder_geometry(self._params, theta)
        A1, A2 = self._params["A1"], self._params["A2"]
        C1, C2 = self._inertia_and_gravity
        return (J * (A1 * p1 - A2 * p2) - C2 * math.cos(theta)) / C1

    def shaped(self, ref, start, samples):
        """The reference the law tracks (rad, rad/s, rad/s2, rad/s3): ref plus the offset, at the
        sample after `samples` committed ones, of the move start (start(...)'s) in force."""
        if self.kind == "none":
            return ref
        e0, e0_dot, t0, a0 = start
        t = samples * self.Tc - t0
        plan = None
        if self.kind == "pressure_limited":
            if self.plan[0] != (e0, e0_dot, a0):
                self.plan = (e0, e0_dot, a0), pressure_limited_plan(e0, e0_dot, self._limits, self.ramp, a0)
            plan = self.plan[1]
        if plan is None:
            offset = startup_offset(t, self._t_blend, e0, e0_dot)
        else:
            offset = pressure_limited_offset(t, plan)
        return tuple(r + d for r, d in zip(ref, offset))
