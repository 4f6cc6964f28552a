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


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if not report.skipped:
        return
    if hasattr(report, "wasxfail"):
        item.user_properties.append((XFAIL_RAISED, call.excinfo.typename if call.excinfo else "nothing"))
    elif call.excinfo is not None and _raised_by_the_helper(call.excinfo):
        item.user_properties.append((SKIPPED_BY, HELPER))
