"""Tiny FMUs for checking the master's timing by hand (built in tests/orchestrator/test_run_core.py).

Each class lives in its own generated module (pythonfmu needs one slave class per script); this
file holds their sources so that the three stay side by side.
"""

CLOCK = '''
from slave_support.adapter import SpecSlave
from slave_support.specs import VariableSpec


class TimingClock(SpecSlave):
    """Output y = current time (no inputs)."""
    VARIABLES = (VariableSpec("y", "output", "s", 0.0, "time of the last communication point"),)

    def start(self):
        pass

    def step(self, t, h):
        self.values["y"] = t + h
        return True
'''

FEEDTHROUGH = '''
from slave_support.adapter import SpecSlave
from slave_support.specs import VariableSpec


class TimingEcho(SpecSlave):
    """Output y = input u at the same instant (direct feedthrough)."""
    DIRECT_FEEDTHROUGH = True
    VARIABLES = (VariableSpec("u", "input", "s", 0.0, "value in"), VariableSpec("y", "output", "s", 0.0, "value out, = u"))

    def getter_for(self, spec):
        if spec.name == "y":
            return lambda: self.values["u"]
        return super().getter_for(spec)

    def start(self):
        pass

    def step(self, t, h):
        return True
'''

SINK = '''
from slave_support.adapter import SpecSlave
from slave_support.specs import VariableSpec


class TimingSink(SpecSlave):
    """Output held = the input u it had when it stepped last (what a plant integrates over a step)."""
    VARIABLES = (VariableSpec("u", "input", "s", 0.0, "value in"), VariableSpec("held", "output", "s", -1.0, "u during the last step"))

    def start(self):
        pass

    def step(self, t, h):
        self.values["held"] = self.values["u"]
        return True
'''

SOURCES = {"TimingClock": ("timing_clock_slave", CLOCK), "TimingEcho": ("timing_echo_slave", FEEDTHROUGH),
           "TimingSink": ("timing_sink_slave", SINK)}
