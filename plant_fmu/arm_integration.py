"""Advancing the arm's state over one communication step, with a selectable integrator.

Pure Python, standard library only; used by the FMU adapter and by the monolithic benchmark loop.
"""
from plant_fmu import arm_model, native_kernel
from plant_fmu.ode_solvers import dopri5, rk4

SOLVERS = ("dopri5", "rk4")

# Absolute-tolerance floors per state (theta rad, omega rad/s, p1 Pa, p2 Pa, x_spool m): the
# local error of each state is held below rtol * (floor + |value|).
ERROR_FLOORS = (1.0, 1.0, 1e6, 1e6, 1e-3)


class ArmIntegrator:
    """The arm's continuous state and the integrator that moves it between communication points.

    solver "dopri5" (default) is adaptive Dormand-Prince 5(4) with relative tolerance `rtol`;
    "rk4" is the paper's classical Runge-Kutta with `rk4_substeps` equal steps per communication step.
    kernel "native" (default) takes each communication step in one call of the C kernel
    (plant_fmu/native_kernel.py), bit for bit the Python's; a step the kernel returns unvouched
    for is redone in Python (counted in redone_steps). Where the kernel cannot load, kernel_note
    says why and the Python runs; "python" runs the Python integrators.
    """

    def __init__(self, params: dict, solver: str = "dopri5", rtol: float = 1e-6, rk4_substeps: int = 1,
                 kernel: str = "native"):
        arm_model.validate_parameters(params)
        if solver not in SOLVERS:
            raise ValueError(f"solver = {solver!r}: must be one of {', '.join(SOLVERS)}")
        if kernel not in native_kernel.KERNELS:
            raise ValueError(f"kernel = {kernel!r}: must be one of {', '.join(native_kernel.KERNELS)}")
        self.params = dict(params)
        self.solver = solver
        self.rtol = rtol
        self.rk4_substeps = rk4_substeps
        self.derivatives = arm_model.make_derivatives(self.params)
        self.published_quantities = arm_model.make_published_quantities(self.params)
        self.state = arm_model.initial_state(self.params)
        self.h_next = 1e-4  # s, first internal step guess; adapted from then on
        self.internal_steps = 0
        self.rejected_steps = 0
        self._floor = self.params["p_vapor"]
        self._relief = arm_model.relief_setting(self.params)
        # Seconds of the last advance() with a chamber at the cavitation floor (p1 or p2 <= p_vapor)
        # and at or above the relief setting (p1 or p2 >= relief_setting): the sum of the accepted
        # internal steps whose end state (after the floor clamp) is there. A relieving chamber
        # relaxes in microseconds to a millisecond, far inside a 5 ms communication step, so a
        # count at the communication points alone would miss it or overstate it.
        self.last_cavitation_time = 0.0
        self.last_relief_time = 0.0
        # rk4 only: (substep s, estimated stable step s, its mode) at the first advance() whose
        # substep exceeds the stable step estimated from the state it starts from
        # (arm_model.make_rk4_step_bounds); None until then. The step is taken all the same.
        self.rk4_step_exceeded = None
        self._rk4_bounds = arm_model.make_rk4_mode_bounds(self.params) if solver == "rk4" else None
        self.kernel = kernel
        self.kernel_note = None  # why the native kernel is not used, where it was asked for
        self.redone_steps = 0  # communication steps the native kernel handed back to the Python
        self._native = None
        self._published = (None, ())  # (state, its published quantities) from the kernel's last step
        if kernel == "native":
            try:
                self._native = self._native_stepper(native_kernel.load())
            except native_kernel.KernelUnavailable as why:
                self.kernel_note = str(why)

    def _native_stepper(self, kernel):
        if self.solver == "dopri5":
            return kernel.dopri5(self.derivatives, self.rtol, ERROR_FLOORS, arm_model.PUBLISHED_QUANTITIES)
        return kernel.rk4(self.derivatives, self.rk4_substeps, arm_model.PUBLISHED_QUANTITIES)

    def _clamp(self, state):
        if state[2] >= self._floor and state[3] >= self._floor:
            return state
        return arm_model.clamp_to_floor(self.params, state)

    def _count_limits(self, dt, state):
        if state[2] <= self._floor or state[3] <= self._floor:
            self.last_cavitation_time += dt
        if state[2] >= self._relief or state[3] >= self._relief:
            self.last_relief_time += dt

    def _check_rk4_step(self, substep):
        bounds = self._rk4_bounds(self.state)
        bound = min(bounds)
        if substep > bound:  # the mode: the first of the smallest, as min over the modes by name gives it
            self.rk4_step_exceeded = (substep, bound, arm_model.RK4_MODES[bounds.index(bound)])

    def advance(self, h: float, i_valve: float, tau_ext: float) -> tuple:
        """Integrate over h seconds with the inputs held constant; returns the new state and sets
        last_cavitation_time and last_relief_time for this interval."""
        if self._rk4_bounds is not None and self.rk4_step_exceeded is None:
            self._check_rk4_step(h / self.rk4_substeps)
        if self._native is not None:
            if self.solver == "dopri5":
                done = self._native(self.state, h, self.h_next, i_valve, tau_ext)
                if done is not None:
                    state, self.h_next, accepted, rejected, self.last_cavitation_time, self.last_relief_time, published = done
                    self.internal_steps += accepted
                    self.rejected_steps += rejected
                    self.state = state
                    self._published = state, published
                    return state
            else:
                done = self._native(self.state, h, i_valve, tau_ext)
                if done is not None:
                    state, self.last_cavitation_time, self.last_relief_time, published = done
                    self.internal_steps += self.rk4_substeps
                    self.state = state
                    self._published = state, published
                    return state
            self.redone_steps += 1  # and on in Python, which raises where the kernel stopped
        inputs = (i_valve, tau_ext)
        self.last_cavitation_time = self.last_relief_time = 0.0
        if self.solver == "dopri5":
            self.state, self.h_next, accepted, rejected = dopri5(
                self.derivatives, self.state, h, self.rtol, ERROR_FLOORS, self.h_next, post_step=self._clamp, args=inputs,
                on_accept=self._count_limits)
            self.internal_steps += accepted
            self.rejected_steps += rejected
        else:
            self.state = rk4(self.derivatives, self.state, h, self.rk4_substeps, post_step=self._clamp, args=inputs,
                             on_accept=self._count_limits)
            self.internal_steps += self.rk4_substeps
        return self.state

    def published(self) -> tuple:
        """The state followed by arm_model.PUBLISHED_QUANTITIES at the current state."""
        state, published = self._published
        if state is self.state:
            return state + published
        return self.state + self.published_quantities(self.state)

    def outputs(self, i_valve: float, tau_ext: float) -> dict:
        """Every derived quantity at the current state, plus the state itself, by name."""
        _, details = self.derivatives(self.state, i_valve, tau_ext, details=True)
        details.update(zip(arm_model.STATE_NAMES, self.state))
        return details
