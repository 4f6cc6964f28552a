"""`hydroarm build-controller` (fmu_build/user_controller.py): a controller FMU from a user's own
law, the worked example of docs/controller-interface.md taken from the page itself, and the
build-time refusals of each mistake a user makes.

Hand-worked numbers: the example's P law asks i = Kp (theta_ref - theta), Kp = 180 mA/rad; on the
step 15 -> 30 deg its first current is 180 * pi/12 = 47.1238898 mA, the largest of the run (the
error only shrinks); with the predictive timing the current held over [t_k, t_k+1) is Kp times
the error at the law's prediction theta_{k-1} + Tc omega_{k-1} (the step's reference is constant).
"""
import csv
import json
import math
import re
import shlex
import shutil
import zipfile
from pathlib import Path

import pytest

from orchestrator.cli import main

REPO = Path(__file__).resolve().parent.parent
DOC = REPO / "docs" / "controller-interface.md"
KP = 180.0  # mA/rad, the example's start value (checked against the page below)


def doc_blocks(language):
    return re.findall(rf"```{language}\n(.*?)```", DOC.read_text(), re.S)


def example_source():
    (source,) = [block for block in doc_blocks("python") if block.startswith("# my_p_controller.py\n")]
    return source


def example_commands():
    (block,) = [b for b in doc_blocks("sh") if "build-controller" in b]
    commands = [shlex.split(line) for line in block.strip().splitlines()]
    assert [c[:2] for c in commands] == [["hydroarm", "build-controller"], ["hydroarm", "simulate"]]
    return [c[1:] for c in commands]


def run_cli(capsys, argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


@pytest.fixture
def user_folder(tmp_path, monkeypatch, fmu_dir):
    """A folder of the user's, outside the project, with the page's module and the step scenario."""
    folder = tmp_path / "user"
    (folder / "scenarios").mkdir(parents=True)
    shutil.copy(REPO / "scenarios" / "step.toml", folder / "scenarios" / "step.toml")
    (folder / "my_p_controller.py").write_text(example_source())
    monkeypatch.chdir(folder)
    monkeypatch.setenv("HYDROARM_FMU_DIR", str(fmu_dir))
    return folder


def read_rows(path):
    with open(path, newline="") as handle:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]


def test_the_documented_example_builds_and_runs_in_closed_loop(user_folder, capsys):
    assert f'"mA/rad", {KP!r}' in example_source()
    build, simulate = example_commands()
    code, out, err = run_cli(capsys, build)
    assert code == 0, err
    fmu = user_folder / build[build.index("--out") + 1]
    assert out.strip() == f"built {fmu.name}"
    with zipfile.ZipFile(fmu) as archive:
        names = archive.namelist()
    assert any(n.endswith("/my_p_controller.py") and n.startswith("resources/_hydroarm_MyP_") for n in names)

    code, out, err = run_cli(capsys, simulate)
    assert code == 0, err
    folder = user_folder / simulate[simulate.index("--out") + 1]
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["max_abs_current"] == pytest.approx(KP * math.pi / 12, rel=1e-12)
    rows = read_rows(folder / "results.csv")
    Tc = rows[1]["time"] - rows[0]["time"]
    assert rows[0]["controller.i_valve"] == 0.0  # predictive: nothing computed before t_0
    for prev, row in zip(rows, rows[1:]):
        error = row["trajectory.theta_ref"] - (prev["plant.theta"] + Tc * prev["plant.omega"])
        assert row["controller.i_valve"] == pytest.approx(KP * error, rel=1e-9, abs=1e-9)
        assert row["controller.e1"] == pytest.approx(error, rel=1e-9, abs=1e-12)
    # the page's figures are this run's
    text = " ".join(DOC.read_text().split())
    stated = re.search(r"`max_abs_error_after_settle_deg` ([0-9.]+)", text).group(1)
    assert f"{metrics['max_abs_error_after_settle_deg']:.3f}" == stated
    assert f"`max_abs_current` {metrics['max_abs_current']:.7f} mA" in text


def test_a_law_in_the_users_own_package_builds_as_fmi3_and_runs(tmp_path, capsys, fmu_dir):
    """A package with a helper imported relatively and absolutely: packed, found at run time
    (it failed at instantiation with ModuleNotFoundError when only the project's packages were packed)."""
    package = tmp_path / "src" / "mylaws"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "gains.py").write_text("KP = 90.0  # mA/rad\n")
    (package / "shape.py").write_text("def error(ref, meas):\n    return ref[0] - meas[0]\n")
    law = example_source().replace("from slave_support.specs import VariableSpec",
                                   "from slave_support.specs import VariableSpec\nfrom mylaws.gains import KP\n"
                                   "from .shape import error")
    law = law.replace('"mA/rad", 180.0', '"mA/rad", KP').replace("e1 = ref[0] - meas[0]", "e1 = error(ref, meas)")
    (package / "p.py").write_text(law)
    out = tmp_path / "PackedP.fmu"
    code, _, err = run_cli(capsys, ["build-controller", "mylaws.p:ProportionalLaw", "--out", out,
                                    "--path", tmp_path / "src", "--fmi-version", "3"])
    assert code == 0, err
    from fmpy import read_model_description, simulate_fmu

    md = read_model_description(str(out))
    assert md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == "PackedP"
    result = simulate_fmu(str(out), stop_time=0.02, step_size=0.005, output=["i_valve", "e1"],
                          start_values={"theta_ref": 0.0})
    theta0 = 15.0 * math.pi / 180.0  # the interface's start value of theta
    assert list(result["i_valve"][:3]) == [0.0, pytest.approx(-90.0 * theta0, rel=1e-12), pytest.approx(-90.0 * theta0, rel=1e-12)]


BAD_LAWS = [
    ('"mA/rad", 180.0', '"mA/radian", 180.0', ["unit 'mA/radian'", "UNIT_DEFINITIONS", "mA/rad"]),
    ("from slave_support.specs import VariableSpec", "import numpy as np\nfrom slave_support.specs import VariableSpec",
     ["line 3: imports 'numpy'", "not in the standard library nor packed"]),
    # tomllib is in the standard library from 3.11 on, asyncore up to 3.11: an FMU may run in 3.10 or 3.13
    ("from slave_support.specs import VariableSpec", "from tomllib import loads\nfrom slave_support.specs import VariableSpec",
     ["line 3: imports 'tomllib'", "not in the standard library of every CPython 3.10-3.13"]),
    ("from slave_support.specs import VariableSpec", "from asyncore import loop\nfrom slave_support.specs import VariableSpec",
     ["line 3: imports 'asyncore'", "not in the standard library of every CPython 3.10-3.13"]),
    ("from slave_support.specs import VariableSpec", "import slave_support.specs\nVariableSpec = slave_support.specs.VariableSpec",
     ["line 3", "write 'from slave_support import ...'"]),
    ("        return self.Kp * e1, {\"e1\": e1}", "        return self.Kp * e1",
     ["compute(ref, meas) returned -47.1238", "(i_mA, outputs)"]),
    ("        return self.Kp * e1, {\"e1\": e1}", "        return self.Kp * e1, {\"error\": e1}",
     ["returned outputs {'error': -0.2617", "['e1']"]),
    ("        return (theta + self.Tc * omega, omega, p1, p2)", "        return theta + self.Tc * omega",
     ["advance(ref, meas, i_applied_mA, i_requested_mA) returned 0.26", "(theta, omega, p1, p2)"]),
    ("        self.state = ()", "        self.state = None", ["state = None", "tuple of floats"]),
    ("        self.Tc = Tc\n", "", ["must keep the sample period as the attribute Tc"]),
    ('    OUTPUTS = (VariableSpec("e1", "output", "rad", 0.0, "Tracking error theta_ref - theta"),)\n', "",
     ["has no OUTPUTS"]),
    ('    OUTPUTS = (VariableSpec("e1", "output", "rad", 0.0, "Tracking error theta_ref - theta"),)',
     '    OUTPUTS = (("e1", "output", "rad"),)', ["OUTPUTS[0] = ('e1', 'output', 'rad') is not a VariableSpec"]),
    ('VariableSpec("Kp", "parameter"', 'VariableSpec("Tc", "parameter"', ["'Tc' is declared twice"]),
    ("        e1 = ref[0] - meas[0]", "        e1 = ref[0] - meas[9]", ["compute(ref, meas) raised IndexError"]),
]


@pytest.mark.parametrize("old, new, words", BAD_LAWS, ids=[w[0][:30] for _, _, w in BAD_LAWS])
def test_each_mistake_is_refused_at_build_time_in_one_line(tmp_path, capsys, old, new, words):
    source = example_source()
    assert old in source
    (tmp_path / "my_p_controller.py").write_text(source.replace(old, new))
    out = tmp_path / "MyP.fmu"
    code, _, err = run_cli(capsys, ["build-controller", "my_p_controller:ProportionalLaw", "--out", out, "--path", tmp_path])
    assert code == 1
    assert len(err.strip().splitlines()) == 1 and err.startswith("hydroarm build-controller: error: "), err
    for word in words:
        assert word in err
    assert not out.exists()


@pytest.mark.parametrize("target, out, words", [
    ("my_p_controller", "MyP.fmu", ["give MODULE:CLASS"]),
    ("no_such_module:Law", "MyP.fmu", ["module 'no_such_module' not found"]),
    ("my_p_controller:NoSuchLaw", "MyP.fmu", ["has no 'NoSuchLaw'"]),
    ("my_p_controller:ProportionalLaw", "PIDController.fmu", ["one of hydroarm's FMUs"]),
    ("my_p_controller:ProportionalLaw", "my-p.fmu", ["must be a Python identifier"]),
    ("my_p_controller:ProportionalLaw", "MyP.zip", ["ending in .fmu"]),
])
def test_bad_targets_and_names(tmp_path, capsys, target, out, words):
    (tmp_path / "my_p_controller.py").write_text(example_source())
    code, _, err = run_cli(capsys, ["build-controller", target, "--out", tmp_path / out, "--path", tmp_path])
    assert code == 1
    for word in words:
        assert word in err


def test_an_unknown_unit_in_a_slave_is_a_clear_error_not_a_key_error(tmp_path):
    """The project's own builder (a slave script of builder.RECIPES' kind) says which variable."""
    from fmu_build.builder import FmuRecipe, build_fmu

    script = tmp_path / "badunit_slave.py"
    script.write_text((REPO / "controller_fmu" / "pid_controller_slave.py").read_text()
                      .replace("class PIDController(", "class BadUnit(")
                      .replace("VARIABLES = ControllerSlave.variables_for(LAW)",
                               "VARIABLES = ControllerSlave.variables_for(LAW)[:-1] + "
                               "(ControllerSlave.variables_for(LAW)[-1]._replace(unit='furlong'),)"))
    with pytest.raises(ValueError, match=r"unit\(s\) 'furlong' of \w+ not in slave_support.specs.UNIT_DEFINITIONS"):
        build_fmu(FmuRecipe("BadUnit", script), tmp_path / "out")


@pytest.mark.parametrize("module, words", [
    ("statistics", ["'statistics' has the name of a standard-library module"]),
    ("plant_fmu", ["'plant_fmu' has the name of a hydroarm package"]),
])
def test_a_module_named_like_the_standard_library_or_a_hydroarm_package_is_refused(tmp_path, capsys, module, words):
    (tmp_path / f"{module}.py").write_text(example_source())
    code, _, err = run_cli(capsys, ["build-controller", f"{tmp_path / module}.py:ProportionalLaw", "--out", tmp_path / "MyP.fmu"])
    assert code == 1
    for word in words:
        assert word in err


def _stdlib_module_names(python) -> tuple:
    """('(3, 12)', frozenset of sys.stdlib_module_names) of the interpreter `python`."""
    import ast
    import subprocess

    code = "import sys; print(sys.version_info[:2]); print(sorted(sys.stdlib_module_names))"
    version, names = subprocess.run([str(python), "-c", code], capture_output=True, text=True, check=True).stdout.splitlines()
    return version, frozenset(ast.literal_eval(names))


def test_the_standard_modules_an_fmu_may_import_are_those_of_every_supported_cpython():
    """fmu_build/fmu_standard_modules.py against sys.stdlib_module_names of every CPython
    3.10-3.13 found (this one and pyenv's): each lies between the two lists, and with all four
    found the lists are their intersection and union exactly."""
    import os
    import sys

    from fmu_build.fmu_standard_modules import IN_ANY_VERSION, IN_EVERY_VERSION, SUPPORTED_PYTHONS

    pyenv = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv"))
    found = {}
    for python in [Path(sys.executable), *sorted(pyenv.glob("versions/3.1[0-3].*/bin/python3"))]:
        version, names = _stdlib_module_names(python)
        found.setdefault(version, names)
    assert str(sys.version_info[:2]) in found
    for version, names in found.items():
        assert IN_EVERY_VERSION <= names <= IN_ANY_VERSION, version
    if set(found) == {str(v) for v in SUPPORTED_PYTHONS}:
        assert frozenset.intersection(*found.values()) == IN_EVERY_VERSION
        assert frozenset.union(*found.values()) == IN_ANY_VERSION
