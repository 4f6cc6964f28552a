"""The interface every hydroarm controller shares (docs/controller-interface.md), pure Python.

A control-law module offers a class with PARAMETERS, OUTPUTS (extra analysis outputs), a
constructor (params: dict, Tc: float), compute(ref, meas) -> (i_mA, outputs) that changes
nothing, advance(ref, meas, i_applied_mA) that commits one sample, and `state`, a tuple of floats.
SampledController wraps such a law with what is common: the velocity source and the saturation.
"""
import math

from slave_support.specs import VariableSpec

DEG = math.pi / 180.0
OMEGA_SOURCES = ("measured", "difference")

INPUTS = (
    VariableSpec("theta_ref", "input", "rad", 0.0, "Reference arm angle", display_unit="deg"),
    VariableSpec("omega_ref", "input", "rad/s", 0.0, "Reference angular velocity"),
    VariableSpec("alpha_ref", "input", "rad/s2", 0.0, "Reference angular acceleration"),
    VariableSpec("jerk_ref", "input", "rad/s3", 0.0, "Reference angular jerk"),
    VariableSpec("theta", "input", "rad", 15.0 * DEG, "Measured arm angle", display_unit="deg"),
    VariableSpec("omega", "input", "rad/s", 0.0, "Measured angular velocity (unused when omega_source = difference)"),
    VariableSpec("p1", "input", "Pa", 200e5, "Measured head-side chamber pressure"),
    VariableSpec("p2", "input", "Pa", 300e5, "Measured rod-side chamber pressure"),
)
OUTPUT = VariableSpec("i_valve", "output", "mA", 0.0, "Valve current command, held over [t, t+Tc) after a sample at t")
COMMON_PARAMETERS = (
    VariableSpec("i_max", "parameter", "mA", 200.0, "Saturation of the valve current command (symmetric)", "positive"),
    VariableSpec("Tc", "parameter", "s", 0.005, "Sample period; doStep must be called with this step size", "positive"),
    VariableSpec("omega_source", "parameter", "", "measured", "Angular velocity used by the law: measured (input omega) or difference (backward difference of theta over Tc)", "choice", OMEGA_SOURCES),
)


class SampledController:
    """A law plus saturation and the velocity source; one sample per call of sample()."""

    def __init__(self, law, i_max: float, omega_source: str):
        self.law = law
        self.i_max = i_max
        self.use_difference = omega_source == "difference"
        self.theta_prev = None  # rad, angle at the previous sample (omega_source = difference)

    def _measurements(self, theta, omega, p1, p2):
        if self.use_difference:
            omega = 0.0 if self.theta_prev is None else (theta - self.theta_prev) / self.law.Tc
        return theta, omega, p1, p2

    def command(self, ref, theta, omega, p1, p2):
        """(saturated current mA, analysis outputs) for the inputs of this sample; no state change."""
        i, outputs = self.law.compute(ref, self._measurements(theta, omega, p1, p2))
        return max(-self.i_max, min(self.i_max, i)), outputs

    def advance(self, ref, theta, omega, p1, p2):
        """Commit the sample taken with these inputs (the current applied is the saturated command;
        the laws remember their last evaluation, so command() then advance() computes it once)."""
        meas = self._measurements(theta, omega, p1, p2)
        i, _ = self.law.compute(ref, meas)
        self.law.advance(ref, meas, max(-self.i_max, min(self.i_max, i)))
        self.theta_prev = theta

    @property
    def state(self):
        return tuple(self.law.state) + ((math.nan,) if self.theta_prev is None else (self.theta_prev,))

    @state.setter
    def state(self, values):
        values = tuple(values)
        self.law.state = values[:-1]
        self.theta_prev = None if math.isnan(values[-1]) else values[-1]
