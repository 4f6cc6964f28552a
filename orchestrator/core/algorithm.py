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
from dataclasses import dataclass

import numpy as np
from fmpy.fmi1 import FMICallException

from orchestrator.core.interrupt import InterruptFlag
from orchestrator.core.recorder import Recorder
from orchestrator.core.system import RealPort, checked_call


@dataclass
class RunOutcome:
    result: object  # structured array
    complete: bool
    message: str = ""
    interrupted: bool = False  # stopped by Ctrl-C (SIGINT)


class _Link:
    """Copies a group of source outputs into a group of target inputs (one component pair)."""

    def __init__(self, source_port, source_index, target_port, target_index):
        # Index arrays (not lists): numpy copies through them in one call, as fast as one scalar.
        self.source_port, self.source_index = source_port, np.asarray(source_index, dtype=np.intp)
        self.target_port, self.target_index = target_port, np.asarray(target_index, dtype=np.intp)

    def copy(self):
        self.target_port.array[self.target_index] = self.source_port.array[self.source_index]


def run_fixed_step(components: list, connections, stop_time: float, step: float,
                   algorithm: str = "gauss-seidel", start_time: float = 0.0,
                   input_drivers=(), progress=None) -> RunOutcome:
    """Step initialized components together; returns every Real output (and driven input) of
    every component at every communication point.

    components: ordered list of system.Component (instantiated and initialized).
    connections: list of ('comp.var', 'comp.var'), already checked.
    input_drivers: list of (component name, input name, function of t) set at each t_k.
    progress: None or a callable(k, n) called now and then.
    """
    by_name = {c.name: c for c in components}
    out_ports = {c.name: RealPort(c, [v.name for v in c.outputs if v.type == "Real"]) for c in components}
    fed_names = {c.name: [] for c in components}
    for _, target in connections:
        comp, _, var = target.partition(".")
        fed_names[comp].append(var)
    for comp, var, _ in input_drivers:
        fed_names[comp].append(var)
    in_ports = {name: RealPort(by_name[name], names) for name, names in fed_names.items() if names}
    pairs = {}  # (source component, target component) -> ([source indices], [target indices])
    for source, target in connections:
        s_comp, _, s_var = source.partition(".")
        t_comp, _, t_var = target.partition(".")
        s_index, t_index = pairs.setdefault((s_comp, t_comp), ([], []))
        s_index.append(out_ports[s_comp].names.index(s_var))
        t_index.append(in_ports[t_comp].names.index(t_var))
    links = {name: [] for name in by_name}
    for (s_comp, t_comp), (s_index, t_index) in pairs.items():
        links[t_comp].append(_Link(out_ports[s_comp], s_index, in_ports[t_comp], t_index))
    drivers = [(in_ports[comp], in_ports[comp].names.index(var), fn) for comp, var, fn in input_drivers]

    columns = []
    for c in components:
        columns += [f"{c.name}.{n}" for n in out_ports[c.name].names]
    columns += [f"{comp}.{var}" for comp, var, _ in input_drivers]
    n = int(round((stop_time - start_time) / step))
    if n < 1 or abs(n * step - (stop_time - start_time)) > 1e-9 * max(1.0, stop_time):
        raise ValueError(f"stop time {stop_time!r} s is not a whole number of steps of {step!r} s")
    recorder = Recorder(columns, n + 1)
    gauss_seidel = algorithm == "gauss-seidel"
    # Gauss-Seidel reads a direct-feedthrough component's outputs again once its inputs are set.
    order = [(c, out_ports[c.name], in_ports.get(c.name), links[c.name], gauss_seidel and c.direct_feedthrough)
             for c in components]
    # The read at the top of the step is needed only for outputs that something uses before the
    # reread: an earlier component in the order (or the component itself) fed by them. Skipping
    # the others saves, for the controller, a second evaluation of its law per step.
    early_reads = []
    for position, (c, out_port, _, _, reread) in enumerate(order):
        earlier = {other.name for other in components[: position + 1]}
        consumers = {target.partition(".")[0] for source, target in connections if source.partition(".")[0] == c.name}
        if not reread or consumers & earlier:
            early_reads.append(out_port)
    do_steps = [checked_call(c.slave, "fmi2DoStep") for c in components]
    recorded = [out_ports[c.name].array for c in components]
    k = 0
    interrupt = InterruptFlag().install()  # Ctrl-C stops the run between two steps (core/interrupt.py)
    try:
        for k in range(n + 1):
            t = start_time + k * step
            for port, index, fn in drivers:
                port.array[index] = fn(t)
            for out_port in early_reads:
                out_port.read()
            for _, out_port, in_port, comp_links, reread in order:
                if in_port is not None:
                    for link in comp_links:
                        link.copy()
                    in_port.write()
                if reread:
                    out_port.read()
            recorder.record(k, t, *recorded, [port.array[index] for port, index, _ in drivers])
            if k == n:
                break
            if interrupt.requested:
                return RunOutcome(recorder.result(), False, f"interrupted at t = {t:.6g} s", interrupted=True)
            for do_step in do_steps:
                do_step(t, step, 1)
            if progress is not None and k % 50 == 0:
                progress(k, n)
    except FMICallException as error:
        culprit = next((c for c in components if c.last_error), None)
        detail = f": {culprit.name} says {culprit.last_error}" if culprit else ""
        return RunOutcome(recorder.result(), False, f"run stopped at t = {start_time + k * step:.6g} s, {error}{detail}")
    finally:
        interrupt.restore()
    if progress is not None:
        progress(n, n)
    return RunOutcome(recorder.result(), True)
