"""A Model Exchange FMU in the fixed-step master: integrated by CVode from one communication
point to the next through its FMI calls (docs/orchestrator.md, "A Model Exchange plant").

The FMU sits in Event Mode at every communication point t_k: there the master reads its
outputs (their left limits at t_k) and sets its inputs, held over [t_k, t_k+1) as a
co-simulation FMU holds them. `advance` then
  1. iterates the event (fmi2NewDiscreteStates / fmi3UpdateDiscreteStates until no new discrete
     states are needed): a changed input is an external event, as FMI 2.0 section 3.1 says, so
     the solver restarts at every t_k, as it does after any event;
  2. enters Continuous-Time Mode and (re)initialises CVode (BDF, dense Newton) at t_k with the
     FMU's states, absolute tolerances nominal * rtol per state (fmpy's rule);
  3. takes CVode's internal steps one by one (CV_ONE_STEP) with the stop time at t_k+1, or at an
     announced time event before it, finding state events as roots of the event indicators;
     after each step fmi2CompletedIntegratorStep if the FMU needs it (a step event);
  4. at a state, time or step event before t_k+1: Event Mode, the event iteration, back to
     Continuous-Time Mode and CVode re-initialised there; then on to t_k+1;
  5. at t_k+1: Event Mode again, for the master's next exchange.
An event that falls on t_k+1 itself is iterated at the start of the next advance, with the
inputs of t_k+1 (one iteration for both: the FMU sees one event at that instant).

The master knows the FMU only through its modelDescription (numberOfContinuousStates,
numberOfEventIndicators, completedIntegratorStepNotNeeded / needsCompletedIntegratorStep) and
the standard calls; fmpy's FMU2Model / FMU3Model make them, fmpy.sundials provides CVode.
"""
import ctypes
import math

from fmpy.sundials import CVodeSolver
from fmpy.sundials.cvode import CV_ROOT_RETURN, CVode, sundials_cvode
from fmpy.sundials.sundials_context import SUNContext_PushErrHandler, sundials_core
from fmpy.sundials.sundials_types import realtype

DEFAULT_RELATIVE_TOLERANCE = 1e-8  # CVode's rtol; each state's atol is its nominal value times this
MAX_STEPS_PER_INTERVAL = 50_000  # CVode steps between two communication points before we give up
MAX_EVENT_ITERATIONS = 100  # fmi2NewDiscreteStates calls at one instant before we give up

_CV_ONE_STEP = 2  # cvode.h's itask: return after each internal step
_CVodeSetStopTime = sundials_cvode.CVodeSetStopTime
_CVodeSetStopTime.argtypes, _CVodeSetStopTime.restype = [ctypes.c_void_p, realtype], ctypes.c_int
_ClearErrHandlers = sundials_core.SUNContext_ClearErrHandlers
_ClearErrHandlers.argtypes, _ClearErrHandlers.restype = [ctypes.c_void_p], ctypes.c_int


class IntegrationFailed(RuntimeError):
    """CVode or the event iteration could not go on; the message says where and why."""


class _NoInputs:
    """fmpy's CVodeSolver applies its input signals in the root function; the master sets the
    inputs itself at each communication point, so there are none to apply here."""

    @staticmethod
    def apply(time, continuous=True, discrete=True, after_event=False):
        return None


class _CVode(CVodeSolver):
    """fmpy's CVodeSolver with a failing FMI call turned into a failed right-hand side (CVode
    then stops with an error, and `failure` has the call's exception; an exception raised
    inside a ctypes callback would be printed and lost), the right-hand-side evaluations
    counted, and one internal step at a time up to a stop time."""

    def __init__(self, **kwargs):
        self.failure = None
        self.rhs_calls = 0
        super().__init__(input=_NoInputs(), **kwargs)
        # SUNDIALS' own handler prints every failure on stderr; the master reports it once, with
        # the FMI call's message where there is one: only fmpy's handler (which keeps it) stays.
        _ClearErrHandlers(self.sunctx)
        SUNContext_PushErrHandler(self.sunctx, self.ehfun_, None)

    def f(self, t, y, ydot, user_data):
        try:
            super().f(t, y, ydot, user_data)
        except Exception as error:  # FMICallException of fmi2GetDerivatives and the like
            self.failure = error
            return -1  # unrecoverable: CVode returns CV_RHSFUNC_FAIL
        self.rhs_calls += 1
        return 0

    def g(self, t, y, gout, user_data):
        try:
            super().g(t, y, gout, user_data)
        except Exception as error:
            self.failure = error
            return -1  # CV_RTFUNC_FAIL
        return 0

    def one_step(self, stop_time: float):
        """One internal step towards stop_time (never past it); (root found, t reached). The
        solver's state vector then holds the states at that t."""
        _CVodeSetStopTime(self.cvode_mem, stop_time)
        reached = realtype(0.0)
        flag = CVode(self.cvode_mem, stop_time, self.x, ctypes.byref(reached), _CV_ONE_STEP)
        if flag < 0:
            if self.failure is not None:
                failure, self.failure = self.failure, None
                raise failure
            code, function, _file, message = self.error_info or (flag, "CVode", "", "")
            raise IntegrationFailed(f"CVode failed (code {code} in {function}): {message}")
        return flag == CV_ROOT_RETURN, reached.value


class ModelExchangeIntegrator:
    """Advances one initialised Model Exchange component (in Event Mode at start_time, as
    fmi2ExitInitializationMode leaves it) over the master's communication steps."""

    def __init__(self, component, start_time: float, relative_tolerance: float = DEFAULT_RELATIVE_TOLERANCE):
        if not (relative_tolerance > 0 and math.isfinite(relative_tolerance)):
            raise ValueError(f"relative tolerance {relative_tolerance!r} must be a positive finite number")
        md = component.model_description
        self.name = component.name
        self.fmu = component.slave
        self.nx = md.numberOfContinuousStates
        self.nz = md.numberOfEventIndicators
        self.needs_completed_step = bool(md.modelExchange.needsCompletedIntegratorStep)
        self.relative_tolerance = relative_tolerance
        self.time = start_time
        self.solver = None  # made at the first advance, once the FMU is in Continuous-Time Mode
        self.next_event_time = None  # s, a time event the FMU announced
        # what happened, for tests and docs/performance.md
        self.counts = {"state_events": 0, "time_events": 0, "step_events": 0, "steps": 0, "restarts": 0}

    @property
    def rhs_calls(self) -> int:
        """Right-hand-side evaluations (fmi2GetDerivatives) CVode has made so far, its Jacobian's too."""
        return self.solver.rhs_calls if self.solver is not None else 0

    def _iterate_event(self) -> None:
        """The event iteration at self.time, in Event Mode; then Continuous-Time Mode."""
        for _ in range(MAX_EVENT_ITERATIONS):
            needed, terminate, _nominals_changed, _values_changed, time_defined, next_time = self.fmu.newDiscreteStates()
            if terminate:
                raise IntegrationFailed(f"{self.name} asked to terminate the simulation at t = {self.time:.9g} s")
            if not needed:
                break
        else:
            raise IntegrationFailed(f"{self.name}: the event iteration at t = {self.time:.9g} s did not settle "
                                    f"in {MAX_EVENT_ITERATIONS} calls")
        self.next_event_time = next_time if time_defined else None
        self.fmu.enterContinuousTimeMode()

    def _restart(self) -> None:
        """CVode (re)started at self.time from the FMU's states and nominals, which an event may
        have changed (re-reading both costs two calls and is always right)."""
        if self.solver is None:
            self.solver = _CVode(nx=self.nx, nz=self.nz, get_x=self.fmu.getContinuousStates,
                                 set_x=self.fmu.setContinuousStates, get_dx=self.fmu.getDerivatives,
                                 get_z=self.fmu.getEventIndicators, get_nominals=self.fmu.getNominalsOfContinuousStates,
                                 set_time=self.fmu.setTime, startTime=self.time, relativeTolerance=self.relative_tolerance)
        else:
            self.solver.reset(self.time)
        self.counts["restarts"] += 1

    def advance(self, time_ref, step: float) -> int:
        """From time_ref.value (the communication point, where the FMU is in Event Mode with the
        inputs set) over step seconds; ends in Event Mode at the next point. Returns 0 (fmi2OK);
        raises FMICallException for an FMI call worse than a warning, IntegrationFailed if
        CVode or the event iteration cannot go on."""
        start = time_ref.value
        end = start + step
        self.time = start  # the FMU's time already: the start time, or the end of the last advance
        self._iterate_event()
        self._restart()
        steps = 0
        while True:
            target = end
            if self.next_event_time is not None and self.time < self.next_event_time < end:
                target = self.next_event_time
            state_event, reached = self.solver.one_step(target)
            steps += 1
            if steps > MAX_STEPS_PER_INTERVAL:
                raise IntegrationFailed(f"{self.name}: CVode took {steps} steps between t = {start:.9g} s and "
                                        f"{end:.9g} s without reaching it (rtol {self.relative_tolerance:g})")
            self.time = reached
            self.fmu.setTime(reached)  # the states at `reached`, the time set first (FMI 2.0 3.2.1)
            self.fmu.setContinuousStates(self.solver.px, self.nx)
            step_event = False
            if self.needs_completed_step:
                step_event, terminate = self.fmu.completedIntegratorStep()
                if terminate:
                    raise IntegrationFailed(f"{self.name} asked to terminate the simulation at t = {reached:.9g} s")
            time_event = target < end and reached >= target
            self.counts["steps"] += 1
            self.counts["state_events"] += state_event
            self.counts["time_events"] += time_event
            self.counts["step_events"] += step_event
            if reached >= end:  # CVode returns its stop time exactly
                break
            if state_event or time_event or step_event:
                self.fmu.enterEventMode()
                self._iterate_event()
                self._restart()
        self.time = end
        self.fmu.enterEventMode()
        return 0


__all__ = ["ModelExchangeIntegrator", "IntegrationFailed", "DEFAULT_RELATIVE_TOLERANCE"]
