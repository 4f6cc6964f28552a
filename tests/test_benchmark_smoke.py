"""The benchmark's quick mode runs to the end and prints its table (no timing is asserted), and
its engine code (bench.benchmark.run_engine) runs each engine to the stop time, not a step short."""
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bench import benchmark
from system_packages import require_library

REPO = Path(__file__).resolve().parent.parent
# 20 steps: Ecos's step_until(0.1), which the benchmark used, stopped at 0.095 s (as at 9.995 s of 10 s)
STOP = 0.1


@pytest.fixture(scope="module")
def fmus_for_subprocesses(fmu_dir):
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("HYDROARM_FMU_DIR", str(fmu_dir))  # the session's freshly built FMUs
        yield fmu_dir


@pytest.fixture(scope="module")
def ssp(fmus_for_subprocesses, tmp_path_factory):
    return benchmark.export_ssp(tmp_path_factory.mktemp("bench_ssp"))


def test_quick_benchmark_prints_the_table(fmus_for_subprocesses):
    proc = subprocess.run([sys.executable, "-m", "bench.benchmark", "--quick"], cwd=REPO,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    lines = proc.stdout.splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("| measurement"))
    rows = {line.split("|")[1].strip(): line.split("|")[2].strip() for line in lines[header + 2:] if line.startswith("|")}
    for what in ("via simulate()", "co-simulation / monolithic", "overhead per FMI call", "ours on the SSP",
                 "libcosimpy / ours, whole 0.1 s run (theta at 0.1 s", "ecospy / ours", "simulated",
                 "theta error vs scipy", "peak RSS"):
        assert any(what in row for row in rows), f"no row with {what!r} in:\n{proc.stdout}"
    # the engine code's rows hold numbers for libcosim (Ecos needs libtbb12: its own test below)
    for what in ("libcosimpy / ours: per macro step once started", "libcosimpy / ours: whole 0.2 s run"):
        assert math.isfinite(float(rows[what])), proc.stdout
    cpu_ratios = rows["libcosimpy / ours: cpu time per macro step; whole 0.2 s run's cpu time"].split("; ")
    assert all(math.isfinite(float(ratio)) for ratio in cpu_ratios), proc.stdout
    assert "load average" in proc.stdout and "commit" in proc.stdout


@pytest.mark.parametrize("engine", ["hydroarm", "libcosimpy"])
def test_engine_run_ends_at_the_stop_time(engine, ssp):
    run = benchmark.run_engine(engine, ssp, STOP)
    assert run.end_time == pytest.approx(STOP, rel=0, abs=1e-12)
    assert 0.0 < run.seconds < 300.0 and 0.0 < run.cpu_seconds < 300.0 and math.isfinite(run.theta)


def test_ecos_engine_run_ends_at_the_stop_time(ssp):
    require_library("libtbb.so.12", "libtbb12")  # ecospy's library and CLI load it
    run = benchmark.run_engine("ecospy", ssp, STOP)
    assert run.end_time == pytest.approx(STOP, rel=0, abs=1e-12)  # 0.10000000000000002: 20 doubles added
    # and theta there is ours at the same time: within the 1e-5 rad that tests/orchestrator/test_exchange.py
    # allows an engine (measured: 1e-16 here), where one step earlier theta is 4.0e-3 rad lower
    ours, one_step_earlier = benchmark.run_engine("hydroarm", ssp, STOP), benchmark.run_engine("hydroarm", ssp, STOP - benchmark.STEP)
    assert abs(run.theta - ours.theta) < 1e-5 < abs(ours.theta - one_step_earlier.theta) / 100


def test_a_run_that_ends_short_of_the_stop_time_is_refused(ssp, monkeypatch):
    short = benchmark.ENGINE_SCRIPTS["hydroarm"].replace("stop_time=STOP", "stop_time=STOP - STEP")
    monkeypatch.setitem(benchmark.ENGINE_SCRIPTS, "hydroarm", short)
    with pytest.raises(RuntimeError, match=r"hydroarm's last sample is at t = 0\.095 s, not at the stop time 0\.1 s"):
        benchmark.run_engine("hydroarm", ssp, STOP)


def test_the_overhead_setting_runs_the_full_headline_stably(fmus_for_subprocesses, monkeypatch):
    """The overhead section's plant setting (benchmark.OVERHEAD_PLANT) over the full benchmark's
    10 s, not --quick's 0.05 s: the monolithic loop never finds its rk4 substep beyond the stable
    step estimated from the state, and the co-simulation completes with finite states. The paper's
    rk4 x1, which the section used before, trips that estimate within 0.1 s (measured: 0.035 s,
    the rod side's orifice near tank) and went non-finite at 1.48 s (at 0.63 s with the relief
    sized for 200 mA)."""
    from bench.monolithic import simulate_monolithic
    from plant_fmu.arm_integration import ArmIntegrator

    flagged = []
    advance = ArmIntegrator.advance

    def recording(self, h, i_valve, tau_ext):
        state = advance(self, h, i_valve, tau_ext)
        if self.rk4_step_exceeded is not None and not flagged:
            flagged.append(self.rk4_step_exceeded)
        return state

    monkeypatch.setattr(ArmIntegrator, "advance", recording)
    result = simulate_monolithic(0.1, Tc=benchmark.STEP, solver="rk4", rk4_substeps=1)
    assert flagged and flagged[0][0] == benchmark.STEP  # the check has teeth
    flagged.clear()
    result = simulate_monolithic(benchmark.FULL_HEADLINE_STOP, Tc=benchmark.STEP, **benchmark.OVERHEAD_PLANT)
    assert not flagged, flagged
    assert all(math.isfinite(v) for name in ("theta", "p1", "p2") for v in result[name])
    cosim = benchmark.cosim(benchmark.FULL_HEADLINE_STOP, benchmark.OVERHEAD_PLANT)  # raises unless complete
    assert cosim["time"][-1] == pytest.approx(benchmark.FULL_HEADLINE_STOP) and all(map(math.isfinite, cosim["plant.theta"]))


def test_only_runs_the_sections_named(fmus_for_subprocesses):
    """--only engines: the engines' rows (the ones docs/performance.md re-measures alone), none of
    another section's, and the output says which sections ran; an unknown section is refused."""
    proc = subprocess.run([sys.executable, "-m", "bench.benchmark", "--quick", "--only", "engines"], cwd=REPO,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    rows = [line.split("|")[1].strip() for line in proc.stdout.splitlines() if line.startswith("|")][2:]
    assert any(row.startswith("ours on the SSP") for row in rows) and any("libcosimpy / ours" in row for row in rows), rows
    for other in ("via simulate()", "plant doStep physics", "overhead per macro step", "simulated", "theta error vs scipy",
                  "peak RSS"):
        assert not any(other in row for row in rows), (other, rows)
    assert "sections: engines (--only; the others not run)" in proc.stdout
    assert benchmark.sections_of("memory, kernel") == ("kernel", "memory")  # the table's order
    proc = subprocess.run([sys.executable, "-m", "bench.benchmark", "--only", "engines,speed"], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "speed: not a section (sections: headline, kernel, overhead, engines" in proc.stderr, proc.stderr
