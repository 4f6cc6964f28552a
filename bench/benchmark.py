"""Performance benchmark of the hydroarm co-simulation: one table, printed (docs/performance.md).

    python -m bench.benchmark            # full run, a few minutes
    python -m bench.benchmark --quick    # smoke version (tiny stop times, 1 repetition), for CI
    python -m bench.benchmark --only engines,kernel   # some sections only (SECTIONS), in the table's order

Every figure is the median of `--repeat` runs (5 by default); a comparison is the median of the
ratios of runs made side by side (the variants are interleaved within each repetition), so that
a slow patch of a shared machine hits both sides of the ratio alike. Targets are reported, not
asserted: tests/test_benchmark_smoke.py checks that the quick mode completes (the other engines
included, on runs of 0.1 and 0.2 s) and that each engine's run ends at its stop time.
"""
import argparse
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from bench.monolithic import simulate_monolithic
from orchestrator.core.simulation import simulate
from orchestrator.core import system

from bench.provenance import load_average, source_commit

REPO = Path(__file__).resolve().parent.parent
SCENARIO = REPO / "scenarios" / "sine.toml"
STEP = 0.005  # s, the scenario's communication step
# The plant setting of the overhead section: physics made as cheap as the plant runs stably.
# rk4 x1 (the paper's RK4 at 5 ms) is not: on this sine its rod side's orifice allows 3.5 ms at
# 0.035 s (arm_model.make_rk4_step_bounds) and the run goes non-finite at 0.63 s. rk4 x2 (2.5 ms)
# stays inside the estimated stable step for the whole 10 s (tests/test_benchmark_smoke.py).
OVERHEAD_PLANT = {"solver": "rk4", "rk4_substeps": 2}
FULL_HEADLINE_STOP = 10.0  # s, the headline and overhead runs without --quick
CLI = [sys.executable, "-c", "import sys; from orchestrator.cli import main; sys.exit(main())"]  # = `hydroarm`
# The table's sections, in its order (--only picks some).
SECTIONS = ("headline", "kernel", "overhead", "engines", "scaling", "accuracy", "memory")


# --- timing helpers ----------------------------------------------------------------------------
# The clock of the in-process figures (--clock): "cpu" is this process's CPU time, which other
# jobs on a shared machine do not inflate (ours runs in one thread: the FMUs run in this
# interpreter); "wall" is elapsed time. The other engines run in subprocesses with their own
# threads and processes (Ecos's proxyfmu), so they are always timed by the wall clock.
CLOCKS = {"cpu": time.process_time, "wall": time.perf_counter}
clock = CLOCKS["cpu"]


def timed(fn):
    start = clock()
    value = fn()
    return clock() - start, value


def interleaved(variants: dict, repeat: int) -> dict:
    """{name: [wall times]}: every variant once per repetition, in turn."""
    times = {name: [] for name in variants}
    for _ in range(repeat):
        for name, fn in variants.items():
            times[name].append(timed(fn)[0])
    return times


def median_ratio(times: dict, num: str, den: str) -> float:
    return statistics.median(a / b for a, b in zip(times[num], times[den]))


def med(values) -> float:
    return statistics.median(values)


def fmt_s(seconds: float) -> str:
    return f"{seconds * 1e3:.1f} ms" if seconds < 1.0 else f"{seconds:.2f} s"


# --- the runs ----------------------------------------------------------------------------------
def cosim(stop_time, plant=None, scenario=SCENARIO, controller=None):
    overrides = {name: values for name, values in (("plant", plant), ("controller", controller)) if values}
    run = simulate(scenario, stop_time=stop_time, overrides=overrides or None)
    if not run.complete:
        raise RuntimeError(run.message)
    return run.result


def mono(stop_time, plant=None, controller=None):
    plant = dict(plant or {})
    solver = {key: plant.pop(key) for key in ("solver", "rtol", "rk4_substeps", "kernel") if key in plant}
    return simulate_monolithic(stop_time, Tc=STEP, controller=controller, **solver)


class CallCounter:
    """Counts the master's FMI calls of one run (every fmi2GetReal, fmi2SetReal and fmi2DoStep
    of the stepping loop, which makes them through system.unconverted_function), untimed."""

    NAMES = ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep")

    def __enter__(self):
        self.counts = dict.fromkeys(self.NAMES, 0)
        self._original = system.unconverted_function
        counts, original = self.counts, self._original

        def counting(slave, name):
            function = original(slave, name)
            if name not in counts:
                return function

            def counted(*args):
                counts[name] += 1
                return function(*args)

            return counted

        system.unconverted_function = counting
        return self

    def __exit__(self, *exc):
        system.unconverted_function = self._original


# --- the native kernel (issue 25) ----------------------------------------------------------------
PYTHON_KERNEL = {"plant": {"kernel": "python"}, "controller": {"kernel": "python"}}


def use_native_kernel() -> str:
    """Build the plant's native kernel from the working tree and have this process's pure modules
    (the monolithic loop, the plant integrator timed below) load it, as an FMU loads its packed
    copy; returns its path."""
    from fmu_build.kernel_build import build_kernel
    from plant_fmu import native_kernel

    path = build_kernel()
    native_kernel.use_library(path)
    native_kernel.load()  # raises here, not silently in the loop, if it does not load
    return str(path)


class DoStepTimer:
    """CPU time (the benchmark's clock) of every fmi2DoStep of a co-simulation, per model identifier."""

    def __enter__(self):
        self.seconds, self.calls = {}, {}
        self._original = system.unconverted_function
        seconds, calls, original = self.seconds, self.calls, self._original

        def timing(slave, name):
            function = original(slave, name)
            if name != "fmi2DoStep":
                return function
            who = getattr(slave, "modelIdentifier", "?")
            seconds.setdefault(who, 0.0)
            calls.setdefault(who, 0)

            def timed_step(*args):
                start = clock()
                status = function(*args)
                seconds[who] += clock() - start
                calls[who] += 1
                return status

            return timed_step

        system.unconverted_function = timing
        return self

    def __exit__(self, *exc):
        system.unconverted_function = self._original


def plant_step_costs(stop_time, repeat) -> dict:
    """{kernel: [s per communication step]} of the plant's doStep physics (ArmIntegrator.advance
    and the published quantities, what HydraulicArm.step runs) on the currents of a sine
    co-simulation, native and python interleaved."""
    from plant_fmu import arm_model
    from plant_fmu.arm_integration import ArmIntegrator

    currents = cosim(stop_time)["controller.i_valve"]
    params = arm_model.default_parameters()

    def run(kernel):
        arm = ArmIntegrator(params, kernel=kernel)
        if kernel == "native" and arm.kernel_note:
            raise RuntimeError(arm.kernel_note)
        for i in currents[:-1]:
            arm.advance(STEP, float(i), 0.0)
            arm.published()

    times = interleaved({"native": lambda: run("native"), "python": lambda: run("python")}, repeat)
    return {kernel: [t / (len(currents) - 1) for t in values] for kernel, values in times.items()}


def kernel_comparison(table, repeat, stop_time) -> None:
    """The rows of the native kernel: plant doStep (its physics alone, and the HydraulicArm FMU's
    whole fmi2DoStep) and the whole sine per macro step, native against python (ratios of runs
    side by side), the monolithic loop on the same kernel, and the per-step cost of each FMU's
    doStep and of the master (the rest of the loop)."""
    steps = int(round(stop_time / STEP))
    plant = plant_step_costs(stop_time, repeat)
    # The fixed cost of a run (a one-step run: load, instantiate, initialize, free) is taken out
    # of each co-simulation, so that what is compared is the cost of a macro step.
    times = interleaved({"native": lambda: cosim(stop_time), "python": lambda: cosim(stop_time, **PYTHON_KERNEL),
                         "setup": lambda: cosim(STEP), "setup_python": lambda: cosim(STEP, **PYTHON_KERNEL),
                         "mono": lambda: mono(stop_time), "mono_python": lambda: mono(stop_time, {"kernel": "python"},
                                                                                       {"kernel": "python"})}, repeat)
    per_step = {"native": [(a - b) / steps for a, b in zip(times["native"], times["setup"])],
                "python": [(a - b) / steps for a, b in zip(times["python"], times["setup_python"])],
                "mono": [a / steps for a in times["mono"]], "mono_python": [a / steps for a in times["mono_python"]]}
    # Each FMU's fmi2DoStep timed around the call, the two kernels' runs interleaved.
    kernels = {"native": {}, "python": PYTHON_KERNEL}
    setup = {"native": med(times["setup"]), "python": med(times["setup_python"])}
    per_fmu, totals = {label: {} for label in kernels}, {label: [] for label in kernels}
    for _ in range(repeat):
        for label, overrides in kernels.items():
            with DoStepTimer() as timer:
                totals[label].append(timed(lambda: cosim(stop_time, **overrides))[0] - setup[label])
            for who, seconds in timer.seconds.items():
                per_fmu[label].setdefault(who, []).append(seconds / timer.calls[who])
    plant_fmu = {label: per_fmu[label]["HydraulicArm"] for label in kernels}
    table.add("plant doStep physics, native kernel (advance + published)", f"{med(plant['native']) * 1e6:.1f} us")
    table.add("plant doStep physics, python kernel", f"{med(plant['python']) * 1e6:.1f} us")
    table.add("  plant doStep physics: python / native", f"{median_ratio(plant, 'python', 'native'):.1f}x", ">= 6x")
    table.add("  plant FMU doStep (HydraulicArm's fmi2DoStep in the sine): python / native",
              f"{median_ratio(plant_fmu, 'python', 'native'):.1f}x ({med(plant_fmu['python']) * 1e6:.1f} / "
              f"{med(plant_fmu['native']) * 1e6:.1f} us)")
    table.add("sine per macro step, native kernel (3 FMUs, dopri5 rtol 1e-6; a 1-step run's cost taken out)",
              f"{med(per_step['native']) * 1e6:.1f} us")
    table.add("sine per macro step, python kernel", f"{med(per_step['python']) * 1e6:.1f} us")
    table.add("  whole sine co-simulation per macro step: python / native", f"{median_ratio(per_step, 'python', 'native'):.2f}x",
              ">= 2.5x")
    table.add("monolithic loop per macro step, native / python kernel",
              f"{med(per_step['mono']) * 1e6:.1f} / {med(per_step['mono_python']) * 1e6:.1f} us")
    table.add("  co-simulation / monolithic per macro step, both native", f"{median_ratio(per_step, 'native', 'mono'):.2f}")
    table.add("  FMI crossing per macro step (cosim - mono, native)",
              f"{statistics.median(a - b for a, b in zip(per_step['native'], per_step['mono'])) * 1e6:.1f} us")
    for label in kernels:
        parts = ", ".join(f"{who} {med(values) * 1e6:.1f}" for who, values in sorted(per_fmu[label].items()))
        master = med(totals[label]) / steps - sum(med(values) for values in per_fmu[label].values())
        table.add(f"  per-step cost with the {label} kernel: doStep of each FMU; master (the rest)",
                  f"{parts}; master {master * 1e6:.1f} us")


def fmi_calls_per_step(stop_time) -> dict:
    """FMI calls per macro step, counted over a run: gets and sets happen at every
    communication point (steps + 1 of them), doSteps once per step."""
    with CallCounter() as counter:
        result = cosim(stop_time)
    points = len(result)
    return {k: v / (points - 1 if k == "fmi2DoStep" else points) for k, v in counter.counts.items()}


def single_fmi_calls(repeat, calls) -> dict:
    """{what: s per call} of single FMI calls as the stepping loop makes them (RealPort,
    StepCaller), each the median of `repeat` rounds of `calls` calls."""
    from orchestrator.core.simulation import default_fmu_dir

    components = {}
    for name in ("HydraulicArm", "Trajectory", "SlidingModeController"):
        component = system.Component.load(name, default_fmu_dir() / f"{name}.fmu")
        component.instantiate(name)
        component.slave.setupExperiment(startTime=0.0)
        component.slave.enterInitializationMode()
        component.slave.exitInitializationMode()
        components[name] = component
    plant, trajectory, controller = components["HydraulicArm"], components["Trajectory"], components["SlidingModeController"]
    real_outputs = lambda c: [v.name for v in c.outputs if v.type == "Real"]  # noqa: E731
    controller_inputs = system.RealPort(controller, [v.name for v in controller.inputs])
    controller_inputs.array[:] = [0.0, 0.0, 0.0, 0.0, 0.26, 0.0, 200e5, 300e5]  # theta_ref.. jerk_ref, theta, omega, p1, p2
    stepper, clock_t = system.StepCaller([trajectory], STEP), [0.0]

    def trajectory_step():
        stepper.step_all(clock_t[0])
        clock_t[0] += STEP

    cases = {
        "fmi2GetReal, 1 plant output (the bare crossing)": system.RealPort(plant, ["theta"]).read,
        "fmi2GetReal, 14 plant outputs": system.RealPort(plant, real_outputs(plant)).read,
        "fmi2SetReal, 2 plant inputs": system.RealPort(plant, ["i_valve", "tau_ext"]).write,
        "fmi2SetReal, 8 controller inputs": controller_inputs.write,
        "fmi2DoStep, trajectory (one reference evaluation)": trajectory_step,
    }
    out = {}
    try:
        for what, call in cases.items():
            rounds = []
            for _ in range(repeat):
                start = clock()
                for _ in range(calls):
                    call()
                rounds.append((clock() - start) / calls)
            out[what] = med(rounds)
    finally:
        for component in components.values():
            component.free()
    return out


# --- accuracy reference (as tests/test_plant_accuracy.py) ---------------------------------------
def scipy_reference_theta(stop_time):
    """theta at every sample: closed loop of the pure SMC law with scipy LSODA (rtol 1e-10) per period."""
    from scipy.integrate import solve_ivp

    from controller_fmu import sliding_mode_law
    from trajectory_fmu import trajectory_shapes
    from controller_fmu.controller_interface import SampledController
    from plant_fmu import arm_model

    params = arm_model.default_parameters()
    f = arm_model.make_derivatives(params)
    atol = np.array([1e-12, 1e-11, 1e-3, 1e-3, 1e-15])
    ctrl = SampledController(sliding_mode_law.SlidingModeController(sliding_mode_law.default_parameters(), STEP),
                             200.0, "measured")
    ref = trajectory_shapes.make_reference(trajectory_shapes.default_parameters())
    state = arm_model.initial_state(params)
    thetas = [state[0]]
    for k in range(int(round(stop_time / STEP))):
        r = ref(k * STEP)
        i, _ = ctrl.command(r, *state[:4])
        ctrl.advance(r, *state[:4])
        sol = solve_ivp(lambda t, y: f(tuple(y), i, 0.0), (0.0, STEP), state, method="LSODA", rtol=1e-10, atol=atol)
        if not sol.success:
            raise RuntimeError(f"scipy reference failed at t = {k * STEP} s: {sol.message}")
        state = tuple(sol.y[:, -1])
        thetas.append(state[0])
    return np.array(thetas)


def theta_error(result, reference) -> float:
    theta = result["theta"] if "theta" in result.dtype.names else result["plant.theta"]
    if len(theta) != len(reference) or not np.all(np.isfinite(theta)):
        return math.inf
    return float(np.max(np.abs(theta - reference)))


# --- other engines (subprocesses: each engine with its own threads, logger and interpreter state) -
# Each script prints "RESULT <wall s from before the import to the end of the run> <simulated time
# of the last sample, s> <plant theta there, rad>". Every engine makes the run's whole number of
# steps: Ecos's step_until(10.0) stops at 9.995 s (its time is a sum of doubles, 9.995000000000163
# there, and it takes no step that would end past the target), so it is told the number of steps.
ENGINE_SCRIPTS = {
    "hydroarm": """
        import time
        start = time.perf_counter()
        from orchestrator.core.simulation import simulate
        run = simulate(SSP, stop_time=STOP)
        assert run.complete, run.message
        elapsed = time.perf_counter() - start
        print("RESULT", elapsed, run.result["time"][-1], run.result["plant.theta"][-1])
    """,
    "libcosimpy": """
        import time
        start = time.perf_counter()
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        log_output_level(CosimLogLevel.ERROR)
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimObserver import CosimObserver
        execution = CosimExecution.from_ssp_file(ssp_path=SSP, step_size=int(round(STEP * 1e9)))
        observer = CosimObserver.create_last_value()
        execution.add_observer(observer)
        assert execution.simulate_until(target_time=int(round(STOP * 1e9)))
        elapsed = time.perf_counter() - start
        plant = {s.name.decode(): s.index for s in execution.slave_infos()}["plant"]
        vr = next(v.reference for v in execution.slave_variables(plant) if v.name.decode() == "theta")
        print("RESULT", elapsed, execution.status().current_time * 1e-9, observer.last_real_values(plant, [vr])[0])
    """,
    "ecospy": """
        import time
        start = time.perf_counter()
        from ecospy import EcosSimulation
        sim = EcosSimulation(ssp_path=SSP, step_size=STEP)
        sim.init(parameter_set="scenario")
        sim.step(STEPS)
        elapsed = time.perf_counter() - start
        end, theta = sim.get_time(), sim.get_real("plant::theta")
        sim.terminate()
        print("RESULT", elapsed, end, theta)
    """,
}

ENGINE_LONG_STOP = 60.0  # s, the engines' long run, where start-up is not most of the run
QUICK_ENGINE_STOPS = (0.1, 0.2)  # s, --quick's headline and long runs (0.1 s: step_until fell short there too)


class EngineRun(NamedTuple):
    seconds: float  # wall clock, from before the engine's import to the end of the run
    end_time: float  # s, simulated time of the last sample
    theta: float  # rad, plant theta at end_time
    cpu_seconds: float = math.nan  # user + sys of the whole subprocess (its threads and children)


def children_cpu_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_engine(name, ssp, stop_time) -> EngineRun:
    """One run of `ssp` by engine `name` in a subprocess; raises RuntimeError with the reason if
    it fails or if its last sample is not at stop_time (a run one step short is not the run)."""
    steps = int(round(stop_time / STEP))
    code = f"SSP = {str(ssp)!r}\nSTEP = {STEP!r}\nSTOP = {stop_time!r}\nSTEPS = {steps!r}\n" + textwrap.dedent(ENGINE_SCRIPTS[name])
    cpu_before = children_cpu_seconds()  # the engines run one at a time: the difference is this run's
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, cwd=REPO)
    cpu = children_cpu_seconds() - cpu_before
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            run = EngineRun(*map(float, line.split()[1:]), cpu_seconds=cpu)
            # libcosim counts integer nanoseconds, Ecos adds doubles (1.6e-13 s over 2000 steps)
            if abs(run.end_time - stop_time) > 1e-9 * max(1.0, stop_time):
                raise RuntimeError(f"{name}'s last sample is at t = {run.end_time!r} s, not at the stop time {stop_time!r} s")
            return run
    tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
    raise RuntimeError(f"{name} exited with {proc.returncode}: {tail[:160]}")


def export_ssp(folder) -> Path:
    out = Path(folder) / "sine.ssp"
    proc = subprocess.run(CLI + ["export-ssp", str(SCENARIO), "--out", str(out)],
                          capture_output=True, text=True, timeout=300, cwd=REPO)
    if proc.returncode != 0 or not out.is_file():
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"export-ssp failed: {tail[:160]}")
    return out


def engine_comparison(table, repeat, headline_stop, long_stop) -> None:
    """The rows of the other engines on the same SSP (docs/performance.md, "Other engines").

    Every run is a subprocess timed from before the engine's import to the end of its run. The
    whole run of the headline's length is reported as measured: in a fresh process it is mostly
    start-up, and an fmpy-based master pays numpy's and fmpy's import there. The targets are on
    what the master does once started: the cost per macro step, (headline run - one-step run) /
    (steps between them), and the whole long run. Runs of the three lengths and the engines are
    interleaved within each repetition."""
    lengths = (STEP, headline_stop, long_stop)
    with tempfile.TemporaryDirectory(prefix="hydroarm_bench_") as folder:
        ssp = export_ssp(folder)
        runs = {(name, stop): [] for name in ENGINE_SCRIPTS for stop in lengths}
        failures = {}
        for _ in range(repeat):
            for stop in lengths:
                for name in ENGINE_SCRIPTS:
                    if name in failures:
                        continue
                    try:
                        runs[name, stop].append(run_engine(name, ssp, stop))
                    except (RuntimeError, subprocess.TimeoutExpired) as error:
                        failures[name] = str(error)
    if "hydroarm" in failures:
        raise RuntimeError(failures["hydroarm"])
    ok = [name for name in ENGINE_SCRIPTS if name not in failures]
    at = {stop: {name: [run.seconds for run in runs[name, stop]] for name in ok} for stop in lengths}
    final = {name: runs[name, headline_stop][-1] for name in ok}
    steps = int(round(headline_stop / STEP)) - 1
    startup = {name: med(at[STEP][name]) for name in ok}
    per_step = {name: med((b - a) / steps for a, b in zip(at[STEP][name], at[headline_stop][name])) for name in ok}
    table.add(f"ours on the SSP (subprocess, load + run {headline_stop:g} s)", fmt_s(med(at[headline_stop]["hydroarm"])))
    for name in ("libcosimpy", "ecospy"):
        if name in failures:
            table.add(f"{name} / ours", f"n/a ({failures[name]})", ">= 1.5 per step and long run")
            continue
        table.add(f"{name} / ours, whole {headline_stop:g} s run (theta at {final[name].end_time:g} s: "
                  f"{final[name].theta:.6f} vs {final['hydroarm'].theta:.6f})",
                  f"{median_ratio(at[headline_stop], name, 'hydroarm'):.2f}", "(as measured)")
    names = ", ".join(ok)
    table.add(f"  start-up (one-step run): {names}", ", ".join(fmt_s(startup[n]) for n in ok))
    table.add(f"  per macro step once started ({headline_stop:g} s run - one-step run): {names}",
              ", ".join(f"{per_step[n] * 1e6:.0f} us" for n in ok))
    # The same by the CPU time of each subprocess (user + sys, all its threads): what the load of
    # a shared machine moves least (the wall-clock rows above stretch with it, engine by engine
    # differently: docs/performance.md, "The spread").
    cpu = {stop: {name: [run.cpu_seconds for run in runs[name, stop]] for name in ok} for stop in lengths}
    cpu_per_step = {name: med((b - a) / steps for a, b in zip(cpu[STEP][name], cpu[headline_stop][name])) for name in ok}
    table.add(f"  cpu time per macro step once started: {names}", ", ".join(f"{cpu_per_step[n] * 1e6:.0f} us" for n in ok))
    for name in ok[1:]:
        table.add(f"  {name} / ours: start-up", f"{median_ratio(at[STEP], name, 'hydroarm'):.2f}")
        table.add(f"  {name} / ours: per macro step once started", f"{per_step[name] / per_step['hydroarm']:.2f}", ">= 1.5")
        table.add(f"  {name} / ours: whole {long_stop:g} s run", f"{median_ratio(at[long_stop], name, 'hydroarm'):.2f}",
                  ">= 1.5")
        table.add(f"  {name} / ours: cpu time per macro step; whole {long_stop:g} s run's cpu time",
                  f"{cpu_per_step[name] / cpu_per_step['hydroarm']:.2f}; {median_ratio(cpu[long_stop], name, 'hydroarm'):.2f}")


# --- memory ------------------------------------------------------------------------------------
def peak_rss_of_cli_runs(stop_time, out_dir, runs, parallel):
    """Peak RSS (MB) of each of `runs` runs of `hydroarm simulate` writing its run folder, from
    wait4's rusage of that child. Peak RSS does not depend on the other runs, so up to `parallel`
    run at once (a 1000 s run takes tens of seconds)."""
    peaks, running, started = [], {}, 0
    while len(peaks) < runs:
        while started < runs and len(running) < parallel:
            cmd = CLI + ["simulate", str(SCENARIO), "--stop-time", repr(stop_time), "--out", str(Path(out_dir) / f"run{started}")]
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=REPO)
            running[proc.pid] = proc
            started += 1
        pid, status, usage = os.wait4(-1, 0)
        proc = running.pop(pid, None)
        if proc is None:
            continue
        stderr = proc.stderr.read().decode(errors="replace")
        proc.stderr.close()
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            for other in running.values():
                other.kill()
                other.wait()
            raise RuntimeError(f"hydroarm simulate exited with {proc.returncode}: {stderr.strip()[-200:]}")
        peaks.append(usage.ru_maxrss / 1024.0)  # ru_maxrss is in KiB on Linux
    return peaks


# --- the table ---------------------------------------------------------------------------------
class Table:
    def __init__(self):
        self.rows = []

    def add(self, what, value, target=""):
        self.rows.append((what, value, target))
        print(f"  .. {what}: {value}", file=sys.stderr, flush=True)

    def print(self):
        widths = [max(len(r[i]) for r in self.rows + [("measurement", "value", "target")]) for i in range(3)]
        line = "| " + " | ".join(f"{{:{w}}}" for w in widths) + " |"
        print(line.format("measurement", "value", "target"))
        print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
        for row in self.rows:
            print(line.format(*row))


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for text in Path("/proc/cpuinfo").read_text().splitlines():
            if text.startswith("model name"):
                cpu = text.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{os.cpu_count()} CPUs ({cpu}), Python {platform.python_version()}, {platform.system()} {platform.release()}"


def sections_of(text: str) -> tuple:
    """--only's sections, in the table's order; argparse's error names an unknown one."""
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in SECTIONS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"{', '.join(unknown) or repr(text)}: not a section (sections: {', '.join(SECTIONS)})")
    return tuple(name for name in SECTIONS if name in names)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smoke version: tiny stop times, 1 repetition")
    parser.add_argument("--repeat", type=int, help="runs per figure (default 5; 1 with --quick)")
    parser.add_argument("--skip-engines", action="store_true", help="leave out libcosimpy and ecospy")
    parser.add_argument("--only", type=sections_of, default=SECTIONS, metavar="SECTION[,SECTION...]",
                        help=f"run only these sections of the table ({', '.join(SECTIONS)}); default all")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="cpu",
                        help="clock of the in-process figures (default cpu: this process's CPU time)")
    args = parser.parse_args(argv)
    global clock
    clock = CLOCKS[args.clock]
    quick = args.quick
    repeat = args.repeat or (1 if quick else 5)
    headline_stop = 0.05 if quick else FULL_HEADLINE_STOP
    scaling_stops = (0.01, 0.05, 0.1) if quick else (1.0, 10.0, 100.0)
    accuracy_stop = 0.05 if quick else 10.0
    memory_stop = 0.1 if quick else 1000.0
    started = time.perf_counter()
    load_at_start, commit = load_average(), source_commit()  # the code as it is when the run starts
    table = Table()
    print(f"hydroarm benchmark{' (quick)' if quick else ''}: {machine()}; median of {repeat} run(s)", file=sys.stderr)
    section_start = [started]

    def section(name):
        now = time.perf_counter()
        print(f"  [{name}: {now - section_start[0]:.1f} s]", file=sys.stderr, flush=True)
        section_start[0] = now

    # The monolithic loop runs the kernel the FMUs carry (built from the same sources).
    print(f"native kernel: {use_native_kernel()}", file=sys.stderr)
    # Warm up once: FMU extraction (once per process) and imports are not what we measure.
    cosim(0.01)
    mono(0.01)

    # 1 + 2: headline and FMI overhead, side by side.
    if "headline" in args.only:
        times = interleaved({"cosim": lambda: cosim(headline_stop), "mono": lambda: mono(headline_stop)}, repeat)
        headline = med(times["cosim"])
        same = float(np.max(np.abs(cosim(headline_stop)["plant.theta"] - mono(headline_stop)["theta"])))
        table.add(f"sine {headline_stop:g} s via simulate() (3 FMUs, dopri5 rtol 1e-6, 5 ms)", fmt_s(headline))
        table.add(f"  real-time factor (simulated s per {args.clock} s)", f"{headline_stop / headline:.1f}x", ">= 50x")
        table.add("monolithic loop, same physics and law", fmt_s(med(times["mono"])))
        table.add("  co-simulation / monolithic", f"{median_ratio(times, 'cosim', 'mono'):.2f}", "<= 1.3")
        table.add("  max |theta_cosim - theta_mono|", f"{same:.1e} rad", "~1e-12")
        section("headline")

    # 2b: the native kernel against the Python model (issue 25).
    if "kernel" in args.only:
        kernel_comparison(table, repeat, 0.1 if quick else 2.0)
        section("kernel")

    # 3: master overhead, physics made as cheap as the plant runs stably (OVERHEAD_PLANT).
    if "overhead" in args.only:
        cheap = OVERHEAD_PLANT
        # A one-step run gives the fixed cost of a run (load, instantiate, initialize, free), which
        # is taken out so that what remains is the cost of the stepping loop beyond the physics.
        times = interleaved({"cosim": lambda: cosim(headline_stop, cheap), "mono": lambda: mono(headline_stop, cheap),
                             "setup": lambda: cosim(STEP, cheap)}, repeat)
        steps = int(round(headline_stop / STEP))
        setup = med(times["setup"])
        per_step = statistics.median((a - b - c) / steps for a, b, c in zip(times["cosim"], times["mono"], times["setup"]))
        table.add("fixed cost of a run (load, instantiate, init, free: a 1-step run)", fmt_s(setup))
        calls = fmi_calls_per_step(headline_stop)
        n_calls = sum(calls.values())
        table.add(f"overhead per macro step (cosim - mono, plant rk4 x{OVERHEAD_PLANT['rk4_substeps']})", f"{per_step * 1e6:.1f} us", "<= 15 us")
        table.add(f"  FMI calls per step ({', '.join(f'{v:g} {k[4:]}' for k, v in calls.items())})", f"{n_calls:g}")
        table.add("  overhead per FMI call (incl. the FMU-side plumbing)", f"{per_step / n_calls * 1e6:.1f} us")
        for what, cost in single_fmi_calls(repeat, 200 if quick else 5000).items():
            table.add(f"  {what}", f"{cost * 1e6:.2f} us")
        section("overhead")

    # 4: other engines on the same SSP (engine_comparison); --quick runs them briefly, so that
    # the smoke test goes through this code too.
    if "engines" in args.only:
        if args.skip_engines:
            table.add("libcosimpy / ours, ecospy / ours", "n/a (--skip-engines)")
        else:
            engine_stop, long_stop = QUICK_ENGINE_STOPS if quick else (headline_stop, ENGINE_LONG_STOP)
            try:
                engine_comparison(table, repeat, engine_stop, long_stop)
            except (RuntimeError, subprocess.TimeoutExpired) as error:
                table.add("libcosimpy / ours, ecospy / ours", f"n/a ({error})")
            section("engines")

    # 5a: scaling with simulated time.
    if "scaling" in args.only:
        times = interleaved({stop: (lambda stop=stop: cosim(stop)) for stop in scaling_stops}, repeat)
        previous = None
        for stop in scaling_stops:
            per_s = med(times[stop]) / stop
            growth = "" if previous is None else f"x{stop / previous:g} time: cost x{med(times[stop]) / med(times[previous]):.1f}"
            table.add(f"simulated {stop:g} s", f"{fmt_s(med(times[stop]))} ({per_s * 1e3:.1f} ms per simulated s)",
                      growth or "linear?")
            previous = stop

        section("scaling")

    # 5b: cost against plant accuracy.
    if "accuracy" in args.only:
        reference = scipy_reference_theta(accuracy_stop)
        section("scipy reference")
        settings = [("dopri5 rtol 1e-6 (default)", {"solver": "dopri5", "rtol": 1e-6}),
                    ("dopri5 rtol 1e-7", {"solver": "dopri5", "rtol": 1e-7}),
                    ("dopri5 rtol 1e-8", {"solver": "dopri5", "rtol": 1e-8}),
                    ("dopri5 rtol 1e-9", {"solver": "dopri5", "rtol": 1e-9}),
                    ("dopri5 rtol 1e-10", {"solver": "dopri5", "rtol": 1e-10}),
                    ("rk4 x1 (the paper's RK4 at 5 ms)", {"solver": "rk4", "rk4_substeps": 1}),
                    ("rk4 x5", {"solver": "rk4", "rk4_substeps": 5}),
                    ("rk4 x20", {"solver": "rk4", "rk4_substeps": 20})]
        errors, runnable = {}, {}
        for label, plant in settings:
            try:
                with np.errstate(all="ignore"):
                    errors[label] = theta_error(cosim(accuracy_stop, plant), reference)
                runnable[label] = lambda plant=plant: cosim(accuracy_stop, plant)
            except RuntimeError as error:  # the plant refused to go on (non-finite state)
                errors[label] = f"fails: {str(error)[:60]}"
        times = interleaved(runnable, repeat)
        for label, _ in settings:
            error = errors[label]
            text = f"{error:.1e} rad" if isinstance(error, float) else error
            cost = f"{fmt_s(med(times[label]))}, {accuracy_stop / med(times[label]):.0f}x RT" if label in times else "-"
            table.add(f"{label}: theta error vs scipy, {accuracy_stop:g} s", f"{text}; {cost}",
                      "< 1e-6 rad" if "default" in label else "")
        section("accuracy")

    # 6: memory of a long run with its results written to disk.
    if "memory" in args.only:
        with tempfile.TemporaryDirectory(prefix="hydroarm_bench_") as folder:
            rss = peak_rss_of_cli_runs(memory_stop, folder, repeat, max(1, min(repeat, os.cpu_count() or 1)))
        table.add(f"peak RSS, hydroarm simulate --stop-time {memory_stop:g} (results written)",
                  f"{med(rss):.0f} MB (max {max(rss):.0f}; whole process)", "< 300 MB")
        section("memory")

    print()
    print(f"hydroarm benchmark{' (quick)' if quick else ''} - {machine()} - commit {commit}")
    if args.only != SECTIONS:
        print(f"sections: {', '.join(args.only)} (--only; the others not run)")
    print(f"median of {repeat} run(s) per figure, in-process times by the {args.clock} clock; "
          f"total benchmark time {time.perf_counter() - started:.0f} s (wall); "
          f"load average {load_at_start:.1f} at the start, {load_average():.1f} at the end")
    print()
    table.print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
