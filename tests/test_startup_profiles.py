"""The pressure-limited start-up (controller_fmu/startup_profiles.py) against hand values.

Steady metering, nominal parameters, p_margin = 10 bar (pressures in bar, r = A2/A1 = 0.5,
(A1/A2)^2 = 4): extending, p_L <= (315 - 4 10) - 0.5 10 = 270 and p_L >= 10 - 0.5 (315 - 10)/4
= -28.125; retracting, p_L <= 315 - 0.5 (315 - 315/4) = 196.875 and p_L >= 10 - 0.5 (315 - 10/4)
= -146.25. The arm held at mid-stroke (22.5 deg): p_hold = C2 cos 22.5 deg / (A1 J) =
627.84 0.92388 / (0.002 0.43755) = 6.628 bar; one bar of load pressure is A1 J / C1 = 0.7632 rad/s2.
"""
import math

import pytest

from controller_fmu import sliding_mode_law, startup_profiles
from plant_fmu import arm_model

PER_BAR = 0.002 * 0.4375516 / ((22.0 + 20.0 / 3.0) * 4.0) * 1e5  # rad/s2 per bar of load pressure
P_HOLD = (32.0 * 9.81 * 2.0) * math.cos(math.radians(22.5)) / (0.002 * 0.4375516) / 1e5  # bar


def test_hand_values():
    assert PER_BAR == pytest.approx(0.7632, rel=1e-3)
    assert P_HOLD == pytest.approx(6.628, rel=1e-3)


def test_accelerations_by_hand():
    p = sliding_mode_law.default_parameters()
    limits = arm_model.metered_accelerations(p, 10e5, 1.0)
    assert limits[1] == pytest.approx(((270.0 - P_HOLD) * PER_BAR, (P_HOLD + 28.125) * PER_BAR), rel=1e-5)
    assert limits[-1] == pytest.approx(((P_HOLD + 146.25) * PER_BAR, (196.875 - P_HOLD) * PER_BAR), rel=1e-5)
    # Derating scales all four; a heavier planned payload leaves less to spare.
    half = arm_model.metered_accelerations(p, 10e5, 0.5)
    assert half[1][1] == pytest.approx(0.5 * limits[1][1], rel=1e-12)
    heavy = arm_model.metered_accelerations(p, 10e5, 1.0, payload_margin=0.5)
    assert heavy[1][0] < limits[1][0] and heavy[1][1] < limits[1][1]


def _levels(plan):
    """(from, to, duration) of each segment of a plan."""
    return [(a, b, T) for _, T, _, _, a, b in plan]


def _end(plan):
    return plan[-1][0] + plan[-1][1]


def test_plan_held_at_both_bounds_by_hand():
    """e0 = -0.5 rad (arm below), at rest, accel 100 and decel 20 rad/s2, ramps of 0.01 s. Each half
    is symmetric in time, so it covers (its end speed / 2) x its duration: towards the reference
    v1 (0.02 + h1) / 2 with h1 = v1/100 - 0.01, against it v1 (0.02 + h2) / 2 with h2 = v1/20 - 0.01.
    Their sum is 0.5: 0.03 v1^2 + 0.01 v1 - 0.5 = 0, v1 = (-0.01 + sqrt(1e-4 + 0.06)) / 0.06."""
    v1 = (-0.01 + math.sqrt(1e-4 + 0.06)) / 0.06
    assert v1 == pytest.approx(3.91922, rel=1e-5)
    plan = startup_profiles.pressure_limited_plan(-0.5, 0.0, {1: (100.0, 20.0), -1: (1.0, 1.0)}, 0.01)
    expected = [(0.0, 100.0, 0.01), (100.0, 100.0, v1 / 100 - 0.01), (100.0, 0.0, 0.01),
                (0.0, -20.0, 0.01), (-20.0, -20.0, v1 / 20 - 0.01), (-20.0, 0.0, 0.01)]
    for got, want in zip(_levels(plan), expected, strict=True):
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12)
    assert _end(plan) == pytest.approx(0.02 + 0.06 * v1, rel=1e-9)
    assert startup_profiles.pressure_limited_offset(0.5 * _end(plan) - 1e-12, plan)[1] < v1 + 1e-9


def test_a_move_down_held_at_both_bounds_by_hand():
    """The mirror of the move up above: e0 = +0.5 rad (arm above), the bounds of a move down
    (100, 20) rad/s2, ramps of 0.01 s: the same levels with the signs turned, v1 = -3.91922 rad/s."""
    v1 = (-0.01 + math.sqrt(1e-4 + 0.06)) / 0.06
    plan = startup_profiles.pressure_limited_plan(0.5, 0.0, {1: (1.0, 1.0), -1: (100.0, 20.0)}, 0.01)
    expected = [(0.0, -100.0, 0.01), (-100.0, -100.0, v1 / 100 - 0.01), (-100.0, 0.0, 0.01),
                (0.0, 20.0, 0.01), (20.0, 20.0, v1 / 20 - 0.01), (20.0, 0.0, 0.01)]
    for got, want in zip(_levels(plan), expected, strict=True):
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12)
    assert startup_profiles.pressure_limited_offset(0.01 + v1 / 100, plan)[1] == pytest.approx(-v1, rel=1e-9)


def test_a_short_move_only_ramps_by_hand():
    """e0 = +0.02 rad, at rest, ramps of 0.05 s, bounds far above what it needs (a move down): no
    level is held. A half of two ramps changes the speed by its level x 0.05 and, lasting 0.1 s,
    covers its end speed x 0.1 / 2: 2 x 0.05 v1 = -0.02, v1 = -0.2 rad/s, levels -/+ 4 rad/s2."""
    plan = startup_profiles.pressure_limited_plan(0.02, 0.0, {1: (1.0, 1.0), -1: (50.0, 80.0)}, 0.05)
    expected = [(0.0, -4.0, 0.05), (-4.0, 0.0, 0.05), (0.0, 4.0, 0.05), (4.0, 0.0, 0.05)]
    for got, want in zip(_levels(plan), expected, strict=True):
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12)


def test_the_plan_starts_from_the_arms_acceleration_and_ends_at_rest_at_zero():
    """From (e0, e0_dot, a0) to rest at 0, no level beyond its bound, every ramp `ramp` long; the
    velocity after the first half is e0_dot + (a0 + P1) ramp/2 + P1 hold + P1 ramp/2 (the mean of a
    half-cosine change of level is the mean of its two levels)."""
    limits = {1: (100.0, 20.0), -1: (80.0, 90.0)}
    for e0, e0_dot, a0 in ((-0.26, 0.0, 37.0), (-0.13, -0.2, 37.0), (-0.26, 0.0, -40.0), (0.2, 0.0, 0.0),
                           (0.05, 0.1, 10.0), (0.3, 0.0, -60.0)):
        plan = startup_profiles.pressure_limited_plan(e0, e0_dot, limits, 0.05, a0)
        accel, decel = limits[-1 if e0 > 0 else 1]
        assert startup_profiles.pressure_limited_offset(0.0, plan) == pytest.approx((e0, e0_dot, a0, 0.0), abs=1e-12)
        end = startup_profiles.pressure_limited_offset(_end(plan) - 1e-9, plan)
        assert end[:3] == pytest.approx((0.0, 0.0, 0.0), abs=1e-8)
        assert startup_profiles.pressure_limited_offset(_end(plan), plan) == (0.0, 0.0, 0.0, 0.0)
        levels = _levels(plan)
        P1 = levels[0][1]
        assert abs(P1) <= accel * (1 + 1e-12) and all(abs(b) <= decel * (1 + 1e-12) for a, b, T in levels[-3:])
        hold1 = levels[1][2] if levels[1][0] == levels[1][1] else 0.0
        ramps = [T for a, b, T in levels if a != b]
        assert ramps == pytest.approx([0.05] * len(ramps), rel=1e-12)
        v1 = e0_dot + 0.5 * (a0 + P1) * 0.05 + P1 * hold1 + 0.5 * P1 * 0.05
        t_half = 0.1 + hold1
        assert startup_profiles.pressure_limited_offset(t_half, plan)[1] == pytest.approx(v1, rel=1e-9, abs=1e-12)
        assert startup_profiles.pressure_limited_offset(t_half, plan)[2] == pytest.approx(0.0, abs=1e-9)


def test_offset_derivatives_are_consistent():
    """Each returned derivative is the finite difference of the one before, across every junction."""
    plan = startup_profiles.pressure_limited_plan(-0.5, 0.1, {1: (60.0, 20.0), -1: (1.0, 1.0)}, 0.05, 30.0)
    h = 1e-6
    times = [t0 + d for t0, *_ in plan[1:] for d in (-1e-3, 1e-3)] + [0.01, 0.5 * _end(plan)]
    for t in times:
        value = [startup_profiles.pressure_limited_offset(t + d, plan) for d in (-h, 0.0, h)]
        for order in range(3):
            assert (value[2][order] - value[0][order]) / (2 * h) == pytest.approx(value[1][order + 1], rel=1e-5, abs=1e-5)


def test_no_plan_where_none_exists():
    assert startup_profiles.pressure_limited_plan(0.0, 0.0, {1: (1.0, 1.0), -1: (1.0, 1.0)}, 0.1) is None
    assert startup_profiles.pressure_limited_plan(-0.1, 0.0, {1: (1.0, -1.0), -1: (1.0, 1.0)}, 0.1) is None
    with pytest.raises(ValueError, match="ramp"):
        startup_profiles.pressure_limited_plan(-0.1, 0.0, {1: (1.0, 1.0), -1: (1.0, 1.0)}, 0.0)


def test_the_bounds_are_the_valves_steady_metering_on_another_cylinder():
    """A cylinder of another area ratio (A2/A1 = 0.6), a tank pressure of 3 bar, another stroke:
    at each bound both orifices pass the flows of the same piston speed at the same opening,
    sqrt(Ps - p1) / A1 = sqrt(p2 - Pr) / A2 extending and sqrt(p1 - Pr) / A1 = sqrt(Ps - p2) / A2
    retracting, with the pressure at the limit the bound names (p_margin, or the supply)."""
    p = dict(sliding_mode_law.default_parameters(), A2=0.0012, Pr=3e5, L0=0.9)
    Ps, Pr, A1, A2, margin = p["Ps"], p["Pr"], p["A1"], p["A2"], 12e5
    from plant_fmu import arm_model
    _, J, _ = arm_model.cylinder_geometry(p, p["theta_mid_stroke"])
    C1, C2 = arm_model.inertia_and_gravity(p)
    p_hold = C2 * math.cos(p["theta_mid_stroke"]) / (A1 * J)
    per_pa = A1 * J / C1
    limits = arm_model.metered_accelerations(p, margin, 1.0)
    r = A2 / A1
    ext_max = p_hold + limits[1][0] / per_pa      # p2 at the margin
    ext_min = p_hold - limits[1][1] / per_pa      # p1 at the margin
    ret_min = p_hold - limits[-1][0] / per_pa     # p1 at the margin
    ret_max = p_hold + limits[-1][1] / per_pa     # p1 at the supply
    for p_load, p2 in ((ext_max, margin), (ext_min, None)):
        if p2 is None:
            p1 = margin
            p2 = (p1 - p_load) / r
        else:
            p1 = p_load + r * p2
        assert math.sqrt(Ps - p1) / A1 == pytest.approx(math.sqrt(p2 - Pr) / A2, rel=1e-9)
    for p_load, p1 in ((ret_min, margin), (ret_max, Ps)):
        p2 = (p1 - p_load) / r
        assert math.sqrt(p1 - Pr) / A1 == pytest.approx(math.sqrt(Ps - p2) / A2, rel=1e-9)


def test_a_plan_that_would_start_against_the_reference_is_refused():
    """Moving already fast towards the reference (e0 = -0.01 rad, e0_dot = +2 rad/s): even stopping
    within one ramp (0.1 s, at -20 rad/s2) covers 0.1 rad, past the reference."""
    assert startup_profiles.pressure_limited_plan(-0.01, 2.0, {1: (100.0, 20.0), -1: (1.0, 1.0)}, 0.1) is None
    # An acceleration towards the reference that fading it out alone carries past it.
    assert startup_profiles.pressure_limited_plan(-0.001, 0.0, {1: (100.0, 20.0), -1: (1.0, 1.0)}, 0.05, 37.0) is None


def test_a_start_that_only_a_harder_stop_would_save_is_refused():
    """e0 = -0.1 rad with the arm at 1 rad/s towards the reference and a stop bound of 5 rad/s2:
    the first half must bring the speed down at up to 1/0.05 = 20 rad/s2 against the reference."""
    assert startup_profiles.pressure_limited_plan(-0.1, 1.0, {1: (100.0, 5.0), -1: (1.0, 1.0)}, 0.05) is None
    assert startup_profiles.pressure_limited_plan(-0.1, 1.0, {1: (100.0, 40.0), -1: (1.0, 1.0)}, 0.05) is not None


def test_a_bound_must_be_positive_to_plan_and_any_positive_one_plans():
    for accel, decel in ((0.0, 20.0), (20.0, 0.0)):
        assert startup_profiles.pressure_limited_plan(-0.1, 0.0, {1: (accel, decel), -1: (1.0, 1.0)}, 1e-3) is None
    plan = startup_profiles.pressure_limited_plan(-0.1, 0.0, {1: (0.5, 0.5), -1: (1.0, 1.0)}, 1e-3)
    assert plan is not None and _levels(plan)[0][1] == 0.5 and _levels(plan)[3][1] == -0.5
    # and it still ends at rest at 0: each half covers v1 (2 ramp + hold) / 2 with hold = v1/0.5 - ramp,
    # so 2 v1 (ramp + v1/0.5) / 2 = 0.1, v1 = 0.22311 rad/s (a bound this small is held at a low speed)
    v1 = (-1e-3 + math.sqrt(1e-6 + 4 * 2.0 * 0.1)) / (2 * 2.0)
    assert startup_profiles.pressure_limited_offset(_end(plan) - 1e-12, plan)[:2] == pytest.approx((0.0, 0.0), abs=1e-9)
    assert max(startup_profiles.pressure_limited_offset(t, plan)[1] for t in (0.5 * _end(plan), 0.5 * _end(plan) + 1e-4)) == pytest.approx(v1, rel=1e-6)


def test_the_start_is_refused_exactly_where_its_first_level_passes_the_stop_bound():
    """e0 = -0.1 rad with the arm at 1 rad/s towards the reference: the first half has to take speed
    off, against the reference. Over stop bounds D from 1 to 60 rad/s2, every plan given keeps its
    first level within D, and the plans refused are those whose first level would pass it: a plan
    exists from some D on, and just below that D there is none."""
    bounds = [1.0 + 0.5 * k for k in range(119)]
    plans = {D: startup_profiles.pressure_limited_plan(-0.1, 1.0, {1: (100.0, D), -1: (1.0, 1.0)}, 0.05) for D in bounds}
    given = [D for D, plan in plans.items() if plan is not None]
    assert given and given[0] > bounds[0]
    assert all(plans[D] is not None for D in bounds if D >= given[0])
    for D in given:
        P1 = _levels(plans[D])[0][1]
        assert -P1 <= D * (1 + 1e-9)
    # at the first D that plans, the first level is near it: the refusal is at the bound, not far below
    assert -_levels(plans[given[0]])[0][1] > 0.9 * given[0]


# The start's ramp rule (docs/controller.md section 7.3), by hand for the shipped model (M 22 kg,
# beta_e 15e9 initial estimate, beta_e_max 5e10, tau_v 2.5 ms, p_margin 10 bar, derating 0.8,
# payload 1.5 M, p_vapor -1 bar, Tc 5 ms):
# - the planned arm's C1 = (33 + 20/3) 4 = 158.667 kg.m2 against the model's 114.667: share
#   0.38372, plus 1 - 15e9/5e10 = 0.7: eps = 1.08372;
# - tau_fb = 5 ms / (1/3) + 1.5 x 5 ms + 2.5 ms = 25 ms;
# - with 1.5 M the hold is C2 = 43 9.81 2 = 843.66 N.m: p_hold = 843.66 0.92388 / (0.002 0.43755)
#   = 8.907 bar; the extending stop reaches p_L = 10 - 0.5 (315 - 10)/4 = -28.125 bar with the head
#   side at 10 bar, -1 - 0.5 (315 + 1)/4 = -40.5 bar with it at the floor: D/(D_floor - D) =
#   0.8 (8.907 + 28.125) / ((8.907 + 40.5) - 0.8 (8.907 + 28.125)) = 29.626 / 19.781 = 1.4977;
# - T_r = (pi/2) 1.08372 0.025 1.4977 = 0.063737 s: 12.75 periods, rounded up to 13 (0.065 s).
def test_ramp_rule_by_hand():
    p = sliding_mode_law.default_parameters()
    assert startup_profiles.feedforward_error_share(p, 0.5) == pytest.approx(1.08372, rel=1e-5)
    assert startup_profiles.pressure_feedback_lag(p, 0.005, 1.0 / 3.0) == pytest.approx(0.025, rel=1e-12)
    assert startup_profiles.startup_ramp_duration(p, 0.005, 1.0 / 3.0) == pytest.approx(0.065, rel=1e-12)
    # At Tc 2.5 ms: tau_fb = 7.5 + 3.75 + 2.5 = 13.75 ms, T_r = 0.063737 13.75/25 = 0.035055 s = 14.02
    # periods, 15 of them.
    assert startup_profiles.startup_ramp_duration(p, 0.0025, 1.0 / 3.0) == pytest.approx(0.0375, rel=1e-12)
    # No reserve to the floor left by the plan: refused, not a ramp of any length.
    with pytest.raises(ValueError, match="reserve"):
        startup_profiles.startup_ramp_duration(dict(p, startup_derating=1.0, p_margin=-1e5), 0.005, 1.0 / 3.0)


def test_the_law_starts_with_the_rule_s_ramp():
    """The controller's plan ramps over the rule's duration (the start chosen on the corners had 10
    periods: 0.05 s), and a model with a stiffer oil bound or a slower valve ramps longer."""
    p = sliding_mode_law.default_parameters()
    assert sliding_mode_law.SlidingModeController(p, 0.005).startup_move.ramp == pytest.approx(0.065, rel=1e-12)
    slower = sliding_mode_law.SlidingModeController(dict(p, tau_v=0.005), 0.005).startup_move.ramp
    assert slower == pytest.approx(math.ceil(0.063737 * 0.0275 / 0.025 / 0.005) * 0.005, rel=1e-9)
