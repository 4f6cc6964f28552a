"""SlidingModeController.fmu: the seed paper's sliding-mode law (controller_fmu/sliding_mode_law.py).

Module and class names are unique among our FMUs: pythonfmu shares one sys.modules per process.
"""
from controller_fmu import sliding_mode_law
from controller_fmu.controller_slave import ControllerSlave


class SlidingModeController(ControllerSlave):
    """Sliding-mode control of the hydraulic arm on combined angle and load-pressure errors."""

    LAW = sliding_mode_law.SlidingModeController
    VARIABLES = ControllerSlave.variables_for(LAW)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "Sliding-mode controller of the seed paper (combined angle and load-pressure error), hydroarm controller interface"
