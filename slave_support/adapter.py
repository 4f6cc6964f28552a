"""The FMI plumbing every hydroarm slave shares: variables from VariableSpecs, validation that
ends in fmi2Error, FMU state, the calls of our native FMI layer, and a complete modelDescription
(units, ModelStructure with dependencies, InitialUnknowns).

Standard library and pythonfmu only: packed into every FMU's resources.

Error protocol: a slave never raises on purpose. It logs the reason with status fmi2Error
(report_error), keeps its previous values, and returns False from do_step.

Native layer protocol (fmu_build/native/slave_*.c, the FMU's binary on every platform): the layer
calls the fmi2_* methods below, once per FMI call. Those that change something return the
call's fmi2 status as an int: the worst status the slave logged during the call (log() keeps
it in call_status), so an error report becomes fmi2Error without the layer reading the log.
The Real values (the hot path) go through fmi2_real_reader / fmi2_real_writer: given a tuple of
value references they return what the layer then uses for every fmi2GetReal / fmi2SetReal of
those references (the layer keeps it): for variables kept in self.values, plans by which the
layer reads them from self.values, and stores finite inputs there, itself (no Python call);
for lazily computed outputs a function (a single reference's returns the number itself).
pythonfmu's own methods (do_step, get_real, set_real, ...) stay as they were, for pythonfmu's
binaries (kept only where our layer could not be compiled: fmu_build/native_shim.py).
"""
import math
from functools import partial
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Slave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Integer, Real, String

from slave_support.specs import UNIT_DEFINITIONS, VariableSpec, check_value

_CAUSALITY = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
              "output": Fmi2Causality.output, "local": Fmi2Causality.local}
_FMI_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


_OK, _ERROR = int(Fmi2Status.ok), int(Fmi2Status.error)


def _value_getter(values: dict, name: str):
    """The getter of a variable kept in values: fmi2_real_reader lets the layer read such
    variables from values directly instead of calling this."""
    def get():
        return values[name]
    get.reads_value = name
    return get


class SpecSlave(Fmi2Slave):
    """Base class: subclasses set VARIABLES (VariableSpecs, in value-reference order) and
    DIRECT_FEEDTHROUGH (True when outputs depend on inputs at the same instant), and implement
    start() (after initialization, parameters validated), step(t, h) and internal_state()."""

    VARIABLES = ()
    TUNABLE = frozenset()  # parameter names that may change after initialization
    DIRECT_FEEDTHROUGH = False
    DISCRETE_OUTPUTS = False
    STOP_TIME = 10.0  # s, DefaultExperiment
    STEP_SIZE = 0.005  # s, DefaultExperiment

    def __init__(self, **kwargs):
        self.call_status = _OK  # worst status logged in the current native-layer call
        super().__init__(**kwargs)
        self.author = "hydroarm"
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=self.STOP_TIME, step_size=self.STEP_SIZE)
        self.values = {spec.name: spec.start for spec in self.VARIABLES}
        self.specs = {spec.name: spec for spec in self.VARIABLES}
        self.failed = None  # reason (str) once the instance cannot go on
        self.initialized = False
        self.tunables_changed = False
        for spec in self.VARIABLES:
            self.register_variable(self._make_variable(spec), nested=False)
        # vr -> getter / setter of the Real variables, for get_real and set_real below.
        self._real_getters = {vr: var.getter for vr, var in self.vars.items() if isinstance(var, Real)}
        self._real_setters = {vr: var.setter for vr, var in self.vars.items()
                              if isinstance(var, Real) and var.setter is not None}
        # vr -> name of the Real inputs: set_real checks and stores them without the setter call.
        self._real_inputs = {vr: var.name for vr, var in self.vars.items()
                             if isinstance(var, Real) and self.specs[var.name].causality == "input"}
        # vr -> name of the Real variables whose getter only reads self.values.
        self._plain_reals = {vr: getattr(getter, "reads_value", None) for vr, getter in self._real_getters.items()}

    # --- FMI access to Reals: the hot path of every communication step ----------------------
    # pythonfmu's get_real/set_real check each variable's type on every call; these look the
    # getters/setters up in tables built once, and fall back to pythonfmu (and its TypeError)
    # for a reference that is not a settable Real.
    def get_real(self, vrs):
        getters = self._real_getters
        try:
            return [float(getters[vr]()) for vr in vrs]
        except KeyError:
            return super().get_real(vrs)

    def set_real(self, vrs, values):
        inputs, setters, store = self._real_inputs, self._real_setters, self.values
        for vr, value in zip(vrs, values):
            name = inputs.get(vr)
            if name is not None and value - value == 0.0:  # a finite input (NaN and inf fail this)
                store[name] = value
                continue
            setter = setters.get(vr)
            if setter is None and vr in self._real_getters:
                name = self.vars[vr].name
                causality = self.specs[name].causality
                article = "an" if causality[0] in "aeiou" else "a"
                self.report_error(f"{name} is {article} {causality}: it cannot be set ({value!r} rejected)")
            elif setter is None:
                super().set_real([vr], [value])  # pythonfmu's TypeError for a reference that is not a Real
            else:
                setter(value)  # parameters, and inputs to reject: set_value says why
        self.inputs_changed()

    def inputs_changed(self) -> None:
        """Called after every fmi2SetReal; subclasses with lazily computed outputs mark them stale."""

    # --- the native layer's calls (module docstring) -----------------------------------------
    def log(self, msg, status=Fmi2Status.ok, category=None, debug=None):
        super().log(msg, status, category, debug)
        if status > self.call_status:
            self.call_status = int(status)

    def _status_of(self, method, *args) -> int:
        self.call_status = _OK
        method(*args)
        return self.call_status

    def fmi2_setup_experiment(self, start_time, stop_time, tolerance):
        return self._status_of(self.setup_experiment, start_time, stop_time, tolerance)

    def fmi2_enter_initialization_mode(self):
        return self._status_of(self.enter_initialization_mode)

    def fmi2_exit_initialization_mode(self):
        return self._status_of(self.exit_initialization_mode)

    def fmi2_terminate(self):
        return self._status_of(self.terminate)

    def fmi2_do_step(self, current_time, step_size):
        """The step with its checks (do_step delegates here): written as one frame, since it runs
        once per FMU per communication step (a frame less is about 0.2 us, docs/performance.md)."""
        self.call_status = _OK
        if self.failed is not None:
            self.report_error(f"doStep refused: {self.failed}")
        elif not self.initialized:
            self.report_error("doStep called before a successful initialization")
        else:
            try:
                if not self.step(current_time, step_size) and self.call_status < _ERROR:
                    self.report_error(f"doStep at t = {current_time!r} s failed")
            except ValueError as error:
                self.failed = str(error)
                self.report_error(f"doStep at t = {current_time!r} s failed: {error}")
        return self.call_status

    def fmi2_real_reader(self, vrs):
        """How the layer gets the Real variables vrs (a tuple of value references): asked once
        per tuple, then used for every fmi2GetReal of those references. For variables kept in
        self.values, a plan (store, names): the layer reads store[names[i]] itself; otherwise
        fn() -> their values (the number itself for a single reference)."""
        getters = self._real_getters
        for vr in vrs:
            if vr not in getters:
                raise TypeError(f"value reference {vr!r} is not a Real variable of {type(self).__name__}")
        names = [self._plain_reals[vr] for vr in vrs]
        if names and all(names):
            return self.values, tuple(names)  # a plan: the layer reads values[name] itself, no Python call
        chosen = [getters[vr] for vr in vrs]
        if len(chosen) == 1:
            return chosen[0]  # the getter's float, as above
        return lambda: [get() for get in chosen]

    def fmi2_real_writer(self, vrs):
        """How the layer sets the Real variables vrs; made once per tuple, like the reader.
        For inputs only: a plan (store, names, fallback, changed): the layer itself stores
        finite values, store[names[i]] = values[i], then calls changed() unless it is None (no
        Python frame per call); a set with a NaN or an infinity goes to fallback(values) ->
        status. Otherwise fn(values) -> status, one by one through set_real (which rejects a
        non-finite input, checks parameters, raises TypeError for a reference that is not a
        settable Real); fallback is that function too."""
        inputs = self._real_inputs
        one_by_one = partial(self._status_of, self.set_real, vrs)
        if not vrs or not all(vr in inputs for vr in vrs):
            return one_by_one
        overridden = type(self).inputs_changed is not SpecSlave.inputs_changed  # else nothing to mark stale
        return self.values, tuple(inputs[vr] for vr in vrs), one_by_one, self.inputs_changed if overridden else None

    def fmi2_set_integer(self, vrs, values):
        return self._status_of(self.set_integer, vrs, values)

    def fmi2_set_boolean(self, vrs, values):
        return self._status_of(self.set_boolean, vrs, values)

    def fmi2_set_string(self, vrs, values):
        return self._status_of(self.set_string, vrs, values)

    def fmi2_get_state(self):
        return self._get_fmu_state()

    def fmi2_set_state(self, state):
        return self._status_of(self._set_fmu_state, state)


    # --- variables -------------------------------------------------------------------------
    def _make_variable(self, spec: VariableSpec):
        name = spec.name
        if isinstance(spec.start, str):
            kind = String
        elif isinstance(spec.start, int) and not isinstance(spec.start, bool):
            kind = Integer
        else:
            kind = Real
        if spec.causality == "parameter":
            variability = Fmi2Variability.tunable if name in self.TUNABLE else Fmi2Variability.fixed
        elif kind is Real and not (spec.causality == "output" and self.DISCRETE_OUTPUTS):
            variability = Fmi2Variability.continuous
        else:
            variability = Fmi2Variability.discrete
        setter = None
        if spec.causality in ("parameter", "input"):
            def setter(value, name=name):
                self.set_value(name, value)
        return kind(name, causality=_CAUSALITY[spec.causality], variability=variability,
                    description=spec.description, getter=self.getter_for(spec), setter=setter)

    def getter_for(self, spec: VariableSpec):
        """The getter pythonfmu calls for this variable; subclasses may compute outputs lazily."""
        return _value_getter(self.values, spec.name)

    def set_value(self, name: str, value) -> None:
        """Setter of every input and parameter: rejects a bad value and keeps the old one."""
        spec = self.specs[name]
        if spec.causality == "input":
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                self.report_error(f"input {name} = {value!r} rejected: must be finite; keeping {self.values[name]!r}")
                return
        elif self.initialized:
            if name not in self.TUNABLE:
                self.report_error(f"parameter {name} is fixed after initialization; {value!r} rejected")
                return
            reason = check_value(spec, value)
            if reason:
                self.report_error(f"parameter {name} = {value!r} rejected: {reason}; keeping {self.values[name]!r}")
                return
            self.tunables_changed = True
        self.values[name] = value

    def report_error(self, message: str) -> None:
        self.log(message, Fmi2Status.error)

    # --- FMI life cycle --------------------------------------------------------------------
    def exit_initialization_mode(self):
        try:
            self.start()
        except ValueError as error:  # ParameterError and friends: the model's own validation
            self.failed = str(error)
            self.report_error(f"initialization failed: {error}")
            return False
        self.initialized = True
        self.failed = None
        return True

    def do_step(self, current_time, step_size):
        """pythonfmu's doStep (its own binaries): True unless the step reported an error."""
        return self.fmi2_do_step(current_time, step_size) < _ERROR

    def start(self):
        raise NotImplementedError

    def step(self, current_time: float, step_size: float) -> bool:
        raise NotImplementedError

    def internal_state(self):
        """Everything beyond the variables that a rollback must restore (JSON-serialisable)."""
        return None

    def restore_internal_state(self, state) -> None:
        pass

    def _get_fmu_state(self):
        return {"values": dict(self.values), "internal": self.internal_state(),
                "failed": self.failed, "initialized": self.initialized}

    def _set_fmu_state(self, state):
        self.values.update(state["values"])
        self.failed = state["failed"]
        self.initialized = state["initialized"]
        self.restore_internal_state(state["internal"])

    # --- modelDescription -------------------------------------------------------------------
    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        cosim = root.find("CoSimulation")
        cosim.set("canGetAndSetFMUstate", "true")
        cosim.set("canSerializeFMUstate", "true")
        cosim.set("canHandleVariableCommunicationStepSize", "false" if self.DISCRETE_OUTPUTS else "true")
        units_used = set()
        variables = root.find("ModelVariables")
        indices = {}
        for index, element in enumerate(variables, start=1):
            spec = self.specs[element.get("name")]
            indices[spec.name] = index
            real = element.find("Real")
            if real is not None:
                unit = spec.unit or "1"  # dimensionless
                real.set("unit", unit)
                units_used.add(unit)
                if spec.display_unit:
                    real.set("displayUnit", spec.display_unit)
        units = Element("UnitDefinitions")
        unknown = sorted(units_used - set(UNIT_DEFINITIONS))
        if unknown:
            users = [spec.name for spec in self.VARIABLES if (spec.unit or "1") in unknown]
            raise ValueError(f"{type(self).__name__}: unit(s) {', '.join(map(repr, unknown))} of {', '.join(users)} "
                             "not in slave_support.specs.UNIT_DEFINITIONS: use a unit defined there, or define it")
        for name in sorted(units_used):
            exponents, factor = UNIT_DEFINITIONS[name]
            unit = SubElement(units, "Unit", name=name)
            if exponents is not None:
                base = {k: str(v) for k, v in exponents.items() if k in _FMI_BASE_UNITS}
                if factor != 1.0:
                    base["factor"] = repr(factor)
                SubElement(unit, "BaseUnit", base)
            if name == "rad":
                SubElement(unit, "DisplayUnit", name="deg", factor=repr(180.0 / math.pi))
        root.insert(list(root).index(cosim) + 1, units)
        structure = root.find("ModelStructure")
        for child in list(structure):
            structure.remove(child)
        inputs = [str(indices[s.name]) for s in self.VARIABLES if s.causality == "input"]
        outputs = [s for s in self.VARIABLES if s.causality == "output"]
        if outputs:
            node = SubElement(structure, "Outputs")
            for spec in outputs:
                deps = inputs if self.DIRECT_FEEDTHROUGH else []
                attrs = {"index": str(indices[spec.name]), "dependencies": " ".join(deps)}
                if deps:
                    attrs["dependenciesKind"] = " ".join("dependent" for _ in deps)
                SubElement(node, "Unknown", attrs)
            # Outputs are calculated at initialization from the parameters (and, with direct
            # feedthrough, the inputs): no dependencies attribute means "depends on all knowns".
            initial = SubElement(structure, "InitialUnknowns")
            for spec in outputs:
                SubElement(initial, "Unknown", index=str(indices[spec.name]))
        return root
