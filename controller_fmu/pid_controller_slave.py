"""PIDController.fmu: the classical baseline (controller_fmu/pid_law.py).

Module and class names are unique among our FMUs: pythonfmu shares one sys.modules per process.
"""
from controller_fmu import pid_law
from controller_fmu.controller_slave import ControllerSlave


class PIDController(ControllerSlave):
    """Position PID with filtered derivative and anti-windup, on the hydroarm controller interface."""

    LAW = pid_law.PIDController
    VARIABLES = ControllerSlave.variables_for(LAW)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "Position PID with filtered derivative, anti-windup and saturation, hydroarm controller interface"
