"""Trajectory.fmu: analytic reference angle and its derivatives (trajectory_fmu/trajectory_shapes.py).

Module and class names are unique among our FMUs: pythonfmu shares one sys.modules per process.
"""
from slave_support.adapter import SpecSlave
from slave_support.reference_signals import REFERENCE_INPUTS
from slave_support.specs import VariableSpec
from trajectory_fmu import trajectory_shapes

# The outputs carry the controller interface's reference inputs, same names and units.
OUTPUTS = tuple(spec._replace(causality="output") for spec in REFERENCE_INPUTS) + (
    VariableSpec("theta_ref_deg", "output", "deg", 0.0, "Reference arm angle in degrees"),
)


class Trajectory(SpecSlave):
    """Reference generator: step, sine, point-to-point (quintic, septic) or piecewise-linear ramps."""

    VARIABLES = OUTPUTS + trajectory_shapes.PARAMETERS

    def __init__(self, **kwargs):
        self.reference = None
        self.start_time = 0.0  # s, from fmi2SetupExperiment
        super().__init__(**kwargs)
        self.description = "Reference arm angle with analytic velocity, acceleration and jerk"

    def start(self):
        self.reference = trajectory_shapes.make_reference({spec.name: self.values[spec.name] for spec in trajectory_shapes.PARAMETERS})
        self._publish(self.start_time)

    def _publish(self, t):
        values = self.values
        values["theta_ref"], values["omega_ref"], values["alpha_ref"], values["jerk_ref"] = self.reference(t)
        values["theta_ref_deg"] = values["theta_ref"] / trajectory_shapes.DEG

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.start_time = start_time

    def step(self, current_time, step_size):
        self._publish(current_time + step_size)
        return True
