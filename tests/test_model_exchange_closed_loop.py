"""The closed loop with the plant's Model Exchange FMU (HydraulicArmME) in our master (issue 27):
`simulate(..., plant_interface="model-exchange")`, the master's CVode at rtol 1e-8 between the
5 ms communication points (orchestrator/core/model_exchange.py), the controller and the
trajectory co-simulation FMUs stepped as usual.

On both paper scenarios, whole: the paper's 0.02 deg after 0.5 s, and theta within 1e-6 rad of
the co-simulation closed loop (the plant's dopri5 at rtol 1e-6) at every communication point.
The two integrate the same right-hand side (one source: the generated kernel) under the same
currents, so what separates them is the integrators' errors and, through the controller, what
those errors do to the next current. Measured on the first second of the sine (h27a's first ME
plant): 1.4e-9 rad at rtol 1e-8 and 1.7e-9 at 1e-10 (what is left is the co-simulation plant's
own dopri5 error), 7.2e-8 at 1e-6, 3.0e-6 at 1e-4: the bound fails if the master's
tolerance were lost on its way to CVode (fmpy's default is 1e-5), or for any error larger than
that of a loose integration. Measured on the whole scenarios (commit 7c8659d): sine 3.6e-9 rad
and 0.0022 deg after 0.5 s (the co-simulation loop's 0.0022 deg too), step 1.2e-9 rad and
0.00021 deg.
"""
import numpy as np
import pytest

from orchestrator.core.simulation import simulate

THETA_GAP_RAD = 1e-6  # issue 27
BAND_DEG = 0.02  # the paper's, after 0.5 s


@pytest.fixture(scope="module")
def runs(fmu_dir, scenarios_dir):
    """scenario -> (co-simulation run, model-exchange run, the FMI 3.0 ME plant's run), each the
    whole scenario."""
    out = {}
    for name in ("sine", "step"):
        path = scenarios_dir / f"{name}.toml"
        out[name] = (simulate(path, fmu_dir=fmu_dir), simulate(path, fmu_dir=fmu_dir, plant_interface="model-exchange"),
                     simulate(path, fmu_dir=fmu_dir, plant_interface="model-exchange",
                              fmus={"plant": fmu_dir / "fmi3" / "HydraulicArmME.fmu"}))
    return out


@pytest.mark.slow  # the two scenarios whole, twice each: about a minute
@pytest.mark.parametrize("name", ["sine", "step"])
def test_model_exchange_closed_loop_holds_the_band_and_follows_co_simulation(runs, name):
    cs, me, _ = runs[name]
    assert cs.complete and me.complete, me.message
    assert me.fmus["plant"]["modelIdentifier"] == "HydraulicArmME" and me.fmus["plant"]["interface"] == "model-exchange"
    assert me.plant_integration["relative_tolerance"] == 1e-8 and me.plant_integration["rhs_calls"] > 0
    assert np.array_equal(me.result["time"], cs.result["time"])
    assert me.metrics["max_abs_error_after_settle_deg"] <= BAND_DEG, me.metrics
    gap = np.max(np.abs(me.result["plant.theta"] - cs.result["plant.theta"]))
    assert gap <= THETA_GAP_RAD, f"{name}: max |theta_ME - theta_CS| = {gap:.3g} rad"
    assert me.metrics["cavitation_time_s"] == 0.0 and me.metrics["relief_time_s"] == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sine", "step"])
def test_the_fmi3_model_exchange_plant_runs_as_the_fmi2_one(runs, name):
    """fmus/fmi3/HydraulicArmME.fmu in the same closed loop (FMI 3.0's calls: fmi3UpdateDiscreteStates,
    fmi3GetContinuousStateDerivatives) with the FMI 2.0 controller and trajectory: every column
    equal to the FMI 2.0 plant's, bit for bit (one model, one kernel)."""
    _, me2, me3 = runs[name]
    assert me3.complete and me3.fmus["plant"]["interface"] == "model-exchange", me3.message
    assert me3.result.dtype.names == me2.result.dtype.names
    for column in me2.result.dtype.names:
        assert np.array_equal(me3.result[column], me2.result[column]), column
    assert me3.plant_integration == me2.plant_integration


def test_simulate_command_runs_the_model_exchange_plant(fmu_dir, scenarios_dir, tmp_path, capsys):
    """`hydroarm simulate --plant-interface model-exchange --plant-tolerance 1e-9`: the run folder's
    manifest says which plant interface ran and what the master's CVode did."""
    import json

    from orchestrator.cli import main

    out = tmp_path / "run"
    assert main(["simulate", str(scenarios_dir / "sine.toml"), "--fmu-dir", str(fmu_dir), "--stop-time", "0.2",
                 "--plant-interface", "model-exchange", "--plant-tolerance", "1e-9", "--out", str(out)]) == 0, capsys.readouterr().err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["scenario"]["plant_interface"] == "model-exchange" and manifest["scenario"]["plant_tolerance"] == 1e-9
    assert manifest["fmus"]["plant"]["modelIdentifier"] == "HydraulicArmME"
    integration = manifest["plant_integration"]
    assert integration["relative_tolerance"] == 1e-9 and integration["restarts"] >= 40 and integration["rhs_calls"] > 0
    assert manifest["complete"]
