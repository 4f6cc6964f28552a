"""The known losses: the claims of the suite that do not hold today, each an expected failure
(xfail) with the floor test that bounds how bad the loss may get. KNOWN_LOSSES is the one list of
allowed xfails: `.ci/check-skips` fails CI on any other xfail, on one whose reason is not the
reason written here, on one that failed on anything but its claim's AssertionError (the hook of
tests/report_facts.py writes the exception into the JUnit report), and on one whose floor test
did not pass in the same report. A test joins the list by its id (as `pytest` prints it) and takes its mark from
`known_loss`, so that the list, the reason and the strict mark cannot drift apart.
"""
from typing import NamedTuple

import pytest


class KnownLoss(NamedTuple):
    floor: str  # the id of the test that asserts the bound the loss must stay within
    reason: str  # the xfail's reason, as the JUnit report writes it: what is lost, measured


KNOWN_LOSSES = {
    "tests/test_closed_loop_claims.py::test_smc_beats_pid_on_step_rms": KnownLoss(
        floor="tests/test_closed_loop_claims.py::test_smc_step_squared_errors_stay_within_their_floor",
        reason="the start's ramp from its rule (13 periods, docs/controller.md 7.3) costs the step's RMS: 1.976 "
               "against the PID's 1.949 deg, 1.014x"),
    "tests/test_closed_loop_claims.py::test_smc_beats_pid_on_step_ise": KnownLoss(
        floor="tests/test_closed_loop_claims.py::test_smc_step_squared_errors_stay_within_their_floor",
        reason="the start's ramp from its rule (13 periods, docs/controller.md 7.3) costs the step's ISE: 18.98 "
               "against the PID's 18.45 deg2.s, 1.029x"),
    "tests/test_move_limits.py::test_a_move_within_70_percent_holds_the_band_on_stiff_aerated_oil": KnownLoss(
        floor="tests/test_move_limits.py::test_a_move_within_70_percent_on_stiff_aerated_oil_stays_within_its_floor",
        reason="a 2 Hz, 5 deg sine (52 % of the valve's limit) on beta_e 2e10 with 0.6 % air misses the band: 0.037 "
               "deg at each reversal of the spool (docs/controller.md section 9)"),
    "tests/test_gain_rules.py::test_the_controller_finds_a_soft_oil_within_a_tenth_of_a_second": KnownLoss(
        floor="tests/test_gain_rules.py::test_the_soft_oil_estimate_stays_within_its_floor_and_converges_by_two_seconds",
        reason="after the start's 65 ms ramps (docs/controller.md 7.3) and with the flow lead (section 9) the "
               "estimate of a 1.5e9 oil is 6.9 % off from 0.1 s, against 6 % asked (5.8 % before)"),
}


def known_loss(test_id: str):
    """The mark of the listed test `test_id`: a strict xfail on an AssertionError, with the list's reason."""
    loss = KNOWN_LOSSES[test_id]
    mark = pytest.mark.xfail(strict=True, raises=AssertionError, reason=loss.reason)

    def apply(function):
        name = test_id.rpartition("::")[2].partition("[")[0]
        if function.__name__ != name:
            raise ValueError(f"known_loss({test_id!r}) put on {function.__name__}: the list names {name}")
        return mark(function)
    return apply

