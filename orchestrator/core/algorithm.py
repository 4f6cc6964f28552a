"""Master algorithms: fixed-step Gauss-Seidel and Jacobi (docs/orchestrator.md, "Timing").

Time is an integer step count k; t = t0 + k h, so no drift accumulates.

gauss-seidel (default): at each t_k every component's outputs are read, then the components
are visited in order (trajectory, controller, plant): each gets its inputs from the latest
outputs and, if its modelDescription declares direct feedthrough (the controller's does), its
outputs are read again so that they reflect this sample; then every component steps from t_k
to t_k+1. The controller's current computed from the samples at t_k is
held by the plant over [t_k, t_k+1): the paper's zero-order-hold sampled control.

jacobi: at each t_k every component's outputs are read first, then every input is set from
them, then all step: a value crosses a connection once per step, so the controller's output
read at t_k was computed from the inputs of t_k-1 (one period of delay), as libcosim and Ecos do.
"""
import ctypes
from dataclasses import dataclass
from functools import partial

import numpy as np
from fmpy.fmi1 import FMICallException

from orchestrator.core.interrupt import InterruptFlag
from orchestrator.core.model_exchange import IntegrationFailed
from orchestrator.core.recorder import Recorder
from orchestrator.core.running_metrics import SIGNALS, RunningMetrics
from orchestrator.core.system import RealPort, StepCaller, value_type


@dataclass
class RunOutcome:
    result: object  # structured array (in memory, or a memmap of the results file)
    complete: bool
    message: str = ""
    interrupted: bool = False  # stopped by Ctrl-C (SIGINT)
    metrics: dict = None  # metrics.py's, from every step (running_metrics.py); None if not asked


def _feeder(recorded, source_index, target):
    """fn() copying recorded[source_index] into target (ctypes arrays). Runs of consecutive
    sources are copied as numpy views (about 0.1 us a run), single values element by element
    (0.07 us); np.take with out= costs 1 us, an element-by-element loop over 8 values 0.5 us
    (benchmark machine)."""
    source_array, target_array = np.ctypeslib.as_array(recorded), np.ctypeslib.as_array(target)
    runs = []  # [target start, source start, length]
    for t, s in enumerate(source_index):
        if runs and runs[-1][1] + runs[-1][2] == s:
            runs[-1][2] += 1
        else:
            runs.append([t, s, 1])
    copies = []  # fn() per run
    for t, s, n in runs:
        if n == 1:
            copies.append(lambda t=t, s=s: target.__setitem__(t, recorded[s]))
        else:
            copies.append(partial(target_array[t:t + n].__setitem__, Ellipsis, source_array[s:s + n]))
    if len(copies) == 1:
        return copies[0]
    copies = tuple(copies)

    def feed():
        for copy in copies:
            copy()

    return feed


def calls_of_a_point(components: list, connections, algorithm: str, fed: set) -> list:
    """[("get" | "put", component name)]: the fmi2GetReal of a component's Real outputs and the
    fmi2SetReal of its inputs, in the order run_fixed_step makes them at each communication point
    (tests/data/fmi2_closed_loop_host.c replays them). fed: the components that have inputs.

    Gauss-Seidel reads a direct-feedthrough component's outputs again once its inputs are set.
    The read at the top of the step is needed only for outputs that something uses before the
    reread: an earlier component in the order (or the component itself) fed by them. Skipping
    the others saves, for the controller, a second evaluation of its law per step."""
    gauss_seidel = algorithm == "gauss-seidel"
    order = [(c.name, gauss_seidel and c.direct_feedthrough) for c in components]
    calls = []
    for position, (name, reread) in enumerate(order):
        earlier = {other.name for other in components[: position + 1]}
        consumers = {target.partition(".")[0] for source, target in connections if source.partition(".")[0] == name}
        if not reread or consumers & earlier:
            calls.append(("get", name))
    for name, reread in order:
        if name in fed:
            calls.append(("put", name))
        if reread:
            calls.append(("get", name))
    return calls


def run_fixed_step(components: list, connections, stop_time: float, step: float,
                   algorithm: str = "gauss-seidel", start_time: float = 0.0,
                   input_drivers=(), progress=None, output_every: int = 1, results_file=None,
                   metrics_settle_time=None, metrics_limits=None, interrupt=None) -> RunOutcome:
    """Step initialized components together; returns every Real output (and driven input) of
    every component at every output_every-th communication point and the last (recorder.py).

    components: ordered list of system.Component (instantiated and initialized).
    connections: list of ('comp.var', 'comp.var'), already checked.
    input_drivers: list of (component name, input name, function of t) set at each t_k.
    progress: None or a callable(k, n) called now and then.
    results_file: stream the kept rows to this file (the result is then a memmap of it).
    metrics_settle_time: if given (s), the outcome's metrics from every step (running_metrics.py);
    metrics_limits: their pressure limits, {'p_vapor_pa', 'p_relief_pa'} (metrics.pressure_limits).
    interrupt: an InterruptFlag (core/interrupt.py) of the caller's that the loop installs and
    leaves installed, so that a Ctrl-C after the last step is held for the caller (who restores
    it once what it does with the result is done) instead of raising where it lands; None: the
    loop's own flag, restored when the loop ends. A Ctrl-C that stops the loop is consumed
    (the outcome says interrupted), so the flag then holds only a later one.
    """
    by_name = {c.name: c for c in components}
    # One ctypes array holds a whole recorded row: the time, every component's Real outputs
    # (each output port reads into its slice), then the driven inputs. One numpy copy records a
    # step, and a component's inputs are fed from any sources by one function.
    out_names = {c.name: [v.name for v in c.outputs if value_type(v) == "Real"] for c in components}
    n_outputs = sum(map(len, out_names.values()))
    recorded = (ctypes.c_double * (1 + n_outputs + len(input_drivers)))()
    out_ports, column_of, offset = {}, {}, 1
    for c in components:
        names = out_names[c.name]
        view = (ctypes.c_double * len(names)).from_buffer(recorded, offset * ctypes.sizeof(ctypes.c_double))
        out_ports[c.name] = RealPort(c, names, view)
        column_of.update({f"{c.name}.{name}": offset + i for i, name in enumerate(names)})
        offset += len(names)
    # A component's inputs: the connected ones first (in connection order), then the driven ones.
    fed_names = {c.name: [] for c in components}
    sources = {c.name: [] for c in components}
    for source, target in connections:
        comp, _, var = target.partition(".")
        fed_names[comp].append(var)
        sources[comp].append(column_of[source])
    for comp, var, _ in input_drivers:
        fed_names[comp].append(var)
    in_ports = {name: RealPort(by_name[name], names) for name, names in fed_names.items() if names}
    feeders = {name: _feeder(recorded, sources[name], in_ports[name].buffer) for name in in_ports if sources[name]}
    # (input buffer, index in it, column of the recorded row, function of t)
    drivers = [(in_ports[comp].buffer, in_ports[comp].names.index(var), 1 + n_outputs + j, fn)
               for j, (comp, var, fn) in enumerate(input_drivers)]

    columns = [f"{c.name}.{name}" for c in components for name in out_names[c.name]]
    columns += [f"{comp}.{var}" for comp, var, _ in input_drivers]
    n = int(round((stop_time - start_time) / step))
    if n < 1 or abs(n * step - (stop_time - start_time)) > 1e-9 * max(1.0, stop_time):
        raise ValueError(f"stop time {stop_time!r} s is not a whole number of steps of {step!r} s")
    wanted = metrics_settle_time is not None and set(SIGNALS) <= {"time", *columns}
    full_rate = RunningMetrics(["time"] + columns, metrics_settle_time, n + 1, **(metrics_limits or {})) if wanted else None
    recorder = Recorder(columns, n, output_every, results_file, full_rate, step)
    # The calls of one communication point, in order: the bare FMI calls (returning their fmi2
    # status; function_of names them for an error) and the feeders (returning None).
    actions, function_of = [], {}
    for kind, name in calls_of_a_point(components, connections, algorithm, set(in_ports)):
        if kind == "get":
            actions.append(out_ports[name].get_call)
        else:
            if name in feeders:
                actions.append(feeders[name])
            actions.append(in_ports[name].put_call)
    for port in list(out_ports.values()) + list(in_ports.values()):
        function_of[port.get_call], function_of[port.put_call] = port.get_function, port.put_function
    stepper = StepCaller(components, step)
    record, row = recorder.record, np.ctypeslib.as_array(recorded)
    k = 0
    recorded_to = -1  # the last step recorded
    own_flag = interrupt is None
    interrupt = (interrupt or InterruptFlag()).install()  # Ctrl-C stops the run between two steps (core/interrupt.py)
    try:
        for k in range(n + 1):
            t = start_time + k * step
            recorded[0] = t
            for buffer, index, column, fn in drivers:
                buffer[index] = recorded[column] = fn(t)
            for action in actions:
                status = action()
                if status and status > 1:  # worse than fmi2Warning (None: a feeder)
                    raise FMICallException(function=function_of[action], status=status)
            record(k, row)
            recorded_to = k
            if k == n:
                break
            if interrupt.requested:
                interrupt.requested = False
                return _outcome(recorder, recorded_to, full_rate, False, f"interrupted at t = {t:.6g} s", True)
            stepper.step_all(t)
            if progress is not None and k % 50 == 0:
                progress(k, n)
    except (FMICallException, IntegrationFailed) as error:
        culprit = next((c for c in components if c.last_error), None)
        detail = f": {culprit.name} says {culprit.last_error}" if culprit else ""
        return _outcome(recorder, recorded_to, full_rate, False, f"run stopped at t = {start_time + k * step:.6g} s, {error}{detail}")
    finally:
        if own_flag:
            interrupt.restore()
        recorder.finish(recorded_to)  # idempotent; closes the results file whatever happened
    if progress is not None:
        progress(n, n)
    return _outcome(recorder, recorded_to, full_rate, True)


def _outcome(recorder, recorded_to, full_rate, complete, message="", interrupted=False) -> RunOutcome:
    recorder.finish(recorded_to)
    return RunOutcome(recorder.result(), complete, message, interrupted, full_rate.result() if full_rate else None)
