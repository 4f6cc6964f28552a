"""The master's stepping loop (orchestrator.core.algorithm) on plain-Python stand-ins for FMUs.

The stand-ins offer exactly what the loop touches of an fmpy slave (its C functions fmi2GetReal,
fmi2SetReal, fmi2DoStep by name) and of a Component (outputs, direct feedthrough, variables),
so the timing of Gauss-Seidel and Jacobi, the input drivers, the progress calls and the
failure path are checked by hand in milliseconds, without building FMUs. The same timing is
checked through real FMUs in test_run_core.py.
"""
from dataclasses import dataclass, field

import numpy as np
import pytest

from orchestrator.core.algorithm import run_fixed_step


@dataclass
class Variable:
    name: str
    valueReference: int
    causality: str
    type: str = "Real"


class FakeSlave:
    """Holds Real values by value reference; `on_step(t, h)` is the model."""

    def __init__(self, values, on_step, fail_at=None):
        self.values = values
        self.on_step = on_step
        self.fail_at = fail_at
        self.component = 0x1  # an fmi2Component handle: the master wraps it in ctypes.c_void_p
        self.steps = []
        self.reads = 0
        self.no_rollback_flags = set()
        self._functions = {"fmi2GetReal": self._get, "fmi2SetReal": self._set, "fmi2DoStep": self._do_step}

    @property
    def dll(self):
        """What the master takes of an fmpy slave's library: its C functions by name, called
        with ctypes objects of the C types (system.unconverted_function)."""
        return {name: _CFunction(self, name) for name in self._functions}

    def _get(self, _handle, vrs, n, buffer):
        self.reads += 1
        for j in range(n):
            buffer[j] = self.values[vrs[j]]
        return 0

    def _set(self, _handle, vrs, n, buffer):
        for j in range(n):
            self.values[vrs[j]] = buffer[j]
        return 0

    def _do_step(self, _handle, t, h, no_set_state_prior):
        self.steps.append((t, h))
        self.no_rollback_flags.add(no_set_state_prior)
        if self.fail_at is not None and t >= self.fail_at - 1e-12:
            return 3  # fmi2Error
        self.on_step(t, h)
        return 0


class _CFunction:
    """A stand-in C function: unwraps the ctypes scalars the master passes (size_t, double)."""

    def __init__(self, slave, name):
        self.slave, self.name, self.restype = slave, name, None

    def __call__(self, *args):
        plain = [getattr(a, "value", a) if not hasattr(a, "__len__") else a for a in args]
        return self.slave._functions[self.name](*plain)


@dataclass
class FakeComponent:
    name: str
    variables: dict
    slave: FakeSlave
    direct_feedthrough: bool = False
    last_error: str = ""
    outputs: list = field(default_factory=list)
    fmi_version: str = "2.0"  # the stand-in library exports fmi2GetReal, fmi2SetReal, fmi2DoStep
    integrator: object = None  # co-simulation: the master calls fmi2DoStep

    def variable(self, name):
        return self.variables[name]


def component(name, inputs, outputs, start, on_step, feedthrough=False, fail_at=None):
    variables = {}
    for vr, (var, causality) in enumerate([(v, "input") for v in inputs] + [(v, "output") for v in outputs]):
        variables[var] = Variable(var, vr, causality)
    values = {variables[var].valueReference: start.get(var, 0.0) for var in variables}
    slave = FakeSlave(values, None, fail_at)
    comp = FakeComponent(name, variables, slave, feedthrough, outputs=[variables[v] for v in outputs])
    slave.on_step = lambda t, h: on_step(comp, t, h)
    return comp


def value(comp, var):
    return comp.slave.values[comp.variables[var].valueReference]


def set_value(comp, var, x):
    comp.slave.values[comp.variables[var].valueReference] = x


def clock(name="clock", fail_at=None, output="y"):
    """y = the time of the last communication point."""
    return component(name, [], [output], {output: 0.0}, lambda c, t, h: set_value(c, output, t + h), fail_at=fail_at)


def echo(name="echo"):
    """y = u at the same instant (direct feedthrough): copies on every write."""
    comp = component(name, ["u"], ["y"], {}, lambda c, t, h: None, feedthrough=True)
    slave = comp.slave
    plain_set = slave._set

    def set_and_echo(handle, vrs, n, buffer):
        plain_set(handle, vrs, n, buffer)
        set_value(comp, "y", value(comp, "u"))
        return 0

    slave._functions["fmi2SetReal"] = set_and_echo
    return comp


def sink(name="sink"):
    """held = the u it had when it last stepped (what a plant integrates over a step)."""
    return component(name, ["u"], ["held"], {"held": -1.0}, lambda c, t, h: set_value(c, "held", value(c, "u")))


CHAIN = [("clock.y", "echo.u"), ("echo.y", "sink.u")]


def test_gauss_seidel_timing():
    """The sink holds over [t_k, t_k+1) the clock's t_k: the echo passes it on at once."""
    r = run_fixed_step([clock(), echo(), sink()], CHAIN, 0.05, 0.01, "gauss-seidel").result
    t = r["time"]
    assert np.allclose(t, np.arange(6) * 0.01, rtol=0, atol=1e-15)
    assert np.array_equal(r["clock.y"], t)
    assert np.array_equal(r["echo.y"], t)
    assert r["sink.held"][0] == -1.0
    assert np.array_equal(r["sink.held"][1:], t[:-1])


def test_jacobi_timing():
    """A value crosses one connection per step: the echo lags one step, the sink two."""
    r = run_fixed_step([clock(), echo(), sink()], CHAIN, 0.05, 0.01, "jacobi").result
    t = r["time"]
    assert r["echo.y"][0] == 0.0 and np.array_equal(r["echo.y"][1:], t[:-1])
    assert r["sink.held"][:2].tolist() == [-1.0, 0.0]
    assert np.array_equal(r["sink.held"][2:], t[:-2])


def test_order_matters_for_gauss_seidel_only():
    """Listed sink first, the sink reads the echo before the echo has this step's value."""
    comps = [sink(), clock(), echo()]
    r = run_fixed_step(comps, CHAIN, 0.03, 0.01, "gauss-seidel").result
    assert r["sink.held"].tolist() == pytest.approx([-1.0, 0.0, 0.0, 0.01])


def test_every_component_steps_once_per_period_from_the_start_time():
    comps = [clock(), echo(), sink()]
    run_fixed_step(comps, CHAIN, 1.05, 0.25, start_time=0.05)
    for comp in comps:
        assert [t for t, _ in comp.slave.steps] == pytest.approx([0.05 + 0.25 * k for k in range(4)], abs=1e-15)
        assert [h for _, h in comp.slave.steps] == [0.25] * 4


def test_start_time_offsets_the_time_column():
    r = run_fixed_step([clock(), echo(), sink()], CHAIN, 2.5, 0.5, start_time=1.0).result
    assert r["time"].tolist() == [1.0, 1.5, 2.0, 2.5]
    assert r["clock.y"][1:].tolist() == [1.5, 2.0, 2.5]


def test_input_drivers_are_set_and_recorded_at_each_point():
    comps = [sink()]
    r = run_fixed_step(comps, [], 0.4, 0.1, input_drivers=[("sink", "u", lambda t: 10.0 * t)]).result
    assert r["sink.u"] == pytest.approx([0.0, 1.0, 2.0, 3.0, 4.0])
    assert r["sink.held"] == pytest.approx([-1.0, 0.0, 1.0, 2.0, 3.0])


def test_progress_is_reported_every_50_steps_and_at_the_end():
    calls = []
    run_fixed_step([clock()], [], 1.2, 0.01, progress=lambda k, n: calls.append((k, n)))
    assert calls == [(0, 120), (50, 120), (100, 120), (120, 120)]


def test_stop_time_must_be_a_whole_number_of_steps():
    with pytest.raises(ValueError, match="not a whole number of steps"):
        run_fixed_step([clock()], [], 0.055, 0.01)
    with pytest.raises(ValueError, match="not a whole number of steps"):
        run_fixed_step([clock()], [], 0.0, 0.01)
    # Within rounding it is whole: 0.3 / 0.1 = 2.9999999999999996.
    assert len(run_fixed_step([clock()], [], 0.3, 0.1).result) == 4


def test_a_failing_step_ends_the_run_with_the_rows_so_far():
    failing = clock(fail_at=0.03)
    failing.last_error = "y went wrong"
    outcome = run_fixed_step([failing, echo(), sink()], CHAIN, 0.1, 0.01)
    assert outcome.complete is False
    assert outcome.result["time"][-1] == pytest.approx(0.03)
    assert len(outcome.result) == 4
    assert "run stopped at t = 0.03 s" in outcome.message
    assert "clock says y went wrong" in outcome.message


def test_complete_run_has_no_message():
    outcome = run_fixed_step([clock()], [], 0.02, 0.01)
    assert outcome.complete and outcome.message == ""


def test_outputs_read_before_a_feedthrough_reread_only_when_used_earlier():
    """The controller-like echo listed before its source: Gauss-Seidel must then read its
    outputs at the top of the step too, else the sink sees a stale value."""
    comps = [echo(), sink(), clock()]
    connections = [("clock.y", "echo.u"), ("echo.y", "sink.u")]
    r = run_fixed_step(comps, connections, 0.03, 0.01, "gauss-seidel").result
    # echo reads clock.y from the top-of-step read: the clock's t_k.
    assert r["echo.y"].tolist() == pytest.approx([0.0, 0.01, 0.02, 0.03])
    assert r["sink.held"].tolist() == pytest.approx([-1.0, 0.0, 0.01, 0.02])


def test_a_failing_step_without_a_logged_reason():
    outcome = run_fixed_step([clock(fail_at=0.02)], [], 0.1, 0.01)
    assert outcome.complete is False
    assert outcome.message.startswith("run stopped at t = 0.02 s, ")
    assert outcome.message == "run stopped at t = 0.02 s, fmi2DoStep failed with status 3 (error)."


def test_gauss_seidel_is_the_default():
    r = run_fixed_step([clock(), echo(), sink()], CHAIN, 0.03, 0.01).result
    assert np.array_equal(r["sink.held"][1:], r["time"][:-1])


def test_each_output_is_read_once_per_step():
    """The feedthrough component's outputs are read after its inputs are set (Gauss-Seidel);
    an extra read before that is needed only when something earlier in the order uses them,
    which is not the case here: one read per component per communication point."""
    comps = [clock(), echo(), sink()]
    run_fixed_step(comps, CHAIN, 0.05, 0.01)
    assert [c.slave.reads for c in comps] == [6, 6, 6]
    comps = [echo(), sink(), clock()]  # the echo's consumer (the sink) comes after it: one read
    run_fixed_step(comps, CHAIN, 0.05, 0.01)
    assert [c.slave.reads for c in comps] == [6, 6, 6]
    comps = [sink(), echo(), clock()]  # the echo feeds the sink listed before it: two reads
    run_fixed_step(comps, CHAIN, 0.05, 0.01)
    assert [c.slave.reads for c in comps] == [6, 12, 6]


def test_steps_tell_the_fmus_no_rollback_will_come():
    """fmi2DoStep's noSetFMUStatePriorCurrentPoint is fmi2True: this master never goes back."""
    comps = [clock(), echo(), sink()]
    run_fixed_step(comps, CHAIN, 0.03, 0.01)
    assert all(c.slave.no_rollback_flags == {1} for c in comps)


def test_variable_names_with_dots():
    """FMI structured names ("pos.x") split at the first dot only: component, then variable."""
    source = clock(output="pos.x")
    r = run_fixed_step([source, sink()], [("clock.pos.x", "sink.u")], 0.03, 0.01).result
    assert r["clock.pos.x"].tolist() == pytest.approx([0.0, 0.01, 0.02, 0.03])
    assert r["sink.held"].tolist() == pytest.approx([-1.0, 0.0, 0.01, 0.02])


def test_whole_step_check_tolerance_scales_with_the_stop_time():
    """One step is a valid run; the stop time may be off a whole number of steps by rounding,
    1e-9 of it (but at least 1e-9 s), no more."""
    assert len(run_fixed_step([clock()], [], 0.01, 0.01).result) == 2
    with pytest.raises(ValueError):
        run_fixed_step([clock()], [], 1.0 + 1.5e-9, 0.5)
    assert len(run_fixed_step([clock()], [], 10.0 + 5e-9, 0.5).result) == 21


def test_a_second_output_and_dotted_input_names_are_wired_by_name():
    """A source with two outputs feeds its second one; the sink's input has a structured name."""
    two = component("two", [], ["a", "b"], {"a": 0.0, "b": 0.0},
                    lambda c, t, h: (set_value(c, "a", -1.0), set_value(c, "b", t + h)))
    target = component("sink", ["in.u"], ["held"], {"held": -1.0}, lambda c, t, h: set_value(c, "held", value(c, "in.u")))
    r = run_fixed_step([two, target], [("two.b", "sink.in.u")], 0.03, 0.01).result
    assert r["sink.held"].tolist() == pytest.approx([-1.0, 0.0, 0.01, 0.02])


def test_early_read_with_dotted_names():
    """As in test_each_output_is_read_once_per_step's last case (the feedthrough component feeds
    one listed before it), with structured names: the top-of-step read must still happen."""
    relay = echo("relay")
    relay.variables = {"in.u": Variable("in.u", 0, "input"), "out.y": Variable("out.y", 1, "output")}
    relay.outputs = [relay.variables["out.y"]]
    plain_set = FakeSlave._set.__get__(relay.slave)

    def set_and_echo(handle, vrs, n, buffer):
        plain_set(handle, vrs, n, buffer)
        relay.slave.values[1] = relay.slave.values[0]
        return 0

    relay.slave._functions["fmi2SetReal"] = set_and_echo
    target = component("sink", ["in.u"], ["held"], {"held": -1.0}, lambda c, t, h: set_value(c, "held", value(c, "in.u")))
    source = clock(output="t.now")
    connections = [("clock.t.now", "relay.in.u"), ("relay.out.y", "sink.in.u")]
    r = run_fixed_step([target, relay, source], connections, 0.03, 0.01).result
    assert r["sink.held"].tolist() == pytest.approx([-1.0, 0.0, 0.0, 0.01])
    assert relay.slave.reads == 8


def test_driven_runs_record_the_time():
    r = run_fixed_step([sink()], [], 0.4, 0.1, start_time=0.2, input_drivers=[("sink", "u", lambda t: t)]).result
    assert r["time"] == pytest.approx([0.2, 0.3, 0.4])


def test_ctrl_c_stops_between_two_steps():
    """SIGINT during a run (sent here from the progress callback at k = 50) stops it after the
    next communication point is recorded; the previous SIGINT handler is back afterwards."""
    import os
    import signal

    before = signal.getsignal(signal.SIGINT)

    def progress(k, n):
        if k == 50:
            os.kill(os.getpid(), signal.SIGINT)

    outcome = run_fixed_step([clock()], [], 1.0, 0.01, progress=progress)
    assert (outcome.complete, outcome.interrupted) == (False, True)
    assert outcome.message == "interrupted at t = 0.51 s"
    assert len(outcome.result) == 52 and outcome.result["time"][-1] == pytest.approx(0.51)
    assert signal.getsignal(signal.SIGINT) is before
    assert run_fixed_step([clock()], [], 0.02, 0.01).interrupted is False
