"""The native layer's Model Exchange plan: what a slave hands our FMI layer once, at the exit of
initialization, so that the layer serves the hot calls of a Model Exchange host itself
(fmu_build/native/slave_model_exchange.c, which declares the same structure).

Standard library only (ctypes): packed into the FMUs that offer Model Exchange.

The slave owns every array the plan points to and keeps them alive; it changes their contents
in place (a mode set at an event, new constants after a tunable parameter changed), never their
addresses, so the layer reads the plan once. The layer:
- writes the host's continuous states into ``states`` (fmi2SetContinuousStates), reads them back;
- computes the derivatives by ``rates`` (a C function, int rates(P, x, u0, u1, dx) -> status) of
  the first n_rhs_states states, or where it is NULL (or returns a status) by the slave's
  fmi2_me_rates(); the states after them are counters: rate 1 while any of their terms
  sign * (x[state] - threshold) >= 0 holds, else 0; a state whose rate_modes entry is not NaN
  has that rate instead (a mode the slave set at an event: a state held);
- computes the event indicators by ``indicators`` (int indicators(P, x, u0, u1, dx, z_raw)), or
  the slave's fmi2_me_indicators(): each is the mode value where indicator_modes holds one (not
  NaN), else (z_raw - indicator_offsets) / indicator_scales, and +1 where z_raw is NaN (a
  comparison not reached);
- reads the two inputs u0, u1 from the slave's value store by name at each call.
"""
import ctypes

PLAN_ABI = 1
MAX_COUNTERS = 4
MAX_TERMS = 4  # per counter


class ModelExchangePlan(ctypes.Structure):
    _fields_ = [
        ("abi", ctypes.c_int32),
        ("n_states", ctypes.c_int32),
        ("n_rhs_states", ctypes.c_int32),
        ("n_indicators", ctypes.c_int32),
        ("states", ctypes.c_void_p),
        ("nominals", ctypes.c_void_p),
        ("rates", ctypes.c_void_p),
        ("indicators", ctypes.c_void_p),
        ("constants", ctypes.c_void_p),
        ("indicator_scales", ctypes.c_void_p),
        ("indicator_modes", ctypes.c_void_p),
        ("indicator_offsets", ctypes.c_void_p),
        ("rate_modes", ctypes.c_void_p),
        ("n_counters", ctypes.c_int32),
        ("counter_terms", ctypes.c_int32 * MAX_COUNTERS),
        ("term_state", ctypes.c_int32 * (MAX_COUNTERS * MAX_TERMS)),
        ("term_threshold", ctypes.c_double * (MAX_COUNTERS * MAX_TERMS)),
        ("term_sign", ctypes.c_double * (MAX_COUNTERS * MAX_TERMS)),
    ]


def doubles(values):
    """A ctypes array of doubles holding values (the slave keeps it, the plan points to it)."""
    values = list(values)
    return (ctypes.c_double * max(len(values), 1))(*values)


def make_plan(states, nominals, n_rhs_states, constants, scales, modes, offsets, rate_modes, counters, rates=None,
              indicators=None):
    """The plan over the slave's arrays (ctypes arrays of doubles it keeps): counters is one
    tuple of (state index, threshold, sign) terms per counter state (after the rhs states);
    rates and indicators are C function addresses or None (the layer calls the slave)."""
    if len(counters) > MAX_COUNTERS or any(len(terms) > MAX_TERMS for terms in counters):
        raise ValueError(f"at most {MAX_COUNTERS} counters of {MAX_TERMS} terms each")
    plan = ModelExchangePlan()
    plan.abi = PLAN_ABI
    plan.n_states = len(states)
    plan.n_rhs_states = n_rhs_states
    plan.n_indicators = len(scales)
    plan.states = ctypes.addressof(states)
    plan.nominals = ctypes.addressof(nominals)
    plan.rates = rates
    plan.indicators = indicators
    plan.constants = ctypes.addressof(constants) if constants is not None else None
    plan.indicator_scales = ctypes.addressof(scales)
    plan.indicator_modes = ctypes.addressof(modes)
    plan.indicator_offsets = ctypes.addressof(offsets)
    plan.rate_modes = ctypes.addressof(rate_modes)
    plan.n_counters = len(counters)
    for c, terms in enumerate(counters):
        plan.counter_terms[c] = len(terms)
        for j, (index, threshold, sign) in enumerate(terms):
            plan.term_state[c * MAX_TERMS + j] = index
            plan.term_threshold[c * MAX_TERMS + j] = threshold
            plan.term_sign[c * MAX_TERMS + j] = sign
    return plan
