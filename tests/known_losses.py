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


# The SMC against the PID's rule told the scenarios' oil (beta_e 15e9): the losses share their floor.
TOLD_THE_OIL = "against the PID told the oil (its rule for 15e9, docs/controller.md 7.4) the SMC's start loses "
TOLD_THE_OIL_FLOOR = "tests/test_closed_loop_claims.py::test_smc_against_the_pid_told_the_oil_stays_within_its_floor"

# (scenario, metric's short name, measured text of the SMC against the PID) of each such loss.
TOLD_THE_OIL_LOSSES = (
    ("sine", "iae", "IAE: 0.783 against 0.492 deg.s, 1.59x"),
    ("sine", "rms", "RMS: 0.652 against 0.521 deg, 1.25x"),
    ("sine", "ise", "ISE: 4.11 against 2.57 deg2.s, 1.60x"),
    ("step", "iae", "IAE: 1.768 against 1.280 deg.s, 1.38x"),
    ("step", "rms", "RMS: 1.976 against 1.629 deg, 1.21x"),
    ("step", "ise", "ISE: 18.98 against 12.72 deg2.s, 1.49x"),
    ("step", "itae", "ITAE: 0.130 against 0.082 deg.s2, 1.58x"),
)

# The SMC against the PID at its defaults (its rule's gains scheduled on its bulk-modulus estimate):
# the same metrics, the same physics, each within 0.8 % of the PID told the oil's (through the FMUs).
AT_ITS_DEFAULTS = ("against the PID at its defaults (its rule scheduled on its bulk-modulus estimate, docs/controller.md 7.4) "
                   "the SMC's start loses ")
AT_ITS_DEFAULTS_FLOOR = "tests/test_closed_loop_claims.py::test_smc_against_the_pid_at_its_defaults_stays_within_its_floor"
AT_ITS_DEFAULTS_LOSSES = (
    ("sine", "iae", "IAE: 0.783 against 0.492 deg.s, 1.59x"),
    ("sine", "rms", "RMS: 0.652 against 0.522 deg, 1.25x"),
    ("sine", "ise", "ISE: 4.11 against 2.59 deg2.s, 1.59x"),
    ("step", "iae", "IAE: 1.768 against 1.278 deg.s, 1.38x"),
    ("step", "rms", "RMS: 1.976 against 1.630 deg, 1.21x"),
    ("step", "ise", "ISE: 18.98 against 12.74 deg2.s, 1.49x"),
    ("step", "itae", "ITAE: 0.130 against 0.081 deg.s2, 1.59x"),
)

KNOWN_LOSSES = {
    **{f"tests/test_closed_loop_claims.py::test_smc_beats_the_pid_at_its_defaults_on_{scenario}_{metric}": KnownLoss(
        floor=AT_ITS_DEFAULTS_FLOOR, reason=f"{AT_ITS_DEFAULTS}the {scenario}'s {measured} (section 8)")
       for scenario, metric, measured in AT_ITS_DEFAULTS_LOSSES},
    "tests/test_closed_loop_claims.py::test_smc_settles_before_pid_on_sine": KnownLoss(
        floor="tests/test_closed_loop_claims.py::test_smc_settles_on_sine_within_its_floor",
        reason="the PID at its defaults is in the sine's 0.02 deg band at 0.20 s, the SMC's pressure-limited start at 0.25 s "
               "(docs/controller.md 7.4)"),
    **{f"tests/test_closed_loop_claims.py::test_smc_beats_the_pid_told_the_oil_on_{scenario}_{metric}": KnownLoss(
        floor=TOLD_THE_OIL_FLOOR, reason=f"{TOLD_THE_OIL}the {scenario}'s {measured} (section 8)")
       for scenario, metric, measured in TOLD_THE_OIL_LOSSES},
    "tests/test_move_limits.py::test_a_move_within_70_percent_holds_the_band_on_stiff_aerated_oil": KnownLoss(
        floor="tests/test_move_limits.py::test_a_move_within_70_percent_on_stiff_aerated_oil_stays_within_its_floor",
        reason="a 2 Hz, 5 deg sine (52 % of the valve's limit) on beta_e 2e10 with 0.6 % air misses the band: 0.037 "
               "deg at each reversal of the spool (docs/controller.md section 9)"),
    "tests/test_control_laws.py::test_pid_defaults_keep_10_bar_on_the_heavy_aerated_unseen_step": KnownLoss(
        floor="tests/test_control_laws.py::test_pid_defaults_on_the_heavy_aerated_unseen_step_stays_within_its_floor",
        reason="the PID at its defaults, gains scheduled on its bulk-modulus estimate, brakes the step on beta_e 9.51e9, "
               "M 31.9 kg, 0.8 % air down to 6.2 bar, against 10 bar asked (docs/controller.md 7.4)"),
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

