"""HydraulicArm.fmu: the FMI adapter of plant_fmu.arm_model (variables in docs/variables.md).

Module and class names are unique among our FMUs: pythonfmu shares one sys.modules per process.
"""
import math

from plant_fmu import arm_model, native_kernel
from plant_fmu.arm_integration import SOLVERS, ArmIntegrator
from plant_fmu.ode_solvers import StepFailure
from slave_support.adapter import SpecSlave
from slave_support.specs import VariableSpec, validate_values
from pythonfmu.enums import Fmi2Status

DEG = arm_model.DEG

INPUTS = (
    VariableSpec("i_valve", "input", "mA", 0.0, "Servo valve current"),
    VariableSpec("tau_ext", "input", "N.m", 0.0, "External torque on the arm, positive in the direction of increasing theta"),
)
OUTPUTS = (
    VariableSpec("theta", "output", "rad", 15.0 * DEG, "Arm angle from the horizontal", display_unit="deg"),
    VariableSpec("omega", "output", "rad/s", 0.0, "Arm angular velocity"),
    VariableSpec("p1", "output", "Pa", 200e5, "Head-side chamber pressure (gauge)"),
    VariableSpec("p2", "output", "Pa", 300e5, "Rod-side chamber pressure (gauge)"),
    VariableSpec("x_spool", "output", "m", 0.0, "Servo valve spool displacement"),
    VariableSpec("y_cyl", "output", "m", 0.0, "Cylinder length between its joints, eq. (6)"),
    VariableSpec("x_cyl", "output", "m", 0.0, "Piston displacement from the retracted end (stroke 0..L0)"),
    VariableSpec("p_load", "output", "Pa", 0.0, "Load pressure p1 - (A2/A1) p2, eq. (16)"),
    VariableSpec("force", "output", "N", 0.0, "Hydraulic force p1 A1 - p2 A2 on the rod, eq. (7)"),
    VariableSpec("q1", "output", "m3/s", 0.0, "Valve flow into the head-side chamber"),
    VariableSpec("q2", "output", "m3/s", 0.0, "Valve flow out of the rod-side chamber"),
    VariableSpec("theta_deg", "output", "deg", 15.0, "Arm angle in degrees (same as theta)"),
    VariableSpec("f_stop", "output", "N", 0.0, "Contact force of the piston end stops (0 inside the stroke)"),
    VariableSpec("q_relief", "output", "m3/s", 0.0, "Flow through the two chambers' relief valves to tank"),
    VariableSpec("cavitation_time", "output", "s", 0.0, "Time so far with a chamber pressure held at the cavitation floor p_vapor (summed over the integrator's internal steps)"),
    VariableSpec("relief_time", "output", "s", 0.0, "Time so far with a chamber pressure at or above the relief setting Pr + relief_ratio (Ps - Pr) (summed over the integrator's internal steps)"),
)
SOLVER_PARAMETERS = (
    VariableSpec("solver", "parameter", "", "dopri5", "Integrator between communication points: dopri5 (adaptive, default) or rk4 (the paper's fixed-step Runge-Kutta)", "choice", SOLVERS),
    VariableSpec("rtol", "parameter", "", 1e-6, "Relative tolerance of dopri5 (absolute floors in docs/model.md)", "positive"),
    VariableSpec("rk4_substeps", "parameter", "", 1, "rk4: equal steps per communication step (1 = the paper's RK4 at Tc)", "positive"),
    VariableSpec("kernel", "parameter", "", "native", "native: each communication step in one call of the C kernel generated from the model, bit for bit the Python's (docs/performance.md); python: the Python integrators. Where the native kernel cannot load, the FMU logs it once and runs the Python", "choice", native_kernel.KERNELS),
)

# The outputs, in the order of integrator.published(), copied in one dict update.
_PUBLISHED = arm_model.STATE_NAMES + arm_model.PUBLISHED_QUANTITIES


class HydraulicArm(SpecSlave):
    """Rigid arm lifted by an asymmetric cylinder through a servo valve (seed paper, eqs. 1-12)."""

    VARIABLES = INPUTS + OUTPUTS + arm_model.PARAMETERS + arm_model.INITIAL_STATE + SOLVER_PARAMETERS
    TUNABLE = frozenset({"M", "b1", "b2"})

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "Electro-hydraulic single-arm robot: rigid arm, asymmetric cylinder, servo valve, chamber pressures, friction"
        self.integrator = None
        self._rk4_warned = False  # one warning per instance when the rk4 substep exceeds the estimated stable step
        self._model_names = tuple(spec.name for spec in arm_model.PARAMETERS + arm_model.INITIAL_STATE)

    def _model_parameters(self):
        return {name: self.values[name] for name in self._model_names}

    def start(self):
        validate_values(SOLVER_PARAMETERS, self.values)
        self.integrator = self._new_integrator()
        if self.integrator.kernel_note is not None:
            self.log(f"kernel = native unavailable, running the Python model: {self.integrator.kernel_note}", Fmi2Status.warning)
        self._publish()

    def _new_integrator(self):
        values = self.values
        return ArmIntegrator(self._model_parameters(), values["solver"], values["rtol"], int(values["rk4_substeps"]),
                             values["kernel"])

    def _publish(self):
        published = self.integrator.published()
        values = self.values
        values.update(zip(_PUBLISHED, published))
        values["theta_deg"] = published[0] / DEG

    def step(self, current_time, step_size):
        values = self.values
        if self.tunables_changed:
            state, h_next = self.integrator.state, self.integrator.h_next
            self.integrator = self._new_integrator()
            self.integrator.state, self.integrator.h_next = state, h_next
            self.tunables_changed = False
        try:
            state = self.integrator.advance(step_size, values["i_valve"], values["tau_ext"])
        except StepFailure as failure:
            self._warn_rk4_step(current_time)
            self.report_error(f"integration failed at t = {current_time!r} s: {failure}")
            return False
        self._warn_rk4_step(current_time)
        if not math.isfinite(sum(state)) and not all(map(math.isfinite, state)):  # the sum: one test per step
            self.report_error(f"state became non-finite at t = {current_time + step_size!r} s: {state!r}")
            self.failed = "non-finite state"
            return False
        integrator = self.integrator
        if integrator.last_cavitation_time > 0.0:
            if values["cavitation_time"] == 0.0:
                self.log(f"cavitation: a chamber pressure reached p_vapor = {values['p_vapor']!r} Pa in the step to "
                         f"t = {current_time + step_size!r} s", Fmi2Status.warning)
            values["cavitation_time"] += integrator.last_cavitation_time
        if integrator.last_relief_time > 0.0:
            if values["relief_time"] == 0.0:
                self.log(f"relief: a chamber pressure reached the relief setting {arm_model.relief_setting(values)!r} Pa "
                         f"in the step to t = {current_time + step_size!r} s", Fmi2Status.warning)
            values["relief_time"] += integrator.last_relief_time
        self._publish()
        return True

    def _warn_rk4_step(self, current_time):
        """Log once per instance, the first time the integrator found its rk4 substep beyond the
        stable step estimated from the state (it goes on: a user may want to see it fail)."""
        exceeded = self.integrator.rk4_step_exceeded
        if exceeded is None or self._rk4_warned:
            return
        self._rk4_warned = True
        substep, bound, mode = exceeded
        self.log(f"rk4: the substep {substep!r} s exceeds the stable step estimated from the state in the step from "
                 f"t = {current_time!r} s, {bound:.3g} s (its {mode} mode; docs/model.md, \"Integration between "
                 f"communication points\"): the run may diverge; use solver = dopri5, or more rk4_substeps", Fmi2Status.warning)

    def internal_state(self):
        return {"state": list(self.integrator.state), "h_next": self.integrator.h_next} if self.integrator else None

    def restore_internal_state(self, state):
        if state is None:
            return
        self.integrator = self._new_integrator()
        self.integrator.state = tuple(state["state"])
        self.integrator.h_next = state["h_next"]
