import sys
from pathlib import Path

import pytest

from report_facts import pytest_runtest_makereport  # noqa: F401  (what .ci/check-skips reads in the JUnit report)

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """Every FMU of the project, built once per test session from the working tree."""
    from fmu_build.builder import build_all

    out = tmp_path_factory.mktemp("fmus")
    build_all(out)
    return out


@pytest.fixture(scope="session")
def scenarios_dir():
    return REPO / "scenarios"

