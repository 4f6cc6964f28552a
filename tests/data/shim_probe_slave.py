"""Tiny pythonfmu slave used to test the native FMI shim (fmu_build/native_shim.py).

y integrates k*u (u starts at u_start, k at 1.0).  Validation failures are reported the hydroarm way: log with
Fmi2Status.error and return False from do_step / return normally from setters
and exit_initialization_mode (never raise).  Standard library + pythonfmu only.
"""
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status


class ShimProbe(Fmi2Slave):
    author = "hydroarm"
    description = "Probe FMU for the native FMI shim tests"

    def __init__(self, u_start: float = 1.0, **kwargs):
        super().__init__(**kwargs)
        self.u = float(u_start)
        self.y = 0.0
        self._k = 1.0
        self.register_variable(Real("u", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        self.register_variable(Real("y", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous))
        self.register_variable(
            Real(
                "k",
                causality=Fmi2Causality.parameter,
                variability=Fmi2Variability.tunable,
                getter=lambda: self._k,
                setter=self._set_k,
            )
        )

    def _set_k(self, value):
        if math.isnan(value):
            # '%s' and '%d' on purpose: the shim must not treat messages as printf formats
            self.log("k=NaN rejected (keeping %s=%d style text literal), k stays " + repr(self._k), Fmi2Status.error)
            return
        self._k = float(value)

    def exit_initialization_mode(self):
        if self._k < 0.0:
            self.log(f"invalid parameter k={self._k} (must be >= 0)", Fmi2Status.error)

    def do_step(self, current_time, step_size):
        if math.isnan(self.u) or self.u > 1e6:
            self.log(f"invalid input u={self.u!r} at t={current_time} (100% rejected)", Fmi2Status.error)
            return False
        self.y += self._k * self.u * step_size
        return True
