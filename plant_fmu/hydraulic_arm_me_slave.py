"""HydraulicArmME.fmu: the arm as a Model Exchange FMU (the host integrates it), the adapter of
plant_fmu/arm_model_exchange.py over the same model and C kernel as HydraulicArm.fmu.

Our FMI layer serves the host's hot calls itself through the plan this slave hands it at the
exit of initialization (slave_support/model_exchange.py): the states live in an array both
share, the derivatives and event indicators are the kernel's C functions called from C. Only
the event update (the cavitation modes), the outputs and the errors come here.

Module and class names are unique among our FMUs: pythonfmu shares one sys.modules per process.
"""
import ctypes
import math
from xml.etree.ElementTree import Element, SubElement

from plant_fmu import arm_model, arm_model_exchange, arm_switches, native_kernel
from plant_fmu.hydraulic_arm_slave import INPUTS, OUTPUTS
from slave_support.adapter import SpecSlave
from slave_support.model_exchange import doubles, make_plan
from slave_support.specs import VariableSpec, validate_values
from pythonfmu.enums import Fmi2Status

DEG = arm_model.DEG
STATE_NAMES = arm_model_exchange.STATE_NAMES
_INPUT_NAMES = tuple(spec.name for spec in INPUTS)

ME_OUTPUTS = tuple(
    spec._replace(description={
        "cavitation_time": "Time so far with a chamber pressure held at the cavitation floor p_vapor (a continuous state: the integral of 1 while a chamber is at or below p_vapor)",
        "relief_time": "Time so far with a chamber pressure at or above the relief setting Pr + relief_ratio (Ps - Pr) (a continuous state: the integral of 1 while it is)",
    }.get(spec.name, spec.description)) for spec in OUTPUTS)
_UNITS = {spec.name: spec.unit for spec in ME_OUTPUTS}
_RATE_UNITS = {"rad": "rad/s", "rad/s": "rad/s2", "Pa": "Pa/s", "m": "m/s", "s": "1"}
DERIVATIVES = tuple(VariableSpec(f"der({name})", "local", _RATE_UNITS[_UNITS[name]], 0.0, f"Time derivative of {name}")
                    for name in STATE_NAMES)
KERNEL_PARAMETERS = (
    VariableSpec("kernel", "parameter", "", "native", "native: the FMI layer calls the C kernel generated from the model for the derivatives and event indicators (docs/performance.md); python: the Python model for the derivatives (the event indicators always come from the kernel). Where the native kernel cannot load, initialization fails saying why", "choice", native_kernel.KERNELS),
)
SWITCHES = arm_switches.switches()
_OPERATORS = {"<=": "le", ">=": "ge", "<": "lt", ">": "gt", "==": "eq", "!=": "ne"}


def indicator_variable_name(label: str) -> str:
    """A structured name (FMI 2.0 2.2.9) for the indicator of a switch label: "x < 0.0" ->
    "switch.x_lt_0", "bulk_modulus(p1): p > p_floor" -> "switch.bulk_modulus_p1.p_gt_p_floor",
    "orifice(dp1): dp >= p_lam" -> "switch.orifice_dp1.dp_ge_p_lam"."""
    call, _, comparison = label.rpartition(": ")
    words = []
    for token in comparison.split():
        token = _OPERATORS.get(token, token)
        token = token.replace("-", "minus_").replace(".0", "").replace(".", "_")
        words.append(token)
    name = "_".join(words)
    if call:
        name = call.replace("(", "_").replace(")", "").replace(", ", "_") + "." + name
    return "switch." + name


INDICATORS = tuple(VariableSpec(indicator_variable_name(s.label), "local", "1", 1.0,
                                f"Event indicator of the switch {s.label} in the right-hand side: ({s.key} - right side) "
                                "scaled to about one (docs/model.md, \"Switches and events\")")
                   for s in SWITCHES)
_PUBLISHED = arm_model.STATE_NAMES + arm_model.PUBLISHED_QUANTITIES


class HydraulicArmME(SpecSlave):
    """The arm of HydraulicArm.fmu (seed paper, eqs. 1-12), as Model Exchange."""

    VARIABLES = INPUTS + ME_OUTPUTS + arm_model.PARAMETERS + arm_model.INITIAL_STATE + KERNEL_PARAMETERS + DERIVATIVES + INDICATORS
    TUNABLE = frozenset({"M", "b1", "b2"})
    # Our FMI layer refuses fmi2CoSimulation for this slave (it has no doStep).
    model_exchange_only = True

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = ("Electro-hydraulic single-arm robot as Model Exchange: rigid arm, asymmetric cylinder, servo valve, "
                            "chamber pressures, friction; event indicators at every switch of the right-hand side")
        self.plan = None
        self._model_names = tuple(spec.name for spec in arm_model.PARAMETERS + arm_model.INITIAL_STATE)

    # --- initialization ----------------------------------------------------------------------
    def start(self):
        validate_values(KERNEL_PARAMETERS, self.values)
        params = {name: self.values[name] for name in self._model_names}
        arm_model.validate_parameters(params)
        self.params = params
        self.derivatives = arm_model.make_derivatives(params)
        try:
            self.kernel = native_kernel.load()
        except native_kernel.KernelUnavailable as why:
            raise ValueError(f"Model Exchange needs the native kernel for its event indicators: {why}") from why
        if self.kernel.indicator_names != tuple(tuple(s) for s in SWITCHES):
            raise ValueError(f"the native kernel {self.kernel.path} was built from another model (its event indicators "
                             "are not this FMU's)")
        scales, self._floor_slots, self._rate_slots = arm_model_exchange.indicator_layout(SWITCHES, params)
        self._constants = self.kernel.parameters(self.derivatives)
        self._scales = doubles(scales)
        self._modes = doubles([math.nan] * len(SWITCHES))
        self._offsets = doubles([0.0] * len(SWITCHES))
        self._rate_modes = doubles([math.nan] * len(STATE_NAMES))
        self._release_rates = tuple(arm_model_exchange.RELEASE_FRACTION * scales[slot] for slot in self._rate_slots)
        self._states = doubles(arm_model.initial_state(params) + (0.0, 0.0))
        self._nominals = doubles(arm_model_exchange.NOMINALS)
        self.held = [False, False]
        use_kernel = self.values["kernel"] == "native"
        self.plan = make_plan(self._states, self._nominals, arm_model_exchange.RHS_STATES, self._constants, self._scales,
                              self._modes, self._offsets, self._rate_modes, arm_model_exchange.counter_rules(params),
                              rates=self.kernel.function_address("hk_rates") if use_kernel else None,
                              indicators=self.kernel.function_address("hk_indicators"))
        self._settle()
        self._publish()

    # --- the layer's Model Exchange calls (slave_support/model_exchange.py) -------------------
    def fmi2_me_plan(self):
        """(address of the plan, the value store, the names of the two inputs in it, the state names)."""
        return ctypes.addressof(self.plan), self.values, _INPUT_NAMES, STATE_NAMES

    def fmi2_me_sizes(self):
        """(number of continuous states, number of event indicators), as the modelDescription declares."""
        return len(STATE_NAMES), len(INDICATORS)

    # --- before the exit of initialization (no plan yet; FMI 2.0 section 3.2.3 allows these) ------
    def _params_now(self) -> dict:
        params = {name: self.values[name] for name in self._model_names}
        arm_model.validate_parameters(params)
        return params

    def fmi2_me_initial_states(self):
        """Initialization Mode: the states the exit of initialization starts from, by the values
        set so far (before the exit's cavitation update, which moves none at a valid start)."""
        return list(arm_model.initial_state(self._params_now())) + [0.0, 0.0]

    def fmi2_me_nominals(self):
        """Instantiated: the states' nominal values (constants)."""
        return list(arm_model_exchange.NOMINALS)

    def fmi2_me_initial_indicators(self):
        """Initialization Mode: the event indicators at fmi2_me_initial_states, scaled as after the
        exit (no cavitation mode set yet)."""
        params = self._params_now()
        derivatives = arm_model.make_derivatives(params)
        kernel = native_kernel.load()
        state = arm_model.initial_state(params)
        done = kernel.indicators(kernel.parameters(derivatives), state, *self._inputs())
        if done is None:  # where Python would raise: let it, with its own message
            derivatives(state, *self._inputs())
            raise ValueError(f"the right-hand side has no value at the state {list(state)!r}")
        scales, _, _ = arm_model_exchange.indicator_layout(SWITCHES, params)
        n = len(SWITCHES)
        return arm_model_exchange.scaled_indicators(done[1], scales, [math.nan] * n, [0.0] * n)

    def _inputs(self):
        return self.values["i_valve"], self.values["tau_ext"]

    def _rhs_state(self):
        return tuple(self._states[:arm_model_exchange.RHS_STATES])

    def fmi2_me_rates(self):
        """The derivatives of the kernel's states by the Python model (kernel = python)."""
        return list(self.derivatives(self._rhs_state(), *self._inputs()))

    def _raw_at(self, state):
        done = self.kernel.indicators(self._constants, tuple(state[:arm_model_exchange.RHS_STATES]), *self._inputs())
        if done is None:  # where Python would raise: let it, with its own message
            self.derivatives(tuple(state[:arm_model_exchange.RHS_STATES]), *self._inputs())
            raise ValueError(f"the right-hand side has no value at the state {list(state)!r}")
        return done

    def fmi2_me_indicators(self):
        """The raw event indicators at the current state (the layer scales them)."""
        return list(self._raw_at(self._states)[1])

    def _settle(self):
        state = list(self._states)
        changed = arm_model_exchange.settle_cavitation(self.params, state, self.held, self._raw_at, self._rate_slots,
                                                       self._release_rates)
        if changed:
            self._states[:] = state
        self._set_modes()
        return changed

    def _set_modes(self):
        """The indicators of the cavitation modes (arm_model_exchange's module docstring)."""
        for k, (floor, rate) in enumerate(zip(self._floor_slots, self._rate_slots)):
            self._modes[floor] = arm_model_exchange.HELD_FLOOR_INDICATOR if self.held[k] else math.nan
            self._offsets[rate] = self._release_rates[k] if self.held[k] else 0.0
            self._rate_modes[arm_model_exchange.CHAMBERS[k][0]] = 0.0 if self.held[k] else math.nan

    def fmi2_me_update(self):
        """The event update (fmi2NewDiscreteStates, fmi3UpdateDiscreteStates): (status, whether
        the continuous states changed)."""
        self.call_status = 0
        try:
            was_held = list(self.held)
            changed = self._settle()
            for k, (index, _, _) in enumerate(arm_model_exchange.CHAMBERS):
                if self.held[k] and not was_held[k] and self.values["cavitation_time"] == 0.0:
                    self.log(f"cavitation: {STATE_NAMES[index]} reached p_vapor = {self.params['p_vapor']!r} Pa",
                             Fmi2Status.warning)
        except ValueError as error:
            self.report_error(f"event update failed: {error}")
            return self.call_status, False
        return self.call_status, changed

    def fmi2_me_publish(self):
        """Bring the outputs, derivatives and indicators in the value store up to the current
        states and inputs (the layer calls it before a get after they changed)."""
        self.call_status = 0
        try:
            self._publish()
        except ValueError as error:
            self.report_error(f"outputs at the current state: {error}")
        return self.call_status

    def _publish(self):
        values = self.values
        state = self._rhs_state()
        inputs = self._inputs()
        rates, details = self.derivatives(state, *inputs, details=True)
        values.update(zip(arm_model.STATE_NAMES, state))
        values.update((name, details[name]) for name in arm_model.PUBLISHED_QUANTITIES)
        values["theta_deg"] = state[0] / DEG
        values["cavitation_time"], values["relief_time"] = self._states[5], self._states[6]
        counters = arm_model_exchange.counter_rates(arm_model_exchange.counter_rules(self.params), self._states)
        derivatives = [mode if mode == mode else rate for rate, mode in zip(tuple(rates) + counters, self._rate_modes)]
        values.update(zip((spec.name for spec in DERIVATIVES), derivatives))
        _, raw = self._raw_at(self._states)
        indicators = arm_model_exchange.scaled_indicators(raw, self._scales, self._modes, self._offsets)
        values.update(zip((spec.name for spec in INDICATORS), indicators))

    # --- parameters and FMU state -------------------------------------------------------------
    def set_value(self, name, value):
        super().set_value(name, value)
        if self.tunables_changed and self.plan is not None:
            self._refresh_constants()

    def _refresh_constants(self):
        """The model at the current parameter values (a tunable one changed, a state restored)."""
        self.params = {n: self.values[n] for n in self._model_names}
        self.derivatives = arm_model.make_derivatives(self.params)
        self._constants[:] = list(self.kernel.parameters(self.derivatives))  # in place: the plan points here
        self.tunables_changed = False

    def step(self, current_time, step_size):
        self.report_error("HydraulicArmME is Model Exchange: it has no doStep (use HydraulicArm.fmu for co-simulation)")
        return False

    def internal_state(self):
        return {"states": list(self._states), "held": list(self.held)} if self.plan is not None else None

    def restore_internal_state(self, state):
        if state is None or self.plan is None:
            return
        self._states[:] = state["states"]
        self.held = list(state["held"])
        self._set_modes()
        self._refresh_constants()

    # --- modelDescription --------------------------------------------------------------------
    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        cosim = root.find("CoSimulation")
        me = Element("ModelExchange", {
            "modelIdentifier": cosim.get("modelIdentifier"), "needsExecutionTool": cosim.get("needsExecutionTool"),
            "completedIntegratorStepNotNeeded": "true", "canBeInstantiatedOnlyOncePerProcess": "false",
            "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "true",
            "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"})
        root.insert(list(root).index(cosim), me)
        root.remove(cosim)
        root.set("numberOfEventIndicators", str(len(INDICATORS)))
        variables = root.find("ModelVariables")
        index = {element.get("name"): k for k, element in enumerate(variables, start=1)}
        for name, der in zip(STATE_NAMES, DERIVATIVES):
            variables[index[der.name] - 1].find("Real").set("derivative", str(index[name]))
        structure = root.find("ModelStructure")
        derivatives = Element("Derivatives")
        for der in DERIVATIVES:
            SubElement(derivatives, "Unknown", index=str(index[der.name]))
        outputs = structure.find("Outputs")
        structure.insert(list(structure).index(outputs) + 1, derivatives)
        initial = structure.find("InitialUnknowns")
        for der in DERIVATIVES:
            SubElement(initial, "Unknown", index=str(index[der.name]))
        # FMI 2.0 3.1: InitialUnknowns in the order of their indices.
        unknowns = sorted(initial, key=lambda e: int(e.get("index")))
        for child in list(initial):
            initial.remove(child)
        initial.extend(unknowns)
        return root
