"""What `.ci/check-skips` must know of a test that a JUnit report does not say, written into the
report as properties of the test case by the hook below (loaded by tests/conftest.py):

- XFAIL_RAISED: the exception an xfailed test raised (a report says only that it xfailed, and a
  non-strict xfail passes on any exception, a missing file too);
- SKIPPED_BY: "system_packages" when a skip was raised by tests/system_packages.py's helper (a
  report places a skip raised in a fixture at the test, not where it was raised).
"""
import pytest

import system_packages

XFAIL_RAISED = "xfail_raised"
SKIPPED_BY = "skipped_by"
HELPER = "system_packages"


def _raised_by_the_helper(excinfo) -> bool:
    tb = excinfo.tb
    while tb is not None:
        if tb.tb_frame.f_code is system_packages._skip.__code__:
            return True
        tb = tb.tb_next
    return False


# The facts this hook found for a test, kept where a test cannot write (record_property can add
# any property to the report: only the hook's own are written under these names).
FACTS = pytest.StashKey[list]()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    facts = item.stash.setdefault(FACTS, [])
    if report.skipped and hasattr(report, "wasxfail"):
        raised = call.excinfo.typename if call.excinfo else "nothing"
        # pytest xfails a listed test on its mark's exception raised in setup too (a fixture's
        # assert): only the test's own call is its claim.
        facts.append((XFAIL_RAISED, raised if call.when == "call" else f"{raised} in {call.when}"))
    elif report.skipped and call.excinfo is not None and _raised_by_the_helper(call.excinfo):
        facts.append((SKIPPED_BY, HELPER))
    if call.when == "teardown":  # the report JUnit writes the test's properties from
        report.user_properties = [(name, value) for name, value in report.user_properties
                                  if name not in (XFAIL_RAISED, SKIPPED_BY)] + facts
