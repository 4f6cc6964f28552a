"""Test double: the real plant, which reports fmi2Error from doStep once t >= fail_at."""
from plant_fmu.hydraulic_arm_slave import HydraulicArm
from slave_support.specs import VariableSpec


class FaultyArm(HydraulicArm):
    VARIABLES = HydraulicArm.VARIABLES + (VariableSpec("fail_at", "parameter", "s", 0.2, "Time from which doStep fails"),)

    def step(self, current_time, step_size):
        if current_time >= self.values["fail_at"]:
            self.report_error(f"injected failure at t = {current_time!r} s")
            return False
        return super().step(current_time, step_size)
