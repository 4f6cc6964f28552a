import sys
from pathlib import Path

import pytest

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


# The suite runs our FMUs in this process; end it like the `hydroarm` command does, so that
# pythonfmu's teardown at process exit cannot turn a finished run into an abort
# (orchestrator.core.process_exit.exit_after_fmus). The summary line is printed by then.
def pytest_sessionfinish(session, exitstatus):
    session.config.hydroarm_exit_status = int(exitstatus)


def pytest_unconfigure(config):
    status = getattr(config, "hydroarm_exit_status", None)
    if status is not None:
        from orchestrator.core.process_exit import exit_after_fmus

        exit_after_fmus(status)
