"""Reference trajectories for the arm angle with analytic derivatives, pure Python.

Each shape is a function of time t (s) returning (theta, omega, alpha, jerk) in rad, rad/s,
rad/s2, rad/s3. The step and ramps have zero derivatives between their corners, as the paper's
step has: their corners are not differentiable and the controller sees them as jumps.
"""
import math

from slave_support.specs import ParameterError, VariableSpec, validate_values

DEG = math.pi / 180.0
SHAPES = ("step", "sine", "quintic", "septic", "ramps")

PARAMETERS = (
    VariableSpec("shape", "parameter", "", "sine", "Reference shape: step, sine, quintic, septic (point-to-point moves) or ramps", "choice", SHAPES),
    VariableSpec("theta_start", "parameter", "rad", 15.0 * DEG, "step/quintic/septic: angle before the move", display_unit="deg"),
    VariableSpec("theta_end", "parameter", "rad", 30.0 * DEG, "step/quintic/septic: angle after the move", display_unit="deg"),
    VariableSpec("t_start", "parameter", "s", 0.0, "step/quintic/septic: time at which the move starts", "nonnegative"),
    VariableSpec("duration", "parameter", "s", 1.0, "quintic/septic: duration of the move", "positive"),
    VariableSpec("offset", "parameter", "rad", 22.5 * DEG, "sine: mean angle", display_unit="deg"),
    VariableSpec("amplitude", "parameter", "rad", 7.5 * DEG, "sine: amplitude", display_unit="deg"),
    VariableSpec("frequency", "parameter", "1/s", 0.25, "sine: frequency in Hz (the paper's 0.5*pi rad/s)", "nonnegative"),
    VariableSpec("phase", "parameter", "rad", 0.0, "sine: phase at t = 0"),
    VariableSpec("ramp_times", "parameter", "", "0,1", "ramps: comma-separated corner times in s, increasing", "any"),
    VariableSpec("ramp_angles", "parameter", "", "15,30", "ramps: comma-separated corner angles in degrees", "any"),
)


def default_parameters() -> dict:
    return {spec.name: spec.start for spec in PARAMETERS}


def parse_ramps(times_text: str, angles_text: str) -> tuple:
    """Corner times (s) and angles (rad) of the ramps shape, checked; raises ParameterError."""
    try:
        times = [float(v) for v in str(times_text).split(",")]
    except ValueError:
        raise ParameterError("ramp_times", times_text, "must be comma-separated numbers") from None
    try:
        angles = [float(v) * DEG for v in str(angles_text).split(",")]
    except ValueError:
        raise ParameterError("ramp_angles", angles_text, "must be comma-separated numbers") from None
    if len(times) != len(angles):
        raise ParameterError("ramp_angles", angles_text, f"has {len(angles)} values but ramp_times has {len(times)}")
    if not all(math.isfinite(v) for v in times + angles):
        raise ParameterError("ramp_times", times_text, "values must be finite")
    if any(b <= a for a, b in zip(times, times[1:])):
        raise ParameterError("ramp_times", times_text, "must be strictly increasing")
    return tuple(times), tuple(angles)


def validate_parameters(params: dict) -> None:
    validate_values(PARAMETERS, params)
    if params["shape"] == "ramps":
        parse_ramps(params["ramp_times"], params["ramp_angles"])


def make_reference(params: dict):
    """Return ref(t) -> (theta, omega, alpha, jerk) for the shape that `params` selects."""
    validate_parameters(params)
    shape = params["shape"]
    if shape == "sine":
        offset, amp, ph = params["offset"], params["amplitude"], params["phase"]
        w = 2.0 * math.pi * params["frequency"]
        sin, cos = math.sin, math.cos

        def ref(t):
            a = w * t + ph
            s, c = sin(a), cos(a)
            return offset + amp * s, amp * w * c, -amp * w * w * s, -amp * w * w * w * c

        return ref
    if shape == "step":
        start, end, t0 = params["theta_start"], params["theta_end"], params["t_start"]
        return lambda t: (start if t < t0 else end, 0.0, 0.0, 0.0)
    if shape in ("quintic", "septic"):
        return _point_to_point(params["theta_start"], params["theta_end"], params["t_start"], params["duration"], shape)
    return _ramps(*parse_ramps(params["ramp_times"], params["ramp_angles"]))


def _point_to_point(start, end, t0, duration, order):
    """Rest-to-rest move; quintic has continuous acceleration, septic also continuous jerk."""
    delta = end - start
    T = duration
    if order == "quintic":
        coeffs = (10.0, -15.0, 6.0)  # tau^3, tau^4, tau^5
        first_power = 3
    else:
        coeffs = (35.0, -84.0, 70.0, -20.0)  # tau^4 .. tau^7
        first_power = 4

    def ref(t):
        tau = (t - t0) / T
        if tau <= 0.0:
            return start, 0.0, 0.0, 0.0
        if tau >= 1.0:
            return end, 0.0, 0.0, 0.0
        s = ds = dds = ddds = 0.0
        for k, c in enumerate(coeffs):
            n = first_power + k
            s += c * tau ** n
            ds += c * n * tau ** (n - 1)
            dds += c * n * (n - 1) * tau ** (n - 2)
            ddds += c * n * (n - 1) * (n - 2) * tau ** (n - 3)
        return start + delta * s, delta * ds / T, delta * dds / T ** 2, delta * ddds / T ** 3

    return ref


def _ramps(times, angles):
    def ref(t):
        if t <= times[0]:
            return angles[0], 0.0, 0.0, 0.0
        for k in range(1, len(times)):
            if t < times[k]:
                slope = (angles[k] - angles[k - 1]) / (times[k] - times[k - 1])
                return angles[k - 1] + slope * (t - times[k - 1]), slope, 0.0, 0.0
        return angles[-1], 0.0, 0.0, 0.0

    return ref
