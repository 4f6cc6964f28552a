"""A SpecSlave (slave_support/adapter.py) for the native layer's protocol paths in
tests/test_native_shim.py: y integrates u; doStep warns when u > 10, fails without a message
when u < -10 (step returns False), raises ZeroDivisionError when u == -5."""
from pythonfmu.enums import Fmi2Status

from slave_support.adapter import SpecSlave
from slave_support.specs import VariableSpec


class SpecProbe(SpecSlave):
    VARIABLES = (
        VariableSpec("u", "input", "", 0.0, "Input"),
        VariableSpec("y", "output", "", 0.0, "Integral of u"),
        VariableSpec("k", "parameter", "", 1.0, "Gain", "positive"),
    )

    def start(self):
        pass

    def step(self, current_time, step_size):
        u = self.values["u"]
        if u == -5.0:
            return 1 / 0
        if u < -10.0:
            return False
        if u > 10.0:
            self.log(f"u = {u!r} is large", Fmi2Status.warning)
        self.values["y"] += self.values["k"] * u * step_size
        return True
