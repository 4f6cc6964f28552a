"""The closed loop without FMI: the pure plant, law and trajectory modules in one plain loop.

A reference for the co-simulation (same equations, same integrator, same sampling and timing:
controller_interface.SampledController, predictive by default), used by the
accuracy tests, the benchmark's FMI-overhead figure and controller tuning.
"""
import math

import numpy as np

from controller_fmu import pid_law, sliding_mode_law
from controller_fmu.controller_interface import SampledController
from plant_fmu import arm_model
from plant_fmu.arm_integration import ArmIntegrator
from trajectory_fmu import trajectory_shapes

LAWS = {"smc": sliding_mode_law.SlidingModeController, "pid": pid_law.PIDController}


def simulate_monolithic(stop_time: float = 10.0, Tc: float = 0.005, law: str = "smc",
                        plant: dict = None, controller: dict = None, trajectory: dict = None,
                        solver: str = "dopri5", rtol: float = 1e-6, rk4_substeps: int = 1,
                        i_max: float = 200.0, omega_source: str = "measured", tau_ext=None,
                        timing: str = "predictive", kernel: str = "native"):
    """Run the closed loop; returns a structured array with time, the references, the plant
    state, the current and the law's analysis outputs, one row per sample (including t = stop).

    plant/controller/trajectory are parameter overrides by name; tau_ext is None or a function
    of time (s) giving the external torque (N.m) held over each period; timing is the
    controller's (controller_interface.TIMINGS); kernel is the plant's (ArmIntegrator: the
    controller's own is its parameter `kernel`).
    """
    plant_params = arm_model.default_parameters()
    plant_params.update(plant or {})
    law_cls = LAWS[law]
    law_params = {spec.name: spec.start for spec in law_cls.PARAMETERS}
    law_params.update(controller or {})
    traj_params = trajectory_shapes.default_parameters()
    traj_params.update(trajectory or {})

    reference = trajectory_shapes.make_reference(traj_params)
    arm = ArmIntegrator(plant_params, solver=solver, rtol=rtol, rk4_substeps=rk4_substeps, kernel=kernel)
    ctrl = SampledController(law_cls(law_params, Tc), i_max, omega_source, timing)
    extra_names = [spec.name for spec in law_cls.OUTPUTS]
    n = int(round(stop_time / Tc))
    names = ["time", "theta_ref", "theta", "omega", "p1", "p2", "x_spool", "i_valve"] + extra_names
    rows = np.empty((n + 1, len(names)))
    extras = dict.fromkeys(extra_names, math.nan)
    i = 0.0
    for k in range(n + 1):
        t = k * Tc
        ref = reference(t)
        theta, omega, p1, p2, x_spool = arm.state
        i, extras = ctrl.command(ref, theta, omega, p1, p2)
        rows[k, :8] = (t, ref[0], theta, omega, p1, p2, x_spool, i)
        rows[k, 8:] = [extras[name] for name in extra_names]
        if k == n:
            break
        ctrl.advance(ref, theta, omega, p1, p2)
        arm.advance(Tc, i, 0.0 if tau_ext is None else tau_ext(t))
    result = np.empty(n + 1, dtype=[(name, np.float64) for name in names])
    for j, name in enumerate(names):
        result[name] = rows[:, j]
    return result
