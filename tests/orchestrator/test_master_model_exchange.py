"""The master's Model Exchange stepping (orchestrator/core/model_exchange.py) on an FMU that is
neither ours nor Python: the bouncing ball of tests/data/me_ball_model.h (tests/me_ball_fixture.py),
compiled in the session as an FMI 2.0 (me_ball_fmu.c) and an FMI 3.0 (me_ball_fmu3.c) FMU, checked against the ball's motion in closed form (each flight a
parabola, each landing the root of a quadratic: BallMotion), with the ball run by the same
stepping loop as the closed loop (algorithm.run_fixed_step, 5 ms communication steps).

Bounds: the error is the sum of CVode's local errors over its restarts (one at every
communication point, where the input may jump, and one after each event), so it grows about
linearly with the run and with the tolerance; each bounce turns the error in h into one in
its time, and so in v, more so as the bounces get slower. Measured at rtol 1e-8: the 4 bounces
in 2 s, 1.6e-5 m in h and 1.24e-4 m/s in v (1.8e-7 and 1.3e-6 at 1e-10); the run with an input
jump, a time and a step event, 1.4e-5 m and 7.5e-6 m/s. A missed or misplaced event, a solver
not restarted after one, or an input not held over its step moves them by 1e-3 to 1.
"""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from me_ball_fixture import BallMotion, build_me_ball  # noqa: E402

from orchestrator.core.algorithm import run_fixed_step  # noqa: E402
from orchestrator.core.model_exchange import ModelExchangeIntegrator  # noqa: E402
from orchestrator.core.simulation import RunError, start_component  # noqa: E402
from orchestrator.core.system import Component, SystemConfigError  # noqa: E402

STEP = 0.005  # s, the paper's controller period


@pytest.fixture(scope="module", params=["2.0", "3.0"])
def ball_fmu(request, tmp_path_factory):
    """The ball as an FMI 2.0 and as an FMI 3.0 Model Exchange FMU (the same model, me_ball_model.h)."""
    return build_me_ball(tmp_path_factory.mktemp("me_ball"), fmi_version=request.param)


def test_the_fixture_is_a_valid_fmu(ball_fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(ball_fmu)) == []


def _run(ball_fmu, stop_time, values=None, a_in=lambda t: 0.0, tolerance=1e-8):
    c = Component.load("ball", ball_fmu, "model-exchange")
    start_component(c, values or {}, stop_time, tolerance)
    try:
        outcome = run_fixed_step([c], [], stop_time, STEP, input_drivers=[("ball", "a_in", a_in)])
        return outcome, dict(c.integrator.counts), c.integrator.rhs_calls
    finally:
        c.free()


def _closed_form(times, a_in, kick=None):
    """(h, v) at each communication point: a_in(t_k) held over [t_k, t_k+1), the kick (time, dv)."""
    ball, out = BallMotion(), [(BallMotion().h, 0.0)]
    for before, t in zip(times[:-1], times[1:]):
        if kick and before < kick[0] <= t:
            ball.fly(kick[0], a_in(before))
            ball.kick(kick[1])
        ball.fly(t, a_in(before))
        out.append((ball.h, ball.v))
    return np.array(out), ball.bounce_times


def test_bounces_are_state_events_at_the_closed_form_times(ball_fmu):
    outcome, counts, rhs_calls = _run(ball_fmu, 2.0)
    r = outcome.result
    assert outcome.complete, outcome.message
    expected, bounces = _closed_form(r["time"], lambda t: 0.0)
    assert np.allclose(bounces[:4], [0.45152364, 1.08365674, 1.52614991, 1.83589512], atol=1e-8)  # t1 = sqrt(2 h0/g), then + 2 e^k g t1/g
    assert len(bounces) == 4 and counts["state_events"] == 4 and r["ball.bounces"][-1] == 4
    assert np.max(np.abs(r["ball.h"] - expected[:, 0])) < 2.5e-5  # m (measured 1.6e-5)
    assert np.max(np.abs(r["ball.v"] - expected[:, 1])) < 2e-4  # m/s (measured 1.24e-4)
    assert r["ball.h"].min() >= -1e-9  # never through the floor
    # one restart at each of the 400 communication points, one after each event inside a step
    assert counts["restarts"] == 400 + 4 and counts["time_events"] == counts["step_events"] == 0
    assert rhs_calls > 0


def test_input_jumps_time_and_step_events(ball_fmu):
    """a_in jumps from 0 to 5 m/s^2 at 0.3 s (held from that communication point on), a time event
    adds 1.5 m/s at 0.8127 s (between two points), and a step event is asked for from 0.5 s."""
    a_in = lambda t: 5.0 if t >= 0.3 - 1e-12 else 0.0  # noqa: E731
    outcome, counts, _ = _run(ball_fmu, 1.5, {"t_kick": 0.8127, "dv": 1.5, "t_step_event": 0.5}, a_in)
    r = outcome.result
    assert outcome.complete, outcome.message
    expected, bounces = _closed_form(r["time"], a_in, kick=(0.8127, 1.5))
    assert len(bounces) == 1 and counts["state_events"] == 1 and r["ball.bounces"][-1] == 1
    assert counts["time_events"] == 1 and r["ball.kicks"][-1] == 1
    assert counts["step_events"] == 1 and r["ball.step_events"][-1] == 1
    after_step_event = r["time"] >= 0.5 + STEP
    assert np.all(r["ball.step_events"][after_step_event] == 1) and np.all(r["ball.step_events"][r["time"] <= 0.5] == 0)
    assert np.max(np.abs(r["ball.h"] - expected[:, 0])) < 2e-5  # m (measured 1.4e-5)
    assert np.max(np.abs(r["ball.v"] - expected[:, 1])) < 1e-5  # m/s (measured 7.5e-6)


def test_the_tolerance_reaches_cvode(ball_fmu):
    """The same run at rtol 1e-10: about 100 times closer to the closed form (measured 91x in h)."""
    errors = []
    for tolerance in (1e-8, 1e-10):
        outcome, _, _ = _run(ball_fmu, 2.0, tolerance=tolerance)
        expected, _ = _closed_form(outcome.result["time"], lambda t: 0.0)
        errors.append(np.max(np.abs(outcome.result["ball.h"] - expected[:, 0])))
    assert errors[1] < errors[0] / 30


def test_a_nan_input_stops_the_run_naming_it(ball_fmu):
    outcome, _, _ = _run(ball_fmu, 0.1, a_in=lambda t: float("nan") if t >= 0.05 - 1e-12 else 0.0)
    assert not outcome.complete
    setter = "fmi3SetFloat64" if ball_fmu.stem == "MeBall3" else "fmi2SetReal"
    assert "run stopped at t = 0.05 s" in outcome.message and setter in outcome.message, outcome.message
    assert "a_in = nan m/s2 is not a finite number" in outcome.message, outcome.message
    assert len(outcome.result) == 10  # the rows before


def test_an_fmu_failing_inside_cvode_stops_the_run_with_its_message(ball_fmu, capfd):
    """fmi2GetDerivatives refused from 0.0512 s on, inside CVode's right-hand side: the run stops
    in that step with the call and the FMU's words, not with CVode's nor silently."""
    outcome, _, _ = _run(ball_fmu, 0.1, {"t_fail": 0.0512})
    derivatives = "fmi3GetContinuousStateDerivatives" if ball_fmu.stem == "MeBall3" else "fmi2GetDerivatives"
    assert not outcome.complete and outcome.message.startswith("run stopped at t = 0.05 s, "), outcome.message
    assert derivatives in outcome.message and "ball says derivatives refused at t = 0.05" in outcome.message, outcome.message
    assert len(outcome.result) == 11  # 0 .. 0.05 s
    assert "right-hand side routine failed" not in capfd.readouterr().err  # said once, by the master


def test_an_fmu_without_the_interface_is_refused_in_one_line(ball_fmu):
    with pytest.raises(SystemConfigError, match=rf"^plant: {ball_fmu.name} declares no co-simulation interface "
                                                r"\(it declares model-exchange only: run it with hydroarm simulate "
                                                r"--plant-interface model-exchange; compare, sweep and the exports "
                                                r"need a co-simulation plant such as HydraulicArm.fmu\)$"):
        Component.load("plant", ball_fmu)



def test_a_bad_tolerance_is_refused(ball_fmu):
    c = Component.load("ball", ball_fmu, "model-exchange")
    with pytest.raises(ValueError, match="relative tolerance -1.0 must be a positive finite number"):
        ModelExchangeIntegrator(c, 0.0, -1.0)
    with pytest.raises(RunError, match=rf"ball \({ball_fmu.name}\) rejected its initialization: "
                                       r"a_in = nan m/s2 is not a finite number$"):
        start_component(c, {"a_in": float("nan")}, 1.0)


SINE = Path(__file__).resolve().parents[2] / "scenarios" / "sine.toml"


@pytest.mark.parametrize("command, out", [("export-ssp", "loop.ssp"), ("export-fmu", "Loop.fmu")])
def test_exports_refuse_a_model_exchange_plant_in_one_line(command, out, tmp_path, capsys):
    from orchestrator.cli import main

    assert main([command, str(SINE), "--out", str(tmp_path / out), "--fmu-dir", str(tmp_path),
                 "--plant-interface", "model-exchange"]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"hydroarm {command}: error: plant interface model-exchange: ") and err.count("\n") == 1, err
    assert "hydroarm simulate --plant-interface model-exchange" in err and not (tmp_path / out).exists()


def test_a_plant_tolerance_needs_model_exchange(tmp_path, capsys):
    from orchestrator.cli import main

    assert main(["simulate", str(SINE), "--fmu-dir", str(tmp_path), "--plant-tolerance", "1e-9", "--out", str(tmp_path / "run")]) == 1
    assert "a plant tolerance is the model-exchange master's CVode tolerance" in capsys.readouterr().err
    assert main(["simulate", str(SINE), "--fmu-dir", str(tmp_path), "--plant-interface", "model-exchange",
                 "--plant-tolerance", "2", "--out", str(tmp_path / "run")]) == 1
    assert "plant tolerance 2.0 must be a relative tolerance, a number in (0, 1)" in capsys.readouterr().err


def test_the_default_model_exchange_plant_is_the_sibling_fmu(tmp_path):
    from orchestrator.core.simulation import resolve_scenario

    sc = resolve_scenario(SINE, fmu_dir=tmp_path, plant_interface="model-exchange")
    assert sc.fmus["plant"] == tmp_path / "HydraulicArmME.fmu" and sc.plant_tolerance is None
    assert sc.to_dict()["plant_interface"] == "model-exchange"
    assert "plant_interface" not in resolve_scenario(SINE, fmu_dir=tmp_path).to_dict()  # co-simulation manifests unchanged
