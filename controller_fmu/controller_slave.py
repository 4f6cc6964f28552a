"""The FMI adapter shared by every controller FMU (interface: docs/controller-interface.md).

Timing (parameter `timing`, controller_interface.py):
- predictive (default): doStep(t_k, Tc) commits the inputs set at t_k and computes the current
  held over [t_k+1, t_k+2); getting i_valve returns the held current whatever the inputs set
  since, so every master computes the same thing. It is 0 over [t_0, t_1).
- same_instant: getting i_valve after the inputs of t_k are set returns the law's current for
  those inputs (computed after every fmi2SetReal of inputs), meant to be held over [t_k, t_k+1);
  doStep commits that sample.
After initialization the parameter `timing` reads the timing in force (a law may fix it), and
the parameters a law resolves itself (its parameters_in_force: a gain left at 0 to its rule's
value, a preset's structure) read the values the law runs with, so that what a master reads
back is what runs. A reset makes a new slave (the native layer), with the start values again.
The outputs are written into self.values whenever they change (start, doStep, a state restore,
and with same_instant an input change), so fmi2GetReal is the layer's plain read of self.values
(slave_support/adapter.py fmi2_real_reader): no Python call per read.
The modelDescription declares i_valve (and the analysis outputs) dependent on every input: it
cannot depend on a parameter, and it must hold for same_instant. For predictive the dependency is
declared but not used: setting an input does not change an output. doStep must be called with h = Tc.
"""
from controller_fmu.controller_interface import COMMON_PARAMETERS, INPUTS, OUTPUT, SampledController
from slave_support.adapter import SpecSlave
from slave_support.specs import validate_values
from pythonfmu.enums import Fmi2Status

_INPUT_NAMES = tuple(spec.name for spec in INPUTS)


class ControllerSlave(SpecSlave):
    """Subclasses set LAW, a control-law class of the controller_interface shape."""

    LAW = None
    DIRECT_FEEDTHROUGH = True  # true for timing = same_instant; over-declared for predictive (see above)
    DISCRETE_OUTPUTS = True

    @classmethod
    def variables_for(cls, law):
        return INPUTS + (OUTPUT,) + law.OUTPUTS + COMMON_PARAMETERS + law.PARAMETERS

    def __init__(self, **kwargs):
        self.controller = None
        super().__init__(**kwargs)
        self._law_parameter_names = tuple(spec.name for spec in self.LAW.PARAMETERS)

    def inputs_changed(self):
        # Only same_instant outputs depend on the inputs at the same instant; predictive ones
        # change in doStep alone.
        controller = self.controller
        if controller is not None and not controller.predictive:
            self._refresh_outputs()

    def _inputs(self):
        v = self.values
        return (v["theta_ref"], v["omega_ref"], v["alpha_ref"], v["jerk_ref"]), v["theta"], v["omega"], v["p1"], v["p2"]

    def _refresh_outputs(self):
        ref, theta, omega, p1, p2 = self._inputs()
        i, extras = self.controller.command(ref, theta, omega, p1, p2)
        self.values[OUTPUT.name] = i
        self.values.update(extras)

    def start(self):
        v = self.values
        validate_values(COMMON_PARAMETERS, v)
        params = {name: v[name] for name in self._law_parameter_names}
        self.controller = SampledController(self.LAW(params, v["Tc"]), v["i_max"], v["omega_source"], v["timing"])
        # `timing` reads the timing in force from here on: a law may fix it (the SMC's preset =
        # paper: same_instant), and a master checks it against its algorithm.
        v["timing"] = "predictive" if self.controller.predictive else "same_instant"
        v.update(getattr(self.controller.law, "parameters_in_force", {}))  # a user's law may resolve none
        note = getattr(self.controller.law, "kernel_note", None)  # a law that integrates the plant's model
        if note is not None:
            self.log(f"kernel = native unavailable, running the Python model: {note}", Fmi2Status.warning)
        self._refresh_outputs()

    def step(self, current_time, step_size):
        Tc = self.values["Tc"]
        if abs(step_size - Tc) > 1e-9 * Tc:
            self.report_error(f"doStep with step size {step_size!r} s rejected: this controller samples at Tc = {Tc!r} s")
            return False
        ref, theta, omega, p1, p2 = self._inputs()
        self.controller.advance(ref, theta, omega, p1, p2)
        self._refresh_outputs()
        return True

    def internal_state(self):
        return list(self.controller.state) if self.controller is not None else None

    def restore_internal_state(self, state):
        if state is not None:
            self.controller.state = tuple(state)
        if self.controller is not None:
            self._refresh_outputs()
