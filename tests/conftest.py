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



@pytest.fixture(scope="session", autouse=True)
def native_kernel_library():
    """The plant's native kernel, built from the working tree's model, for every in-process
    ArmIntegrator and SMC prediction of the session (an FMU loads the one packed in it)."""
    from fmu_build.kernel_build import build_kernel
    from plant_fmu import native_kernel

    path = build_kernel()
    native_kernel.use_library(path)
    yield path
    native_kernel.use_library(None)
