"""A pythonfmu slave that takes every path of the native FMI layer (tests/test_native_shim.py).

It uses pythonfmu's plain methods (no fmi2_* protocol), so the layer's compatibility rules
apply: a message logged with fmi2Error makes the call fmi2Error, do_step returning False without
one is fmi2Discard, an exception is fmi2Error with its text.

doStep by `mode`: 0 logs one message per status category (ok, warning, error is not logged)
and steps; 1 raises; 2 returns False without a message; 3 logs an error and returns False.
The constructor raises while the environment has LAYER_PROBE_REFUSE set (a failing fmi2Reset).
"""
import os

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status


class LayerProbe(Fmi2Slave):
    author = "hydroarm"
    description = "Probe FMU for the native FMI layer's status and logging paths"

    def __init__(self, **kwargs):
        if os.environ.get("LAYER_PROBE_REFUSE"):
            raise RuntimeError("LayerProbe refuses to be constructed (LAYER_PROBE_REFUSE is set)")
        super().__init__(**kwargs)
        self.x = 0.0
        self.mode = 0
        self.register_variable(Real("x", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous))
        self.register_variable(Integer("mode", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))

    def do_step(self, current_time, step_size):
        if self.mode == 1:
            raise ZeroDivisionError(f"probe failure at t={current_time}")
        if self.mode == 2:
            return False
        if self.mode == 3:
            self.log(f"probe error at t={current_time}", Fmi2Status.error)
            return False
        self.log(f"probe info at t={current_time}")  # status ok: category logAll
        self.log(f"probe warning at t={current_time}", Fmi2Status.warning)  # logStatusWarning
        self.x += step_size
        return True
