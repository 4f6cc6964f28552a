"""The master: timing of both algorithms on a case known by hand, connections, scenarios,
results, and the closed loop against the monolithic loop."""
import json
import math

import numpy as np
import pytest

from orchestrator.core.algorithm import run_fixed_step
from bench.monolithic import simulate_monolithic
from orchestrator.core.scenario import ScenarioError, load_scenario, scenario_from_dict
from orchestrator.core.simulation import RunError, simulate
from orchestrator.core.system import Component, SystemConfigError, check_connections, default_connections


@pytest.fixture(scope="module")
def timing_fmus(tmp_path_factory):
    import sys

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1] / "data"))
    from timing_probe_slaves import SOURCES

    from fmu_build.builder import FmuRecipe, build_fmu

    src = tmp_path_factory.mktemp("timing_src")
    out = tmp_path_factory.mktemp("timing_fmus")
    paths = {}
    for model, (module, code) in SOURCES.items():
        script = src / f"{module}.py"
        script.write_text(code)
        paths[model] = build_fmu(FmuRecipe(model, script), out)
    return paths


def timing_chain(timing_fmus, algorithm):
    comps = [Component.load(name, timing_fmus[model]) for name, model in
             (("clock", "TimingClock"), ("echo", "TimingEcho"), ("sink", "TimingSink"))]
    connections = default_connections({c.name: c for c in comps}, [("clock.y", "echo.u"), ("echo.y", "sink.u")])
    check_connections({c.name: c for c in comps}, connections)
    for c in comps:
        c.instantiate(c.name)
        c.slave.setupExperiment(startTime=0.0)
        c.slave.enterInitializationMode()
        c.slave.exitInitializationMode()
    try:
        return run_fixed_step(comps, connections, 0.05, 0.01, algorithm).result
    finally:
        for c in comps:
            c.free()


def test_gauss_seidel_timing_by_hand(timing_fmus):
    """clock -> echo (feedthrough) -> sink: the sink holds over [t_k, t_k+1) the clock's t_k."""
    r = timing_chain(timing_fmus, "gauss-seidel")
    t = r["time"]
    assert np.allclose(r["echo.y"], t)
    assert r["sink.held"][0] == -1.0
    assert np.allclose(r["sink.held"][1:], t[:-1])


def test_jacobi_timing_by_hand(timing_fmus):
    """Values cross each connection once per step: the echo's output lags one step, the sink two."""
    r = timing_chain(timing_fmus, "jacobi")
    t = r["time"]
    assert np.allclose(r["echo.y"][1:], t[:-1])
    assert np.allclose(r["sink.held"][2:], t[:-2])


def test_cosimulation_equals_monolithic_loop(fmu_dir, scenarios_dir):
    run = simulate(scenarios_dir / "sine.toml", stop_time=2.0, fmu_dir=fmu_dir)
    mono = simulate_monolithic(2.0)
    assert run.complete
    assert np.max(np.abs(run.result["plant.theta"] - mono["theta"])) < 1e-12
    assert np.max(np.abs(run.result["controller.i_valve"] - mono["i_valve"])) < 1e-9


def test_unknown_connection_names_fail_before_the_run(fmu_dir):
    comps = {n: Component.load(n, fmu_dir / f) for n, f in
             (("trajectory", "Trajectory.fmu"), ("controller", "PIDController.fmu"), ("plant", "HydraulicArm.fmu"))}
    with pytest.raises(SystemConfigError, match="no output named 'nope'"):
        check_connections(comps, [("plant.nope", "controller.theta")])
    with pytest.raises(SystemConfigError, match="not an output"):
        check_connections(comps, [("plant.M", "controller.theta")])
    with pytest.raises(SystemConfigError, match="not an input"):
        check_connections(comps, [("plant.theta", "controller.i_valve")])
    with pytest.raises(SystemConfigError, match="more than one"):
        check_connections(comps, [("plant.theta", "controller.theta"), ("trajectory.theta_ref", "controller.theta")])


def test_explicit_mapping_serves_other_names(fmu_dir, scenarios_dir):
    """Cross-wire theta_ref from the plant angle: the map must be used, so the error stays 0."""
    sc = load_scenario(scenarios_dir / "sine.toml")
    sc.connections = [("plant.theta", "controller.theta_ref")]
    # same_instant: e1 is then the error of the sample itself (predictive reports the predicted one);
    # t_blend = 0: e1 is against the reference itself, not the reference plus the start-up blend
    run = simulate(sc, stop_time=0.1, fmu_dir=fmu_dir, overrides={"controller": {"timing": "same_instant", "t_blend": 0.0}})
    assert np.all(run.result["controller.e1"] == 0.0)


@pytest.mark.parametrize("data,message", [
    ({"run": {"stop_tme": 1.0}}, "unknown key run.stop_tme"),
    ({"run": {"stop_time": "ten"}}, "run.stop_time = 'ten': not a number, nor a number with a unit"),
    ({"run": {"algorithm": "newton"}}, "run.algorithm"),
    ({"plants": {}}, "unknown key plants"),
    ({"disturbance": {"type": "step", "magnitud": 1}}, "unknown key disturbance.magnitud"),
    ({"connections": [{"from": "plant.theta"}]}, "connections\\[0\\].to: missing"),
    ({"connections": [{"from": "robot.theta", "to": "plant.i_valve"}]}, "component.variable"),
])
def test_bad_scenarios_name_the_key(data, message):
    with pytest.raises(ScenarioError, match=message):
        scenario_from_dict(data)


def test_every_shipped_scenario_loads(scenarios_dir):
    files = sorted(scenarios_dir.glob("*.toml"))
    assert len(files) >= 8
    for path in files:
        load_scenario(path)


def test_unknown_parameter_and_wrong_type_fail_before_the_run(fmu_dir, scenarios_dir):
    with pytest.raises(SystemConfigError, match="no parameter or input named 'Mass'"):
        simulate(scenarios_dir / "sine.toml", overrides={"plant": {"Mass": 3.0}}, fmu_dir=fmu_dir)
    with pytest.raises(ScenarioError, match="plant.M = 'heavy': not a number, nor a number with a unit"):
        simulate(scenarios_dir / "sine.toml", overrides={"plant": {"M": "heavy"}}, fmu_dir=fmu_dir)
    with pytest.raises(RunError, match="m = -1.0"):
        simulate(scenarios_dir / "sine.toml", overrides={"plant": {"m": -1.0}}, fmu_dir=fmu_dir)


def test_missing_fmu_is_a_clear_error(fmu_dir, scenarios_dir, tmp_path):
    with pytest.raises(SystemConfigError, match="FMU not found"):
        simulate(scenarios_dir / "sine.toml", fmus={"controller": tmp_path / "nope.fmu"}, fmu_dir=fmu_dir)
    bogus = tmp_path / "bogus.fmu"
    bogus.write_text("not a zip")
    with pytest.raises(SystemConfigError, match="not a readable FMU"):
        simulate(scenarios_dir / "sine.toml", fmus={"controller": bogus}, fmu_dir=fmu_dir)


def test_mismatched_fmu_in_controller_slot_is_rejected(fmu_dir, scenarios_dir):
    """The plant FMU where the controller should be: its inputs do not line up."""
    with pytest.raises(SystemConfigError):
        simulate(scenarios_dir / "sine.toml", fmus={"controller": fmu_dir / "HydraulicArm.fmu"}, fmu_dir=fmu_dir)


def test_failure_mid_run_keeps_the_rows_and_is_marked_incomplete(fmu_dir, scenarios_dir, tmp_path):
    from orchestrator.core.metrics import compute_metrics
    from orchestrator.core.results import write_run_folder

    # The disturbance torque becomes NaN after 0.1 s: the plant must refuse it with fmi2Error.
    sc = load_scenario(scenarios_dir / "sine.toml")
    sc.disturbance.torque = lambda t: math.nan if t > 0.1 else 0.0
    run = simulate(sc, stop_time=1.0, fmu_dir=fmu_dir)
    assert not run.complete
    assert "tau_ext" in run.message
    assert run.result["time"][-1] == pytest.approx(0.1)  # the last exchange before the NaN
    folder = write_run_folder(run, compute_metrics(run.result, 0.5), tmp_path / "run")
    assert (folder / "INCOMPLETE").exists()
    assert json.loads((folder / "metrics.json").read_text())["complete"] is False


def test_run_folder_contents(fmu_dir, scenarios_dir, tmp_path):
    from orchestrator.core.metrics import compute_metrics
    from orchestrator.core.results import write_run_folder

    run = simulate(scenarios_dir / "step.toml", stop_time=1.0, fmu_dir=fmu_dir)
    folder = write_run_folder(run, compute_metrics(run.result, 0.5), tmp_path / "step")
    names = {p.name for p in folder.iterdir()}
    assert {"results.csv", "metrics.json", "manifest.json", "tracking.png", "tracking_error.png",
            "sliding_function.png", "control_input.png"} <= names
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["fmus"]["plant"]["sha256"] and manifest["fmus"]["plant"]["guid"]
    assert manifest["parameters"]["plant"]["beta_e"] == 15e9
    assert manifest["algorithm"] == "gauss-seidel"
    metrics = json.loads((folder / "metrics.json").read_text())
    for key in ("max_abs_error_deg", "max_abs_error_after_settle_deg", "settle_time_s", "rms_error_deg", "iae_deg_s",
                "ise_deg2_s", "itae_deg_s2", "overshoot_deg", "settling_time_s", "control_effort",
                "current_total_variation_per_s", "max_abs_current", "min_pressure_pa", "max_pressure_pa"):
        assert key in metrics
    from fmpy.util import read_csv
    back = read_csv(str(folder / "results.csv"))
    assert np.allclose(back["plant.theta"], run.result["plant.theta"])
    assert not list(tmp_path.glob(".step.*"))  # no leftover temporary folder


def test_metrics_by_hand():
    from orchestrator.core.metrics import compute_metrics

    t = np.linspace(0.0, 1.0, 101)
    dtype = [(n, float) for n in ("time", "plant.theta", "trajectory.theta_ref", "controller.i_valve", "plant.p1", "plant.p2")]
    r = np.zeros(101, dtype=dtype)
    r["time"] = t
    r["trajectory.theta_ref"] = math.radians(1.0)
    r["plant.theta"] = np.where(t < 0.5, 0.0, math.radians(1.0))
    r["controller.i_valve"] = np.where(t < 0.5, 2.0, 0.0)
    r["plant.p1"], r["plant.p2"] = 1e6, 2e6
    m = compute_metrics(r, settle_time=0.5)
    assert m["max_abs_error_deg"] == pytest.approx(1.0)
    assert m["max_abs_error_after_settle_deg"] == 0.0
    assert m["settling_time_s"] == pytest.approx(0.5)
    # |e| = 1 deg on the 50 points before 0.5 s: 49 whole intervals of 10 ms and one half one.
    assert m["iae_deg_s"] == pytest.approx(0.495, rel=1e-12)
    assert m["ise_deg2_s"] == pytest.approx(0.495, rel=1e-12)
    assert m["itae_deg_s2"] == pytest.approx(1e-4 * (48 * 49 / 2 + 49 * 0.5) + 0.01 * 0.49 / 2, rel=1e-12)
    assert m["rms_error_deg"] == pytest.approx(math.sqrt(50 / 101), rel=1e-12)
    assert m["current_total_variation_per_s"] == pytest.approx(2.0, rel=1e-12)
    assert m["control_effort"] == pytest.approx(4 * 0.495, rel=1e-12)
    assert m["min_pressure_pa"] == 1e6 and m["max_pressure_pa"] == 2e6


def test_result_works_with_fmpy_helpers(fmu_dir, scenarios_dir, tmp_path):
    """The result array is what fmpy's plotting (plotly figure) and CSV helpers take."""
    pytest.importorskip("plotly")
    from fmpy.util import create_plotly_figure, read_csv, write_csv

    result = simulate(scenarios_dir / "sine.toml", stop_time=0.2, fmu_dir=fmu_dir).result
    figure = create_plotly_figure(result, names=["plant.theta", "controller.i_valve"])
    figure.write_html(str(tmp_path / "fmpy.html"))
    assert (tmp_path / "fmpy.html").stat().st_size > 1000
    write_csv(str(tmp_path / "r.csv"), result)
    assert np.array_equal(read_csv(str(tmp_path / "r.csv"))["time"], result["time"])


def test_prototyped_slave_gives_each_instance_fmpys_prototypes(fmu_dir):
    """FMU2PrototypedSlave works out the ctypes prototypes once per process: every later
    instance, of any FMU, must have fmpy's own prototypes on its own library's functions."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from orchestrator.core.system import FMU2PrototypedSlave

    def slave(kind, fmu, name):
        unzipdir = extract(str(fmu))
        md = read_model_description(unzipdir)
        return kind(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)

    first = slave(FMU2PrototypedSlave, fmu_dir / "Trajectory.fmu", "first")
    later = slave(FMU2PrototypedSlave, fmu_dir / "HydraulicArm.fmu", "later")
    reference = slave(FMU2Slave, fmu_dir / "HydraulicArm.fmu", "reference")
    assert len(reference._functions) == 34 and list(later._functions) == list(reference._functions)
    for name, function in reference._functions.items():
        mine = later._functions[name]
        assert (mine.argnames, mine.argtypes, mine.restype) == (function.argnames, function.argtypes, function.restype), name
        assert mine is not first._functions[name]  # this instance's own library


def test_an_fmu_is_extracted_with_what_runs_here_only(fmu_dir):
    """Its model description, every resource and this platform's binary; not the win64 library."""
    import zipfile
    from pathlib import Path

    component = Component.load("plant", fmu_dir / "HydraulicArm.fmu")
    extracted = {p.relative_to(component.unzip_dir).as_posix() for p in Path(component.unzip_dir).rglob("*") if p.is_file()}
    with zipfile.ZipFile(fmu_dir / "HydraulicArm.fmu") as archive:
        members = set(archive.namelist())
    assert "binaries/win64/HydraulicArm.dll" in members
    assert extracted == {m for m in members if m == "modelDescription.xml" or m.startswith(("resources/", "binaries/linux64/"))}


def test_an_fmu_instantiated_without_us_still_prints_its_messages_after_our_master_ran(fmu_dir, capfd):
    """fmpy's logger proxy is one per process: once our master has handed it its dispatcher, an
    FMI 2.0 instance made with fmpy's default callbacks (simulate_fmu, a user's own script) must
    still print its messages as fmpy's default logger does, not have them dropped."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    simulate(scenario_from_dict({"run": {"stop_time": 0.01}}), fmu_dir=fmu_dir)
    capfd.readouterr()
    path = fmu_dir / "HydraulicArm.fmu"
    md = read_model_description(path)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="HydraulicArm", instanceName="theirs")
    slave.instantiate(loggingOn=True)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([next(v.valueReference for v in md.modelVariables if v.name == "beta_e")], [-1.0])
    with pytest.raises(Exception):
        slave.exitInitializationMode()
    slave.freeInstance()
    text = "".join(capfd.readouterr())
    assert "beta_e" in text and "-1" in text, text
