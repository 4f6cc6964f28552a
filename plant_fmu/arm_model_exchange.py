"""The arm as a Model Exchange model: its continuous states, their nominal values, the two time
integrals, and the cavitation floor as a mode entered and left at events (docs/model.md,
"Switches and events"). Pure Python, standard library only (packed into the ME FMU).

In co-simulation the floor is a clamp after each internal step (arm_integration.ArmIntegrator).
A Model Exchange host integrates with its own solver and must not see a state jump between
events, so here the floor is a mode per chamber: a chamber whose pressure reaches p_vapor while
its unclamped rate is negative is set to p_vapor at that event and held: its rate is 0 by the
mode (not by the right-hand side's own test, p <= p_vapor and p_dot < 0, which would let a
rate between 0 and the release rate lift it off the floor unseen); it is released at the event where
that unclamped rate exceeds RELEASE_FRACTION of its scale (a hysteresis: released where the
rate only grazes zero, a chamber would be held and released again and again within nanoseconds,
thousands of events, as measured on +40 mA at 0.889 s). While held, the floor's indicator is
replaced by -1 (the chamber is at the floor) and the unclamped rate's indicator is offset by
that release rate.
"""
import math

from plant_fmu import arm_model, arm_switches

# The kernel's five states, then the two time integrals (s) the co-simulation FMU reports.
STATE_NAMES = arm_model.STATE_NAMES + ("cavitation_time", "relief_time")
RHS_STATES = len(arm_model.STATE_NAMES)
# Nominal values (units of each state): a host's absolute tolerance is nominal * rtol (fmpy),
# so a pressure's is 1e7 Pa * rtol, an angle's 1 rad * rtol; the spool's 1e-3 m is its travel at 2 mA.
NOMINALS = (1.0, 1.0, 1e7, 1e7, 1e-3, 1.0, 1.0)
# The chambers' states and, for each, the labels of its floor switch and of its unclamped rate's.
CHAMBERS = ((2, "pressure_rate(beta1, V1, inflow1, p1): p <= p_vapor", "pressure_rate(beta1, V1, inflow1, p1): rate < 0.0"),
            (3, "pressure_rate(beta2, V2, inflow2, p2): p <= p_vapor", "pressure_rate(beta2, V2, inflow2, p2): rate < 0.0"))
# While a chamber is held, its floor indicator reads this (on the floor's side: no sign change).
HELD_FLOOR_INDICATOR = -1.0
# A held chamber is released where its unclamped rate exceeds this fraction of the rate's scale
# (arm_switches.switch_scales: (Ps - Pr) / tau_v, so 1.26e4 Pa/s with the defaults: held
# instead of rising, a chamber lags by at most that rate times the time held).
RELEASE_FRACTION = 1e-6


def counter_rules(params: dict) -> tuple:
    """For each time integral (cavitation_time, relief_time): the terms (state index, threshold
    Pa, sign) whose sign * (state - threshold) >= 0 makes its rate 1 (else 0): a chamber at or
    below p_vapor; a chamber at or above the relief setting (as the co-simulation FMU counts)."""
    floor, setting = params["p_vapor"], arm_model.relief_setting(params)
    return (((2, floor, -1.0), (3, floor, -1.0)), ((2, setting, 1.0), (3, setting, 1.0)))


def counter_rates(rules: tuple, state) -> tuple:
    """The time integrals' rates (1 or 0) at state by counter_rules."""
    return tuple(1.0 if any(sign * (state[index] - threshold) >= 0.0 for index, threshold, sign in terms) else 0.0
                 for terms in rules)


def indicator_layout(switches: tuple, params: dict) -> tuple:
    """(scales, floor slot of each chamber, rate slot of each chamber) for the switches
    (arm_switches.switches()): the scale of each indicator, and where CHAMBERS's are. A held
    chamber's release rate (Pa/s) is RELEASE_FRACTION * scales[its rate slot]."""
    scales = arm_switches.switch_scales(params)
    missing = sorted({s.key for s in switches} - set(scales))
    if missing:
        raise ValueError(f"no scale for the switch quantities {', '.join(missing)} (arm_switches.switch_scales)")
    labels = [s.label for s in switches]
    floors = tuple(labels.index(floor) for _, floor, _ in CHAMBERS)
    rates = tuple(labels.index(rate) for _, _, rate in CHAMBERS)
    return tuple(scales[s.key] for s in switches), floors, rates


def scaled_indicators(raw, scales, modes, offsets) -> list:
    """The indicators a host sees: a mode's value where one is set (not NaN), else
    (raw - offset) / scale, and +1 for a comparison the state does not reach (raw NaN: a branch
    not taken)."""
    return [mode if mode == mode else (1.0 if value != value else (value - offset) / scale)
            for value, scale, mode, offset in zip(raw, scales, modes, offsets)]


def settle_cavitation(params: dict, state: list, held: list, raw_at, rate_slots: tuple, release_rates: tuple) -> bool:
    """The cavitation floor's event update, in place: each chamber not held whose pressure is at
    or below p_vapor is set to p_vapor (the co-simulation clamp), and held if its unclamped rate
    there is negative; each held chamber whose unclamped rate exceeds its release rate (Pa/s,
    one per chamber) is released. raw_at(state) gives (rates, raw indicators) at a state,
    rate_slots where each chamber's unclamped rate is among them (indicator_layout). Returns
    whether a state changed."""
    floor = params["p_vapor"]
    changed = False
    for k, (index, _, _) in enumerate(CHAMBERS):
        if not held[k] and state[index] < floor:
            state[index] = floor
            changed = True
    _, raw = raw_at(state)
    for k, (index, _, _) in enumerate(CHAMBERS):
        unclamped = raw[rate_slots[k]]  # p_dot - 0.0, reached while the chamber is at the floor
        if not held[k] and state[index] <= floor and unclamped < 0.0:
            held[k] = True
        elif held[k] and unclamped > release_rates[k]:
            held[k] = False
    return changed
