"""PIDController.fmu: the servo-hydraulic baseline (controller_fmu/pid_law.py): P(I) on position,
flow feed-forward from the plant model, dynamic load-pressure feedback, gains from a rule.

Module and class names are unique among our FMUs: pythonfmu shares one sys.modules per process.
"""
from controller_fmu import pid_law
from controller_fmu.controller_slave import ControllerSlave


class PIDController(ControllerSlave):
    """Position P(I) with flow feed-forward and load-pressure feedback, on the hydroarm controller interface."""

    LAW = pid_law.PIDController
    VARIABLES = ControllerSlave.variables_for(LAW)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = ("Servo-hydraulic position controller: P(I) on position, flow feed-forward from the plant model, "
                            "dynamic load-pressure feedback, braking curve, gains from a rule; hydroarm controller interface")
