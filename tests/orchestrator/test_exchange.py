"""SSP export/import, libcosim, Ecos and the FMU container against the orchestrator (docs/interop.md).

Every test but the slow ones runs the sine scenario shortened to 2 s (400 steps). Engines that
are not installed are skipped with the reason. Tolerances (plant.theta, rad):
- libcosim, Ecos vs orchestrator jacobi: 1e-5 rad. Measured 5e-8 (libcosim) and 2e-7 (Ecos):
  the engines compute the communication times differently (libcosim in integer nanoseconds,
  Ecos by adding the step to a double), and the plant's adaptive integrator (rtol 1e-6 by default)
  turns those last-bit differences into ~1e-8..1e-7 rad. A one-step timing difference would
  show as ~8e-3 rad, so the tolerance separates the conventions.
- the container (fmpy.simulate_fmu) vs orchestrator jacobi: 1e-9 rad (measured 0: same arithmetic).
- with the controllers' predictive timing (the default, docs/controller.md section 1) the
  orchestrator's gauss-seidel and jacobi are the same computation: compared bit for bit.
"""
import csv
import math
import shutil
import stat
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator.core.scenario import ScenarioError
from orchestrator.core.simulation import resolve_scenario, simulate
from system_packages import require_library

STOP = 2.0
ENGINE_TOL = 1e-5  # rad
CONTAINER_TOL = 1e-9  # rad


def _import_or_skip(name):
    try:
        return __import__(name, fromlist=["_"])
    except (ImportError, OSError) as error:  # OSError: a shared library (e.g. libtbb12) is missing
        pytest.skip(f"{name} unavailable: {error}")


@pytest.fixture(scope="module")
def scenario(fmu_dir, scenarios_dir):
    return resolve_scenario(scenarios_dir / "sine.toml", algorithm="jacobi", stop_time=STOP, fmu_dir=fmu_dir)


@pytest.fixture(scope="module")
def ssp_file(scenario, tmp_path_factory):
    from orchestrator.exchange.ssp import export_ssp

    return export_ssp(scenario, tmp_path_factory.mktemp("ssp") / "sine.ssp")


@pytest.fixture(scope="module")
def jacobi(scenario):
    return simulate(scenario, algorithm="jacobi").result


def _shift_distance(x, reference):
    """Distance of x to the reference delayed or advanced by one step (the size of a timing error)."""
    return min(np.abs(x[1:] - reference[:-1]).max(), np.abs(x[:-1] - reference[1:]).max())


# --------------------------------------------------------------------------------- SSP file

def test_ssp_package_layout(ssp_file):
    with zipfile.ZipFile(ssp_file) as archive:
        names = set(archive.namelist())
    assert {"SystemStructure.ssd", "resources/Trajectory.fmu", "resources/SlidingModeController.fmu",
            "resources/HydraulicArm.fmu"} <= names


def test_ssd_validates_against_ssp10_schema(ssp_file):
    xmlschema = pytest.importorskip("xmlschema")
    schema_dir = Path(pytest.importorskip("fmpy").__file__).parent / "ssp" / "schema"
    if not (schema_dir / "SystemStructureDescription.xsd").is_file():
        pytest.skip(f"SSP 1.0 schemas not found in {schema_dir}")
    with zipfile.ZipFile(ssp_file) as archive:
        text = archive.read("SystemStructure.ssd")
    xmlschema.XMLSchema10(str(schema_dir / "SystemStructureDescription.xsd")).validate(text)
    # the inline ssv:ParameterSets are lax content in the XSD 1.0 schema: validate them on their own
    ssv = xmlschema.XMLSchema10(str(schema_dir / "SystemStructureParameterValues.xsd"))
    sets = ET.fromstring(text).findall(".//{http://ssp-standard.org/SSP1/SystemStructureParameterValues}ParameterSet")
    assert len(sets) == 3
    for pset in sets:
        ssv.validate(ET.tostring(pset))


def test_ssd_carries_every_scenario_value_typed(ssp_file, scenario):
    from orchestrator.core.ssp_scenario import load_ssp_scenario

    with zipfile.ZipFile(ssp_file) as archive:
        root = ET.fromstring(archive.read("SystemStructure.ssd"))
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
    shape = root.find(".//ssd:Component[@name='trajectory']//ssv:Parameter[@name='shape']/ssv:String", ns)
    assert shape is not None and shape.get("value") == "sine"
    assert root.find("ssd:DefaultExperiment", ns).get("stopTime") == repr(STOP)
    back = load_ssp_scenario(ssp_file)
    # The scenario's angles "22.5 deg" are written in the variables' declared unit, rad.
    expected = {comp: {name: math.radians(float(v[: -len("deg")])) if isinstance(v, str) and v.endswith("deg") else v
                       for name, v in values.items()} for comp, values in scenario.parameters.items()}
    expected["controller"].setdefault("Tc", scenario.step)
    assert back.parameters == expected
    assert isinstance(back.parameters["trajectory"]["shape"], str)
    assert (back.stop_time, back.step, back.algorithm) == (STOP, scenario.step, "jacobi")
    assert ("controller.i_valve", "plant.i_valve") in back.connections
    assert ("plant.theta", "controller.theta") in back.connections


def test_simulate_ssp_equals_simulate_toml(ssp_file, jacobi):
    run = simulate(ssp_file)
    assert run.complete and run.scenario.algorithm == "jacobi"
    assert np.array_equal(run.result["plant.theta"], jacobi["plant.theta"])


def test_cli_export_ssp_then_simulate(tmp_path, fmu_dir, scenarios_dir):
    from orchestrator.cli import main

    out = tmp_path / "p.ssp"
    assert main(["export-ssp", str(scenarios_dir / "sine.toml"), "--fmu-dir", str(fmu_dir), "--stop-time", "0.1",
                 "--set", "plant.M=30", "--set", "trajectory.shape=step", "--out", str(out)]) == 0
    from orchestrator.core.ssp_scenario import load_ssp_scenario

    sc = load_ssp_scenario(out)
    assert sc.parameters["plant"]["M"] == 30.0 and sc.parameters["trajectory"]["shape"] == "step"
    assert main(["simulate", str(out), "--out", str(tmp_path / "run")]) == 0
    assert (tmp_path / "run" / "results.csv").is_file()


def test_export_ssp_rejects_a_disturbance(scenario, tmp_path):
    import copy

    from orchestrator.exchange.ssp import export_ssp

    sc = copy.deepcopy(scenario)
    sc.disturbance.kind = "step"
    with pytest.raises(ScenarioError, match="disturbance"):
        export_ssp(sc, tmp_path / "x.ssp")


def _ssp_with_units(ssp_file, out, units: dict, defined=None):
    """A copy of ssp_file whose plant values `units` ({name: (value, unit)}) carry a unit
    attribute, with the ssd:Units `defined` ({name: BaseUnit attributes}) of the package."""
    from orchestrator.core.ssp_scenario import SSD_NAME, qualified

    with zipfile.ZipFile(ssp_file) as source:
        members = {name: source.read(name) for name in source.namelist()}
    root = ET.fromstring(members[SSD_NAME])
    if defined:
        holder = ET.Element(qualified("ssd", "Units"))
        for name, base in defined.items():
            unit = ET.SubElement(holder, qualified("ssc", "Unit"), {"name": name})
            ET.SubElement(unit, qualified("ssc", "BaseUnit"), base)
        root.insert(1, holder)  # after ssd:System, as SSP 1.0's sequence has it
    plant = next(c for c in root.iter(qualified("ssd", "Component")) if c.get("name") == "plant")
    for param in plant.iter(qualified("ssv", "Parameter")):
        if param.get("name") in units:
            value, unit = units[param.get("name")]
            param.find(qualified("ssv", "Real")).attrib.update({"value": value, "unit": unit})
    members[SSD_NAME] = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    with zipfile.ZipFile(out, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return out


def test_ssp_import_honours_a_reals_unit(ssp_file, tmp_path):
    """issue 28: ssv:Real's unit attribute was ignored (beta_e value="15" unit="GPa" ran 15 Pa).
    Now converted to the declared unit, a unit the package defines (ssc:Unit, its BaseUnit) too:
    15 GPa = 15e9 Pa, 20 MPa_ssp (BaseUnit kg=1 m=-1 s=-2 factor=1e6) = 2e7 Pa, 300 bar = 3e7 Pa."""
    path = _ssp_with_units(ssp_file, tmp_path / "units.ssp",
                           {"beta_e": ("15", "GPa"), "p1_0": ("20", "MPa_ssp"), "p2_0": ("300", "bar")},
                           {"MPa_ssp": {"kg": "1", "m": "-1", "s": "-2", "factor": "1e6"}})
    run = simulate(path, stop_time=0.01)
    assert run.complete
    plant = run.parameters["plant"]
    assert (plant["beta_e"], plant["p1_0"], plant["p2_0"]) == (15e9, 2e7, pytest.approx(3e7, rel=1e-15))
    wrong = _ssp_with_units(ssp_file, tmp_path / "wrong.ssp", {"beta_e": ("15", "kg")})
    with pytest.raises(ScenarioError) as error:
        simulate(wrong, stop_time=0.01)
    assert "plant.beta_e = '15.0 kg': kg is a mass (kg), but plant.beta_e is declared in Pa, a pressure" in str(error.value)


@pytest.mark.parametrize("overrides", [{"timing": "same_instant"}, {"preset": "paper"}])  # the preset fixes same_instant
def test_export_refuses_same_instant_under_jacobi_with_simulates_message(scenario, tmp_path, overrides):
    """issue 28: export-ssp wrote a same_instant/Jacobi pairing that simulate then refused. The
    export refuses it, in simulate's words, and writes nothing; a container (its schedule is
    Jacobi's) refuses it whatever the scenario's algorithm; under gauss-seidel the SSP is written."""
    import copy

    from orchestrator.exchange.ssp import export_ssp

    sc = copy.deepcopy(scenario)  # algorithm = jacobi
    sc.parameters["controller"].update(overrides)
    with pytest.raises(ScenarioError) as run_refused:
        simulate(copy.deepcopy(sc), stop_time=0.01)
    with pytest.raises(ScenarioError) as export_refused:
        export_ssp(sc, tmp_path / "x.ssp")
    assert str(export_refused.value) == str(run_refused.value)
    assert "same_instant needs algorithm = gauss-seidel" in str(export_refused.value)
    assert not (tmp_path / "x.ssp").exists() and not (tmp_path / "x.ssp.part").exists()
    sc.algorithm = "gauss-seidel"
    assert export_ssp(sc, tmp_path / "gs.ssp").is_file()
    _import_or_skip("fmu_manipulation_toolbox")
    from orchestrator.exchange.container import export_fmu

    with pytest.raises(ScenarioError) as container_refused:
        export_fmu(sc, tmp_path / "ClosedLoop.fmu")
    assert str(container_refused.value) == str(run_refused.value) and not (tmp_path / "ClosedLoop.fmu").exists()


# ------------------------------------------------------------------------------- libcosim

def test_libcosim_runs_the_ssp_like_jacobi(ssp_file, jacobi):
    _import_or_skip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(ssp_file))  # step: the osp:FixedStepAlgorithm annotation
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    assert set(index) == {"trajectory", "controller", "plant"}
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(index["plant"])}
    theta = [jacobi["plant.theta"][0]]
    for _ in range(len(jacobi) - 1):
        execution.step(1)
        theta.append(observer.last_real_values(index["plant"], [refs["theta"]])[0])
    assert execution.status().current_time == round(STOP * 1e9)
    theta = np.array(theta)
    reference = jacobi["plant.theta"]
    assert np.abs(theta - reference).max() < ENGINE_TOL
    assert _shift_distance(theta, reference) > 100 * ENGINE_TOL  # the tolerance does separate timings


# ----------------------------------------------------------------------------------- Ecos

def test_ecos_python_runs_the_ssp_like_jacobi(ssp_file, jacobi, scenario):
    require_library("libtbb.so.12", "libtbb12")  # before importing ecospy, which loads it
    _import_or_skip("ecospy")
    from ecospy.EcosSimulation import EcosSimulation
    from ecospy.lib import EcosLib

    EcosLib.set_log_level("err")
    sim = EcosSimulation(scenario.step, ssp_path=str(ssp_file))
    try:
        sim.init(parameter_set="scenario")  # without it Ecos applies no parameter set at all
        theta = [sim.get_real("plant::theta")]
        for _ in range(len(jacobi) - 1):
            sim.step(1)
            theta.append(sim.get_real("plant::theta"))
        assert sim.get_time() == pytest.approx(STOP, abs=1e-9)
    finally:
        sim.terminate()
        sim.free()
    theta = np.array(theta)
    reference = jacobi["plant.theta"]
    assert np.abs(theta - reference).max() < ENGINE_TOL
    assert _shift_distance(theta, reference) > 100 * ENGINE_TOL


def test_ecos_cli_runs_the_ssp(ssp_file, jacobi, tmp_path, scenario):
    require_library("libtbb.so.12", "libtbb12")
    package = _import_or_skip("ecospy")
    shipped = Path(package.__file__).parent / "binaries" / "ecos"
    if not shipped.is_file():
        pytest.skip(f"no ecos executable in {shipped.parent}")
    ecos = tmp_path / "ecos"
    shutil.copyfile(shipped, ecos)  # shipped without the exec bit
    ecos.chmod(ecos.stat().st_mode | stat.S_IXUSR)
    proxy = shipped.parent / "proxyfmu"
    if proxy.is_file():
        shutil.copyfile(proxy, tmp_path / "proxyfmu")
    done = subprocess.run([str(ecos), "simulate", "--path", str(ssp_file), "--stepSize", repr(scenario.step),
                           "--stopTime", repr(STOP), "--noParallel", "--parameterSet", "scenario", "-l", "warn"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    rows = list(csv.reader(open(tmp_path / "sine.csv")))
    header = [h.strip() for h in rows[0]]
    column = header.index("plant::theta[REAL]")
    theta = np.array([float(row[column]) for row in rows[1:]])
    assert len(theta) == len(jacobi)
    # the CSV has 6 decimals: 5e-7 rad of rounding on top of the engine tolerance
    assert np.abs(theta - jacobi["plant.theta"]).max() < ENGINE_TOL + 5e-7


# ------------------------------------------------------------------------------ container

@pytest.fixture(scope="module")
def container_fmu(scenario, tmp_path_factory):
    _import_or_skip("fmu_manipulation_toolbox")
    from orchestrator.exchange.container import export_fmu

    return export_fmu(scenario, tmp_path_factory.mktemp("container") / "ClosedLoop.fmu")


def test_container_passes_fmpy_validation(container_fmu):
    # In a subprocess: fmpy's validation loads and unloads the container's binary, and loading it
    # again in the same process afterwards crashes (the container's library does not survive dlclose).
    import sys

    done = subprocess.run([sys.executable, "-m", "fmpy", "validate", str(container_fmu)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "No problems found" in done.stdout, done.stdout + done.stderr


def test_container_passes_hydroarm_validation(container_fmu):
    """Units, descriptions and ModelStructure too, like its parts (subprocess: see above)."""
    import sys

    done = subprocess.run([sys.executable, "-m", "orchestrator.cli", "validate", str(container_fmu)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "no problems found" in done.stdout, done.stdout + done.stderr


def _run_container(container_fmu, stop_time, step, out, outputs=("plant.theta", "controller.i_valve")):
    # fmpy.simulate_fmu in a subprocess: in a process where libcosim/Ecos have already loaded
    # the same FMUs, loading them again through the container's binary crashes (segfault).
    import sys

    code = ("import sys, numpy; from fmpy import simulate_fmu; "
            "r = simulate_fmu(sys.argv[1], stop_time=float(sys.argv[2]), output_interval=float(sys.argv[3]), "
            "output=sys.argv[5].split(',')); numpy.save(sys.argv[4], r)")
    done = subprocess.run([sys.executable, "-c", code, str(container_fmu), repr(stop_time), repr(step), str(out), ",".join(outputs)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    return np.load(out)


def test_container_is_jacobi(container_fmu, scenario, jacobi, tmp_path):
    """The container propagates the acyclic trajectory -> controller links during initialization
    and the orchestrator's jacobi does not; with the controller's predictive timing the current
    of the first period is 0 mA whatever the inputs at initialization, so the two are the same
    computation (with the same_instant timing they differed in the first current)."""
    result = _run_container(container_fmu, STOP, scenario.step, tmp_path / "container.npy")
    assert len(result) == len(jacobi)
    assert np.abs(result["plant.theta"] - jacobi["plant.theta"]).max() < CONTAINER_TOL
    assert np.abs(result["controller.i_valve"] - jacobi["controller.i_valve"]).max() < 1e-6
    assert result["controller.i_valve"][0] == jacobi["controller.i_valve"][0] == 0.0


def test_gauss_seidel_equals_jacobi_bit_for_bit(scenario, jacobi):
    """Predictive timing: the controller's output at t_k does not depend on its inputs at t_k, so
    reading it again after setting them (gauss-seidel) changes nothing. With the same_instant
    timing gauss-seidel's read after the inputs are set gives the paper's zero-delay loop, another
    computation (2.3e-4 rad from the predictive one over 2 s, measured); a Jacobi master cannot give
    it and is refused with it (issue 28)."""
    gauss_seidel = simulate(scenario, algorithm="gauss-seidel").result
    assert np.array_equal(gauss_seidel["plant.theta"], jacobi["plant.theta"])
    assert np.array_equal(gauss_seidel["controller.i_valve"], jacobi["controller.i_valve"])
    same_instant = {"controller": {"timing": "same_instant"}}
    gs_zoh = simulate(scenario, algorithm="gauss-seidel", overrides=same_instant).result
    assert np.abs(gs_zoh["plant.theta"] - jacobi["plant.theta"]).max() > 1e-5
    with pytest.raises(ScenarioError, match="same_instant needs algorithm = gauss-seidel"):
        simulate(scenario, algorithm="jacobi", overrides=same_instant)


# ------------------------------------------- the paper's scenarios in every master (slow)
# Issue 10: nominal plant, h = 5 ms, SMC defaults; max |theta - theta_ref| after 0.5 s <= 0.01 deg
# in every master, and the masters agree within 1e-3 deg. Measured (docs/controller.md section 8):
# the engines agree with the orchestrator to ~1e-5 deg; the bound 1e-3 deg is what a timing
# difference of a master (one period: ~0.5 deg) or an uninitialised input would break.

PAPER_BOUND_DEG = 0.01
AGREE_DEG = 1e-3
DEG = np.pi / 180.0


@pytest.fixture(scope="module", params=["sine", "step"])
def paper_scenario(request, fmu_dir, scenarios_dir, tmp_path_factory):
    from orchestrator.exchange.ssp import export_ssp

    sc = resolve_scenario(scenarios_dir / f"{request.param}.toml", fmu_dir=fmu_dir)
    runs = {algorithm: simulate(sc, algorithm=algorithm).result for algorithm in ("gauss-seidel", "jacobi")}
    ssp = export_ssp(sc, tmp_path_factory.mktemp("paper_ssp") / f"{request.param}.ssp")
    return request.param, sc, runs, ssp


def _error_after(time, theta, theta_ref, t_from=0.5):
    keep = np.asarray(time) > t_from
    return float(np.max(np.abs(np.asarray(theta) - np.asarray(theta_ref))[keep]) / DEG)


def _assert_paper_accuracy_and_agreement(name, theta, paper_scenario):
    _, sc, runs, _ = paper_scenario
    gs = runs["gauss-seidel"]
    assert len(theta) == len(gs)
    error = _error_after(gs["time"], theta, gs["trajectory.theta_ref"])
    assert error <= PAPER_BOUND_DEG, f"{name}: {error:.4f} deg"
    assert np.abs(np.asarray(theta) - gs["plant.theta"]).max() / DEG < AGREE_DEG, name


@pytest.mark.slow
def test_paper_scenarios_in_our_masters(paper_scenario):
    shape, _, runs, _ = paper_scenario
    for algorithm, result in runs.items():
        _assert_paper_accuracy_and_agreement(algorithm, result["plant.theta"], paper_scenario)
    if shape == "sine":
        gs = runs["gauss-seidel"]
        assert _error_after(gs["time"], gs["plant.theta"], gs["trajectory.theta_ref"], 2.0) <= 0.006


@pytest.mark.slow
def test_paper_scenarios_in_libcosim(paper_scenario):
    _import_or_skip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    _, sc, runs, ssp = paper_scenario
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(ssp))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(index["plant"])}
    theta = [runs["gauss-seidel"]["plant.theta"][0]]
    for _ in range(len(runs["gauss-seidel"]) - 1):
        execution.step(1)
        theta.append(observer.last_real_values(index["plant"], [refs["theta"]])[0])
    _assert_paper_accuracy_and_agreement("libcosim", theta, paper_scenario)


@pytest.mark.slow
def test_paper_scenarios_in_ecos(paper_scenario):
    require_library("libtbb.so.12", "libtbb12")  # before importing ecospy, which loads it
    _import_or_skip("ecospy")
    from ecospy.EcosSimulation import EcosSimulation
    from ecospy.lib import EcosLib

    _, sc, runs, ssp = paper_scenario
    EcosLib.set_log_level("err")
    sim = EcosSimulation(sc.step, ssp_path=str(ssp))
    try:
        sim.init(parameter_set="scenario")
        theta = [sim.get_real("plant::theta")]
        for _ in range(len(runs["gauss-seidel"]) - 1):
            sim.step(1)
            theta.append(sim.get_real("plant::theta"))
    finally:
        sim.terminate()
        sim.free()
    _assert_paper_accuracy_and_agreement("ecos", theta, paper_scenario)


@pytest.mark.slow
def test_paper_scenarios_in_the_container(paper_scenario, tmp_path):
    _import_or_skip("fmu_manipulation_toolbox")
    from orchestrator.exchange.container import export_fmu

    _, sc, runs, _ = paper_scenario
    container = export_fmu(sc, tmp_path / "ClosedLoop.fmu")
    result = _run_container(container, sc.stop_time, sc.step, tmp_path / "container.npy", ("plant.theta",))
    _assert_paper_accuracy_and_agreement("container", result["plant.theta"], paper_scenario)
