"""The interface every hydroarm controller shares (docs/controller-interface.md), pure Python.

A control-law module offers a class with PARAMETERS, OUTPUTS (extra analysis outputs), a
constructor (params: dict, Tc: float), compute(ref, meas) -> (i_mA, outputs) that changes
nothing, advance(ref, meas, i_applied_mA, i_requested_mA) -> predicted meas that commits one
sample and returns the law's own prediction of the measurements one period Tc later, and
`state`, a tuple of floats. SampledController wraps such a law with what is common: the timing,
the velocity source and the saturation.

Timing (docs/controller.md, section 1), with samples u_k = (ref, meas) at t_k = k Tc:
- predictive (default): the current applied over [t_k+1, t_k+2) is computed in the step
  t_k -> t_k+1 from u_k: the law commits u_k, predicts the measurements at t_k+1 with its own model
  (it knows the current applied over [t_k, t_k+1)), extrapolates the reference, and evaluates
  itself there. The command never depends on an input of the same instant, so every master
  (Gauss-Seidel, Jacobi, libcosim, Ecos, a container) computes the same thing. The first period
  [t_0, t_1) gets 0 mA.
- same_instant: the current computed from u_k is applied over [t_k, t_k+1): the paper's idealised
  zero-order hold with no computation time. It needs a master that sets the inputs of t_k before
  reading the output (Gauss-Seidel); a Jacobi master delays it by one period.
"""
import math

from slave_support.reference_signals import REFERENCE_INPUTS
from slave_support.specs import VariableSpec

DEG = math.pi / 180.0
OMEGA_SOURCES = ("measured", "difference")
TIMINGS = ("predictive", "same_instant")

INPUTS = REFERENCE_INPUTS + (
    VariableSpec("theta", "input", "rad", 15.0 * DEG, "Measured arm angle", display_unit="deg"),
    VariableSpec("omega", "input", "rad/s", 0.0, "Measured angular velocity (unused when omega_source = difference)"),
    VariableSpec("p1", "input", "Pa", 200e5, "Measured head-side chamber pressure"),
    VariableSpec("p2", "input", "Pa", 300e5, "Measured rod-side chamber pressure"),
)
OUTPUT = VariableSpec("i_valve", "output", "mA", 0.0, "Valve current command, held over one period Tc (timing says which)")
COMMON_PARAMETERS = (
    VariableSpec("i_max", "parameter", "mA", 200.0, "Saturation of the valve current command (symmetric)", "positive"),
    VariableSpec("Tc", "parameter", "s", 0.005, "Sample period; doStep must be called with this step size", "positive"),
    VariableSpec("omega_source", "parameter", "", "measured", "Angular velocity used by the law: measured (input omega) or difference (backward difference of theta over Tc)", "choice", OMEGA_SOURCES),
    VariableSpec("timing", "parameter", "", "predictive", "predictive: the current for [t_k+1, t_k+2) is computed in doStep(t_k) from the samples of t_k and the law's one-period prediction (same result in every master); same_instant: the current from the samples of t_k is applied over [t_k, t_k+1) (the paper's idealised ZOH; needs a Gauss-Seidel master)", "choice", TIMINGS),
)


def extrapolate_reference(ref, Tc):
    """The reference one period Tc (s) ahead, by its Taylor series from (theta, omega, alpha, jerk).

    Exact for polynomials up to the cubic; for the paper's 0.25 Hz sine the error is below 1e-10 rad.
    A jump of the reference (a step) is seen at the first sample after it.
    """
    theta, omega, alpha, jerk = ref
    return (theta + Tc * (omega + Tc * (0.5 * alpha + Tc * jerk / 6.0)),
            omega + Tc * (alpha + 0.5 * Tc * jerk),
            alpha + Tc * jerk,
            jerk)


class SampledController:
    """A law plus the timing, the saturation and the velocity source.

    The caller's loop is the same for both timings: at t_k, i = command(inputs of t_k)[0] is the
    current to apply over [t_k, t_k+1); then advance(inputs of t_k) commits the sample.
    """

    def __init__(self, law, i_max: float, omega_source: str, timing: str = "predictive"):
        # A law may fix its timing (the SMC's preset = paper: the paper's same-instant ZOH).
        timing = getattr(law, "required_timing", None) or timing
        if timing not in TIMINGS:
            raise ValueError(f"timing = {timing!r}: must be one of {', '.join(TIMINGS)}")
        self.law = law
        self.i_max = i_max
        self.use_difference = omega_source == "difference"
        self.predictive = timing == "predictive"
        self.theta_prev = None  # rad, angle at the previous sample (omega_source = difference)
        self._output_names = tuple(spec.name for spec in law.OUTPUTS)
        # predictive: the command held over the coming period (saturated mA, requested mA, outputs).
        self.held = (0.0, 0.0, dict.fromkeys(self._output_names, 0.0))

    def _measurements(self, theta, omega, p1, p2):
        if self.use_difference:
            omega = 0.0 if self.theta_prev is None else (theta - self.theta_prev) / self.law.Tc
        return theta, omega, p1, p2

    def _saturate(self, i):
        if not math.isfinite(i):  # the clamp would make NaN +i_max and inf +-i_max: a full valve, silently
            raise ValueError(f"{OUTPUT.name} = {i!r} mA from the law's compute(ref, meas): the valve current must be finite")
        return max(-self.i_max, min(self.i_max, i))

    def command(self, ref, theta, omega, p1, p2):
        """(saturated current mA, analysis outputs) to apply over [t_k, t_k+1); no state change.
        With the predictive timing the inputs are not used: the command was computed at t_k-1."""
        if self.predictive:
            return self.held[0], self.held[2]
        i, outputs = self.law.compute(ref, self._measurements(theta, omega, p1, p2))
        return self._saturate(i), outputs

    def advance(self, ref, theta, omega, p1, p2):
        """Commit the sample taken with these inputs (the laws remember their last evaluation, so
        command() then advance() computes it once); with the predictive timing, also compute the
        command for the next period."""
        meas = self._measurements(theta, omega, p1, p2)
        if self.predictive:
            i_applied, i_requested, _ = self.held
        else:
            i_requested, _ = self.law.compute(ref, meas)
            i_applied = self._saturate(i_requested)
        predicted = self.law.advance(ref, meas, i_applied, i_requested)
        self.theta_prev = theta
        if self.predictive:
            i_next, outputs = self.law.compute(extrapolate_reference(ref, self.law.Tc), predicted)
            self.held = (self._saturate(i_next), i_next, outputs)

    @property
    def state(self):
        held_i, held_requested, held_outputs = self.held
        return (tuple(self.law.state) + (held_i, held_requested) + tuple(held_outputs[n] for n in self._output_names)
                + ((math.nan,) if self.theta_prev is None else (self.theta_prev,)))

    @state.setter
    def state(self, values):
        values = tuple(values)
        n_out = len(self._output_names)
        n_law = len(values) - 3 - n_out
        self.law.state = values[:n_law]
        self.held = (values[n_law], values[n_law + 1], dict(zip(self._output_names, values[n_law + 2:n_law + 2 + n_out])))
        self.theta_prev = None if math.isnan(values[-1]) else values[-1]
