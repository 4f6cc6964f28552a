"""The system: FMU components (known only through their modelDescription.xml) and connections.

FMI 2.0 and FMI 3.0 co-simulation FMUs mix freely: fmpy loads each by its version (FMU2Slave,
FMU3Slave), and FMU3MasterSlave gives an FMI 3.0 one the FMI 2.0 method names the master calls.

Each FMU file is extracted once per process (keyed by its sha256, into the process's folder of
core/file_cache.py, removed when the process ends) and reused; an instance is created per run. FMU log messages go to Python logging ("hydroarm.fmu.<instance>").
"""
import ctypes
import hashlib
import itertools
import logging
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
from fmpy import extract, platform, read_model_description, sharedLibraryExtension
from fmpy.fmi2 import (FMU2Model, FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, printLogMessage)
from fmpy import calloc, free
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model, FMU3Slave, _FMU3, platform_tuple
from fmpy.logging import addLoggerProxy

from orchestrator.core.file_cache import fmu_store

_LOG_LEVELS = {0: logging.DEBUG, 1: logging.WARNING, 2: logging.WARNING, 3: logging.ERROR, 4: logging.CRITICAL, 5: logging.INFO}

# fmpy's logger proxy (it formats the variadic message) keeps one logger per process, the last one
# given to addLoggerProxy: every FMI 2.0 instance's messages reach it, so an error of the
# controller was logged, and blamed, as the plant's. One callback, made once and never freed,
# hands each message to the instance it came from, told apart by the componentEnvironment each
# instance is given.
_FMI2_LOG_HANDLERS = {}  # componentEnvironment (int) -> log_message(status, message bytes) of a live instance
_FMI2_ENVIRONMENTS = itertools.count(1)


def _dispatch_fmi2_message(environment, instance, status, category, message):
    handler = _FMI2_LOG_HANDLERS.get(environment)
    if handler is not None:
        handler(status, message)
    else:
        # An instance the process made without us (fmpy's own defaults, e.g. simulate_fmu): the
        # proxy is the process's one, so print as fmpy's default logger would have, never drop it.
        printLogMessage(environment, instance, status, category, message)


_FMI2_LOGGER = fmi2CallbackLoggerTYPE(_dispatch_fmi2_message)


class FMU2PrototypedSlave(FMU2Slave):
    """fmpy's FMU2Slave with the ctypes prototypes of its FMI functions worked out once per
    process. fmpy derives them for every instance from its methods' annotations (inspect over
    every member, a signature per function: about 0.7-1.3 ms an instance, a tenth of a short
    run's fixed cost, docs/performance.md); they depend only on the class, not on the FMU, so
    later instances copy them onto their own library's functions. The name must start with
    FMU2: fmpy picks the FMI version's functions by the class name."""

    _prototypes = None  # [(name, argnames, argtypes, restype)] once the first instance made them

    def _loadFunctions(self) -> None:
        prototypes = FMU2PrototypedSlave._prototypes
        if prototypes is None:
            super()._loadFunctions()
            FMU2PrototypedSlave._prototypes = [(name, f.argnames, f.argtypes, f.restype) for name, f in self._functions.items()]
            return
        for name, argnames, argtypes, restype in prototypes:
            function = getattr(self.dll, name)
            function.argnames, function.argtypes, function.restype = argnames, argtypes, restype
            self._functions[name] = function


class _FMI2NamesOfFMI3:
    """The FMI 2.0 method names the master and its tools call, on fmpy's FMI 3.0 classes, so
    that one stepping loop drives both versions: FMI 3.0's fmi3EnterInitializationMode takes the
    experiment that FMI 2.0 gives fmi2SetupExperiment (kept here until then), Real is Float64,
    Integer Int32, FMUstate FMUState. (fmpy picks a class's FMI functions by its name: not
    FMU1*/FMU2* is FMI 3.0.)"""

    _experiment = (None, 0.0, None)  # tolerance, start time, stop time

    def setupExperiment(self, tolerance=None, startTime=0.0, stopTime=None):
        self._experiment = (tolerance, startTime, stopTime)

    def enterInitializationMode(self, tolerance=None, startTime=None, stopTime=None):
        if tolerance is None and startTime is None and stopTime is None:
            tolerance, startTime, stopTime = self._experiment
        return super().enterInitializationMode(tolerance, startTime, stopTime)

    getReal, setReal = _FMU3.getFloat64, _FMU3.setFloat64
    getInteger, setInteger = _FMU3.getInt32, _FMU3.setInt32
    getFMUstate, setFMUstate, freeFMUstate = _FMU3.getFMUState, _FMU3.setFMUState, _FMU3.freeFMUState
    serializeFMUstate, deSerializeFMUstate = _FMU3.serializeFMUState, _FMU3.deserializeFMUState


class FMU3MasterSlave(_FMI2NamesOfFMI3, FMU3Slave):
    """fmpy's FMU3Slave under the FMI 2.0 method names (_FMI2NamesOfFMI3)."""


class FMU3MasterModel(_FMI2NamesOfFMI3, FMU3Model):
    """fmpy's FMU3Model under the FMI 2.0 method names, Model Exchange's too: FMI 3.0's
    fmi3UpdateDiscreteStates is fmi2NewDiscreteStates (the same six results),
    fmi3GetContinuousStateDerivatives fmi2GetDerivatives."""

    newDiscreteStates = FMU3Model.updateDiscreteStates
    getDerivatives = FMU3Model.getContinuousStateDerivatives


# fmpy's type names of FMI 3.0 -> FMI 2.0's, for the checks that hold for both versions.
_FMI2_TYPE_NAMES = {"Float64": "Real", "Int32": "Integer"}


def value_type(variable) -> str:
    """The variable's type by FMI 2.0's name (Real, Integer, Boolean, String), whichever the FMU's
    version: an FMI 3.0 Float64 output feeds an FMI 2.0 Real input."""
    return _FMI2_TYPE_NAMES.get(variable.type, variable.type)


class SystemConfigError(ValueError):
    """The FMUs or connections cannot form a runnable system; the message says which and why."""


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


_SHA256_OF_FILE = {}  # (device, inode, size, mtime ns, ctime ns) -> sha256, this process


def _fmu_sha256(path: Path) -> str:
    """file_sha256 of an FMU, computed again only when the file changed (another inode, size,
    modification or status-change time: rewriting a file changes its ctime, which no one can
    set back). Hashing the three FMUs cost about 3 ms of every 7 ms run set-up (callgrind,
    docs/performance.md)."""
    st = path.stat()
    key = (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
    if key not in _SHA256_OF_FILE:
        _SHA256_OF_FILE[key] = file_sha256(path)
    return _SHA256_OF_FILE[key]


# Where this machine's FMI 2.0 binary is. FMI 2.0.4 section 2.3: linux64, win64, darwin64 mean
# x86-64, and any other platform uses its FMI 3.0 platform tuple (ours: binaries/aarch64-linux),
# where fmpy 0.3.32 does not look (it takes binaries/linux64 on ARM64 too): there the tuple folder
# comes first, fmpy's folder second (docs/interop.md, "Platforms").
BINARY_FOLDERS = (platform,) if platform_tuple.startswith("x86") else (platform_tuple, platform)


def _needed_to_run(name: str) -> bool:
    """What an FMU needs on disk to run here (as fmpy's simulate_fmu extracts): its model
    description, resources and this platform's binary; not the binaries of other platforms,
    sources or documentation (ours carry aarch64-linux and Windows libraries too). FMI 2.0's
    folders (BINARY_FOLDERS) and FMI 3.0's (the platform tuple)."""
    folders = dict.fromkeys((*BINARY_FOLDERS, platform_tuple))
    return name == "modelDescription.xml" or name.startswith(("resources/", *(f"binaries/{f}/" for f in folders)))


def library_path(unzip_dir: str, model_identifier: str) -> str | None:
    """The FMI 2.0 library to load from an extracted FMU: the first of BINARY_FOLDERS that has
    one; None when that is fmpy's own choice (binaries/<fmpy.platform>)."""
    if BINARY_FOLDERS == (platform,):
        return None  # x86-64: fmpy's folder is the standard's, nothing to look up
    for folder in BINARY_FOLDERS:
        candidate = Path(unzip_dir) / "binaries" / folder / f"{model_identifier}{sharedLibraryExtension}"
        if candidate.is_file():
            return None if folder == platform else str(candidate)
    return None


def extracted_fmu(path: Path):
    """(unzip directory, model description, sha256) of an FMU, extracted once per process into
    the process's FMU store (core/file_cache.py: removed when the process exits, bounded on a
    Dask worker). Inside hold_fmus() the extraction stays until the scope ends."""
    path = Path(path)
    if not path.is_file():
        raise SystemConfigError(f"FMU not found: {path}")
    sha = _fmu_sha256(path)
    store = fmu_store()
    with store.lock:  # one thread extracts a given FMU; the others wait for it
        entry = store.get(sha)
        if entry is None or entry["dir"] is None:
            try:
                md = read_model_description(str(path), validate=False)
            except Exception as error:  # fmpy raises plain Exceptions for broken archives/XML
                raise SystemConfigError(f"{path}: not a readable FMU ({error})") from None
            if md.fmiVersion not in ("2.0", "3.0") or (md.coSimulation is None and md.modelExchange is None):
                raise SystemConfigError(f"{path}: not an FMI 2.0 or 3.0 co-simulation or model-exchange FMU")
            with zipfile.ZipFile(path) as archive:
                store.make_room(sha, sum(i.file_size for i in archive.infolist() if _needed_to_run(i.filename)))
            unzip_dir = store.entry_folder(sha) / "extracted"
            with store.extraction_lock(sha):  # one process extracts it; another sharing the folder waits
                if not unzip_dir.is_dir():  # there only whole: renamed into place (file_cache.py)
                    for stale in unzip_dir.parent.glob("extracted.*.part"):  # an interrupted attempt's
                        shutil.rmtree(stale, ignore_errors=True)
                    staging = Path(tempfile.mkdtemp(prefix="extracted.", suffix=".part", dir=unzip_dir.parent))
                    try:
                        extract(str(path), unzipdir=str(staging), include=_needed_to_run)
                        os.rename(staging, unzip_dir)
                    finally:
                        shutil.rmtree(staging, ignore_errors=True)  # gone if renamed
            entry = store.put(sha, dir=str(unzip_dir), md=md)
    return entry["dir"], entry["md"], sha


def extracted_count() -> int:
    """How many FMUs this process has extracted now (a campaign row's _extracted)."""
    return sum(entry["dir"] is not None for entry in fmu_store().entries.values())


def forget_extracted():
    """Remove every extracted FMU of this process (tests; the process's exit does it too)."""
    fmu_store().clear()


INTERFACES = ("co-simulation", "model-exchange")


def interface_description(md, interface: str):
    """The model description's CoSimulation or ModelExchange element (fmpy's), None if absent."""
    return md.coSimulation if interface == "co-simulation" else md.modelExchange


@dataclass
class Component:
    """One FMU instance in the system, with its variables by name. interface: which of its FMI
    interfaces the master runs; a model-exchange one the master integrates itself
    (`integrator`, core/model_exchange.py, set once the instance is initialised)."""

    name: str
    path: Path
    unzip_dir: str
    model_description: object
    sha256: str
    variables: dict = field(default_factory=dict)  # name -> fmpy ScalarVariable
    slave: object = None
    last_error: str = ""
    _callbacks: object = None
    _environment: int = None  # key of this instance's FMI 2.0 log handler
    interface: str = "co-simulation"
    integrator: object = None

    @classmethod
    def load(cls, name: str, path: Path, interface: str = "co-simulation") -> "Component":
        unzip_dir, md, sha = extracted_fmu(path)
        if interface not in INTERFACES:
            raise SystemConfigError(f"{name}: interface {interface!r} is not one of {', '.join(INTERFACES)}")
        if interface_description(md, interface) is None:
            # Only `hydroarm simulate` has --plant-interface, and only it runs a model-exchange plant
            # (compare and sweep run co-simulation plants, the exports refuse model-exchange).
            hints = {"co-simulation": " (it declares model-exchange only: run it with hydroarm simulate "
                                      "--plant-interface model-exchange; compare, sweep and the exports need a "
                                      "co-simulation plant such as HydraulicArm.fmu)",
                     "model-exchange": " (it declares co-simulation only: run it with --plant-interface co-simulation)"}
            hint = hints[interface] if name == "plant" else ""
            raise SystemConfigError(f"{name}: {Path(path).name} declares no {interface} interface{hint}")
        return cls(name, Path(path), unzip_dir, md, sha, {v.name: v for v in md.modelVariables}, interface=interface)

    @property
    def model_identifier(self) -> str:
        """The modelIdentifier of the interface the master runs (its binary's name)."""
        return interface_description(self.model_description, self.interface).modelIdentifier

    @property
    def direct_feedthrough(self) -> bool:
        """True if any output depends on an input at the same instant (per ModelStructure)."""
        return any(u.dependencies is None or len(u.dependencies) > 0 for u in self.model_description.outputs)

    @property
    def outputs(self):
        return [v for v in self.model_description.modelVariables if v.causality == "output"]

    @property
    def inputs(self):
        return [v for v in self.model_description.modelVariables if v.causality == "input"]

    def variable(self, name: str, role: str = "variable"):
        try:
            return self.variables[name]
        except KeyError:
            raise SystemConfigError(f"{self.name} ({self.path.name}) has no {role} named {name!r}") from None

    @property
    def fmi_version(self) -> str:
        return self.model_description.fmiVersion

    def instantiate(self, instance_name: str):
        logger = logging.getLogger(f"hydroarm.fmu.{instance_name}")

        def log_message(status, message):
            text = message.decode("utf-8", "replace")
            if status >= 3:
                self.last_error = text
            logger.log(_LOG_LEVELS.get(status, logging.INFO), "%s", text)

        md = self.model_description
        exchange = self.interface == "model-exchange"
        if self.fmi_version == "3.0":
            self.slave = (FMU3MasterModel if exchange else FMU3MasterSlave)(
                guid=md.guid, unzipDirectory=self.unzip_dir, modelIdentifier=self.model_identifier, instanceName=instance_name)
            self.slave.instantiate(loggingOn=True, logMessage=lambda env, status, category, message: log_message(status, message))
            return
        self._environment = next(_FMI2_ENVIRONMENTS)
        _FMI2_LOG_HANDLERS[self._environment] = log_message
        callbacks = fmi2CallbackFunctions()
        callbacks.componentEnvironment = self._environment
        callbacks.logger = _FMI2_LOGGER
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(callbacks))
        self._callbacks = callbacks  # keep the ctypes callbacks alive as long as the instance
        self.slave = (FMU2Model if exchange else FMU2PrototypedSlave)(
            guid=md.guid, unzipDirectory=self.unzip_dir, modelIdentifier=self.model_identifier, instanceName=instance_name,
            libraryPath=library_path(self.unzip_dir, self.model_identifier))
        self.slave.instantiate(callbacks=callbacks, loggingOn=True)

    def set_start_values(self, values: dict):
        """Set parameters/inputs by name before initialization (types checked against the XML)."""
        for name, value in values.items():
            var = self.variable(name, "parameter or input")
            if var.causality not in ("parameter", "input"):
                raise SystemConfigError(f"{self.name}.{name} is an {var.causality}, not a parameter or input: it cannot be set")
            vr = [var.valueReference]
            kind = value_type(var)
            if kind == "Real":
                if isinstance(value, (bool, str)):
                    raise SystemConfigError(f"{self.name}.{name} is Real; got {value!r}")
                self.slave.setReal(vr, [float(value)])
            elif kind == "Integer":
                if isinstance(value, bool) or not float(value).is_integer():
                    raise SystemConfigError(f"{self.name}.{name} is Integer; got {value!r}")
                self.slave.setInteger(vr, [int(value)])
            elif kind == "Boolean":
                if not isinstance(value, bool):
                    raise SystemConfigError(f"{self.name}.{name} is Boolean; got {value!r}")
                self.slave.setBoolean(vr, [value])
            elif kind == "String":
                if not isinstance(value, str):
                    raise SystemConfigError(f"{self.name}.{name} is String; got {value!r}")
                self.slave.setString(vr, [value])

    def start_values(self) -> dict:
        """Every parameter's value as the FMU reports it now (for the manifest)."""
        out = {}
        for var in self.model_description.modelVariables:
            if var.causality != "parameter":
                continue
            vr = [var.valueReference]
            kind = value_type(var)
            if kind == "Real":
                out[var.name] = self.slave.getReal(vr)[0]
            elif kind == "Integer":
                out[var.name] = self.slave.getInteger(vr)[0]
            elif kind == "Boolean":
                out[var.name] = bool(self.slave.getBoolean(vr)[0])
            elif kind == "String":
                value = self.slave.getString(vr)[0]
                out[var.name] = value.decode("utf-8") if isinstance(value, bytes) else value
        return out

    def free(self):
        if self.slave is not None:
            try:
                self.slave.terminate()
            except Exception:  # an FMU in error state may refuse; freeing still must happen
                pass
            self.slave.freeInstance()
            self.slave = None
        _FMI2_LOG_HANDLERS.pop(self._environment, None)


def unconverted_function(slave, name: str):
    """The FMU's C function `name` with no ctypes argument conversion (argtypes None, restype
    int): the caller passes ctypes objects of exactly the C types. fmpy's prototyped function
    converts every argument on every call, about 0.5 us of a 0.9 us call on the benchmark
    machine (docs/performance.md). A new function object: fmpy's own stays as it is.

    It is called with the GIL held (ctypes.PyDLL's calling convention), not released as fmpy's
    CDLL functions do: the master runs one thread, and an FMU with Python inside (ours, through
    fmu_build/native/slave_*.c) takes the GIL back at once, so releasing it costs two
    handovers per call for nothing (about 0.1 us a call). An FMU must still return promptly:
    no other Python thread runs during the call."""
    library = slave.dll
    if isinstance(library, ctypes.CDLL):  # a test's stand-in library is a plain mapping
        library = ctypes.PyDLL(library._name, handle=library._handle)
    function = library[name]
    function.restype = ctypes.c_int
    return function


class RealPort:
    """Preallocated ctypes buffers for reading or writing a fixed list of Real variables fast
    (the component must be instantiated). `buffer` (optional) is where the values live, e.g. a
    slice of a larger ctypes array that the master records in one copy."""

    def __init__(self, component: Component, names, buffer=None):
        self.component = component
        self.names = list(names)
        n = len(self.names)
        self.vrs = (ctypes.c_uint * n)(*[component.variable(name).valueReference for name in self.names])
        self.buffer = buffer if buffer is not None else (ctypes.c_double * n)()
        if len(self.buffer) != n:
            raise ValueError(f"RealPort of {n} variables given a buffer of {len(self.buffer)}")
        self.array = np.ctypeslib.as_array(self.buffer)
        self.n = n
        fmi3 = component.fmi_version == "3.0"
        self.get_function, self.put_function = ("fmi3GetFloat64", "fmi3SetFloat64") if fmi3 else ("fmi2GetReal", "fmi2SetReal")
        get = unconverted_function(component.slave, self.get_function)
        put = unconverted_function(component.slave, self.put_function)
        args = (ctypes.c_void_p(component.slave.component), self.vrs, ctypes.c_size_t(n), self.buffer)
        if fmi3:
            args += (ctypes.c_size_t(n),)  # nValues: every variable is a scalar
        # get_call / put_call: the bare C call with its arguments bound, returning the fmi2
        # status; the stepping loop calls them 5 times a step, and a partial of a C function
        # runs no Python frame (read / write check the status).
        self.get_call, self.put_call = partial(get, *args), partial(put, *args)

    def read(self):
        """fmi2GetReal into the buffer; returns the array; FMICallException if worse than fmi2Warning."""
        status = self.get_call()
        if status > 1:
            raise FMICallException(function=self.get_function, status=status)
        return self.array

    def write(self):
        """fmi2SetReal from the buffer; FMICallException if worse than fmi2Warning."""
        status = self.put_call()
        if status > 1:
            raise FMICallException(function=self.put_function, status=status)


class StepCaller:
    """fmi2DoStep / fmi3DoStep of several components from one communication point t over one
    step h, with the arguments built once (see unconverted_function); a Model Exchange
    component's integrator instead (raising core/model_exchange.py's IntegrationFailed when it
    cannot go on)."""

    def __init__(self, components, step: float):
        self._time = ctypes.c_double()
        seconds, step = step, ctypes.c_double(step)
        # fmi3DoStep's results: the master never asks for event mode or early return, and takes a
        # refusal to go on from the status, as in FMI 2.0.
        self._fmi3_results = [ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()]
        calls = []
        for c in components:
            instance = ctypes.c_void_p(c.slave.component)
            # The bare C calls, arguments bound (the time by reference: set before each step);
            # noSetFMUStatePriorToCurrentPoint is true: the master never rolls back. A Model
            # Exchange component is advanced by the master's own integrator (core/model_exchange.py).
            if c.integrator is not None:
                calls.append((partial(c.integrator.advance, self._time, seconds), f"{c.name}'s integrator"))
            elif c.fmi_version == "3.0":
                calls.append((partial(unconverted_function(c.slave, "fmi3DoStep"), instance, self._time, step,
                                      ctypes.c_bool(True), *map(ctypes.byref, self._fmi3_results)), "fmi3DoStep"))
            else:
                calls.append((partial(unconverted_function(c.slave, "fmi2DoStep"), instance, self._time, step,
                                      ctypes.c_int(1)), "fmi2DoStep"))
        self._calls = tuple(call for call, _ in calls)
        self._names = tuple(name for _, name in calls)

    def step_all(self, t: float) -> None:
        """Raises FMICallException on a status worse than Warning."""
        self._time.value = t
        for do_step in self._calls:
            status = do_step()
            if status > 1:
                raise FMICallException(function=self._names[self._calls.index(do_step)], status=status)


def default_connections(components: dict, explicit) -> list:
    """Connections (source 'comp.var', target 'comp.var'): the explicit ones, then every input
    not explicitly fed matched by name to the one output of that name elsewhere in the system."""
    connections = list(explicit)
    fed = {target for _, target in connections}
    for comp in components.values():
        for var in comp.inputs:
            target = f"{comp.name}.{var.name}"
            if target in fed:
                continue
            sources = [f"{other.name}.{var.name}" for other in components.values()
                       if other is not comp and var.name in other.variables and other.variables[var.name].causality == "output"]
            if len(sources) > 1:
                raise SystemConfigError(f"input {target} matches outputs {', '.join(sources)}: add an explicit [[connections]] entry")
            if sources:
                connections.append((sources[0], target))
    return connections


def check_connections(components: dict, connections) -> None:
    """Raise SystemConfigError for an unknown name, a causality or type mismatch, or a doubly fed input."""
    fed = set()
    for source, target in connections:
        s_comp, _, s_var = source.partition(".")
        t_comp, _, t_var = target.partition(".")
        for comp_name, text in ((s_comp, source), (t_comp, target)):
            if comp_name not in components:
                raise SystemConfigError(f"connection {source} -> {target}: no component {comp_name!r} in {text!r}")
        src = components[s_comp].variable(s_var, "output")
        dst = components[t_comp].variable(t_var, "input")
        if src.causality != "output":
            raise SystemConfigError(f"connection {source} -> {target}: {source} is an {src.causality}, not an output")
        if dst.causality != "input":
            raise SystemConfigError(f"connection {source} -> {target}: {target} is an {dst.causality}, not an input")
        if value_type(src) != value_type(dst):
            raise SystemConfigError(f"connection {source} -> {target}: type mismatch ({src.type} -> {dst.type})")
        if value_type(src) != "Real":
            raise SystemConfigError(f"connection {source} -> {target}: only Real connections are supported, not {src.type}")
        if target in fed:
            raise SystemConfigError(f"input {target} is fed by more than one connection")
        fed.add(target)


def check_all_inputs_fed(components: dict, connections, driven=()) -> None:
    """Every input must be fed by a connection or by the master (driven: 'comp.var' names); an
    FMU in the wrong slot or with other variable names shows up here, before the run."""
    fed = {target for _, target in connections} | set(driven)
    missing = [f"{c.name}.{v.name}" for c in components.values() for v in c.inputs if f"{c.name}.{v.name}" not in fed]
    if missing:
        raise SystemConfigError(f"input(s) not connected: {', '.join(missing)}; no output of that name elsewhere. "
                           "Check that each FMU is in its slot, or map names with [[connections]]")
