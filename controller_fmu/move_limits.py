"""What the valve can physically make the arm follow (docs/controller.md section 9), pure Python.

Two limits, both at mid-stroke and in the valve's steady metering (both orifices at the same
opening), for a plant's parameters (the plant's payload M, supply, areas, valve gains):

- the velocity: at full spool (K_I i_max) the flow through the two orifices, with the load
  pressure that holds the arm against gravity, moves the piston at most at
  omega = (kq x_max / J) sqrt((Ps - r Pr - p_hold) / (A1^2 + r A2^2)) extending and
  (kq x_max / J) sqrt((p_hold - Pr + r Ps) / (A1^2 + r A2^2)) retracting (r = A2/A1; from
  A1 J omega = kq x sqrt(dp1), A2 J omega = kq x sqrt(dp2) and p_L = p1 - r p2 = p_hold);
- the acceleration: the load pressure the metering can give away from p_hold with every chamber
  at least P_RESERVE above tank pressure and none above the supply
  (arm_model.metered_accelerations, no derating, the plant's own payload): a move
  that starts and stops in both directions (a sine, or moves up and down) gets the smallest of the
  four, which for this cylinder is the stop of an extending piston (the head side empties:
  26.5 rad/s2 nominal; 35.1 with no reserve, where the metering would leave the head side at tank
  pressure and any transient cavitates it).
"""
import math

from plant_fmu import arm_model


def velocity_limits(params: dict, i_max: float) -> dict:
    """{+1: omega_max extending, -1: omega_max retracting} in rad/s at full spool K_I i_max
    (i_max mA), mid-stroke, the load pressure holding the arm against gravity (params: the plant's)."""
    A1, A2, Ps, Pr = params["A1"], params["A2"], params["Ps"], params["Pr"]
    r = A2 / A1
    theta = params["theta_mid_stroke"]
    _, J, _ = arm_model.cylinder_geometry(params, theta)
    p_hold = arm_model.holding_load_pressure(params, theta)
    scale = params["kq"] * params["K_I"] * i_max / J / math.sqrt(A1 * A1 + r * A2 * A2)
    return {1: scale * math.sqrt(max(Ps - r * Pr - p_hold, 0.0)), -1: scale * math.sqrt(max(p_hold - Pr + r * Ps, 0.0))}


# Pa (gauge): the chamber pressure kept in reserve for the transients the steady metering leaves
# out, the same as the SMC's start keeps (its p_margin default, docs/controller.md section 7.3).
P_RESERVE = 10e5


def acceleration_limit(params: dict, p_reserve: float = P_RESERVE) -> float:
    """The largest |acceleration| (rad/s2) the metering can both give and take in either direction
    with every chamber at least p_reserve (Pa gauge) and none above the supply (params: the plant's)."""
    bounds = arm_model.metered_accelerations(params, p_reserve, 1.0)
    return min(min(pair) for pair in bounds.values())


def following_limits(params: dict, i_max: float) -> tuple:
    """(omega_max rad/s, alpha_max rad/s2): the smaller velocity limit of the two directions and
    the acceleration limit, for a move that goes both ways."""
    return min(velocity_limits(params, i_max).values()), acceleration_limit(params)


def move_usage(peak_velocity: float, peak_acceleration: float, params: dict, i_max: float) -> float:
    """The larger of |peak velocity| / omega_max and |peak acceleration| / alpha_max (1: at the
    limit); docs/controller.md section 9 asks +-0.02 deg of every move at 0.7 or below."""
    omega_max, alpha_max = following_limits(params, i_max)
    return max(abs(peak_velocity) / omega_max, abs(peak_acceleration) / alpha_max)


def sine_peaks(amplitude: float, frequency: float) -> tuple:
    """(rad/s, rad/s2) peak velocity and acceleration of a sine of amplitude (rad) at frequency (Hz)."""
    w = 2.0 * math.pi * frequency
    return amplitude * w, amplitude * w * w


def point_to_point_peaks(distance: float, duration: float, order: str) -> tuple:
    """(rad/s, rad/s2) peaks of trajectory_fmu.trajectory_shapes' rest-to-rest quintic or septic move over
    distance (rad) in duration (s): quintic 15/8 and 10/sqrt(3), septic 35/16 and 7.51319 (the
    maximum of 420 u^2 (1 - u)^2 (1 - 2u), at u = (5 - sqrt 5)/10), times distance/duration and
    distance/duration^2."""
    velocity, acceleration = {"quintic": (15.0 / 8.0, 10.0 / math.sqrt(3.0)), "septic": (35.0 / 16.0, _SEPTIC_PEAK_ACCEL)}[order]
    return abs(distance) * velocity / duration, abs(distance) * acceleration / duration ** 2


def _septic_peak_acceleration() -> float:
    """max over u of s''(u) for s = 35u^4 - 84u^5 + 70u^6 - 20u^7: s'' = 420 u^2 (1 - u)^2 (1 - 2u) on
    u in [0, 1/2], whose extremum solves s''' = 0: 840 u (1 - u) (1 - 5u + 5u^2) = 0, u = (5 - sqrt 5)/10."""
    u = (5.0 - math.sqrt(5.0)) / 10.0
    return 420.0 * u * u - 1680.0 * u ** 3 + 2100.0 * u ** 4 - 840.0 * u ** 5


_SEPTIC_PEAK_ACCEL = _septic_peak_acceleration()
