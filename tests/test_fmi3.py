"""The FMI 3.0 builds (fmus/fmi3/, fmu_build/fmi3_build.py) against the FMI 2.0 ones of the same
slaves: the same variables, the same numbers bit for bit (alone in fmpy, in our master's closed
loop, mixed with FMI 2.0), fmi3Error for bad calls, and the other hosts (Ecos, the container).

tests/test_fmus.py runs its validity, rollback and bad-input tests on both builds;
tests/test_native_shim.py passes wrong state handles to both layers.
"""
import ctypes
import importlib
import math
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from fmu_build.builder import RECIPES
from fmu_build.fmi3_build import FMI3_PLATFORM_DIR, INDEPENDENT_VARIABLE_FILE
from orchestrator.core.simulation import resolve_scenario, simulate
from orchestrator.core.system import Component, value_type
from system_packages import require_library

# The co-simulation FMUs (tests/test_model_exchange.py has the Model Exchange one's FMI 3.0 build).
FMU_NAMES = [recipe.model_identifier for recipe in RECIPES if not recipe.model_exchange]
FMI3_ERROR = 3
DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def fmi3_dir(fmu_dir):
    return fmu_dir / "fmi3"


# ------------------------------------------------------------------------ the build
@pytest.mark.parametrize("name", FMU_NAMES)
def test_fmi3_build_carries_the_same_code_and_its_own_layer(fmu_dir, fmi3_dir, name):
    with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as fmi2, zipfile.ZipFile(fmi3_dir / f"{name}.fmu") as fmi3:
        resources2 = {n: fmi2.read(n) for n in fmi2.namelist() if n.startswith("resources/")}
        resources3 = {n: fmi3.read(n) for n in fmi3.namelist() if n.startswith("resources/")}
        # the same, plus the file naming the independent variable that the layer serves
        time_vr = next(v.valueReference for v in read_model_description(str(fmi3_dir / f"{name}.fmu")).modelVariables
                       if v.causality == "independent")
        assert resources3.pop(f"resources/{INDEPENDENT_VARIABLE_FILE}") == f"{time_vr} time\n".encode()
        assert resources3 == resources2 and "resources/slavemodule.txt" in resources3
        binaries = [n for n in fmi3.namelist() if n.startswith("binaries/")]
        # This machine's first, then the cross-compiled ones (tests/test_cross_platform.py runs them).
        assert binaries == [f"{FMI3_PLATFORM_DIR}/{name}.so", f"binaries/aarch64-linux/{name}.so",
                            f"binaries/x86_64-windows/{name}.dll"]
        libraries = [fmi3.read(n) for n in binaries]
    for library in libraries:
        assert b"hydroarm-fmi3-slave-layer 1" in library and b"hydroarm-fmi2-slave-layer" not in library


def _slave_class(name):
    recipe = next(r for r in RECIPES if r.model_identifier == name)
    module = ".".join(recipe.script.relative_to(recipe.script.parents[1]).with_suffix("").parts)
    return getattr(importlib.import_module(module), name)


@pytest.mark.parametrize("name", FMU_NAMES)
def test_fmi3_model_description_has_the_slaves_variables(fmu_dir, fmi3_dir, name):
    """Every VariableSpec of the slave, with its unit, display unit and description, under the
    same value reference as in FMI 2.0; the dependencies of the same outputs on the same inputs;
    plus the independent time."""
    md2 = read_model_description(str(fmu_dir / f"{name}.fmu"))
    md3 = read_model_description(str(fmi3_dir / f"{name}.fmu"))
    assert md3.fmiVersion == "3.0" and md3.guid == md2.guid and md3.coSimulation.modelIdentifier == name
    by_name3 = {v.name: v for v in md3.modelVariables}
    for spec in _slave_class(name).VARIABLES:
        v2, v3 = next(v for v in md2.modelVariables if v.name == spec.name), by_name3[spec.name]
        assert (v3.valueReference, v3.causality, v3.variability) == (v2.valueReference, v2.causality, v2.variability)
        assert v3.description == spec.description
        expected_type = {str: "String", int: "Int32", float: "Float64"}[type(spec.start)]
        assert v3.type == expected_type and value_type(v3) == v2.type, spec.name
        if expected_type == "Float64":
            assert v3.unit == (spec.unit or "1") and (v3.displayUnit or "") == spec.display_unit, spec.name
        if spec.causality in ("parameter", "input"):
            assert str(v3.start) == str(v2.start), spec.name
    time = by_name3.pop("time")
    assert (time.causality, time.variability, time.type, time.unit) == ("independent", "continuous", "Float64", "s")
    assert sorted(by_name3) == sorted(v.name for v in md2.modelVariables)
    assert [(u.variable.name, sorted(d.name for d in u.dependencies or [])) for u in md3.outputs] == \
           [(u.variable.name, sorted(d.name for d in u.dependencies or [])) for u in md2.outputs]
    assert [u.variable.name for u in md3.initialUnknowns] == [u.variable.name for u in md2.initialUnknowns]
    cs2, cs3 = md2.coSimulation, md3.coSimulation
    assert (cs3.canGetAndSetFMUstate, cs3.canSerializeFMUstate) == (True, True)
    assert cs3.canHandleVariableCommunicationStepSize == cs2.canHandleVariableCommunicationStepSize
    assert cs3.hasEventMode is False and cs3.canReturnEarlyAfterIntermediateUpdate is False
    assert [u.name for u in md3.unitDefinitions] == [u.name for u in md2.unitDefinitions]
    assert md3.defaultExperiment.stepSize == md2.defaultExperiment.stepSize


@pytest.mark.parametrize("name", FMU_NAMES)
def test_fmpy_simulate_fmu_runs_each_alone_like_fmi2(fmu_dir, fmi3_dir, name):
    """fmpy.simulate_fmu of each FMI 3.0 FMU alone (inputs at their start values): every output
    equals the FMI 2.0 build's, bit for bit."""
    r2 = simulate_fmu(str(fmu_dir / f"{name}.fmu"), stop_time=0.5, step_size=0.005)
    r3 = simulate_fmu(str(fmi3_dir / f"{name}.fmu"), stop_time=0.5, step_size=0.005)
    assert r3.dtype.names == r2.dtype.names and len(r3) == len(r2) == 101
    for column in r2.dtype.names:
        assert np.array_equal(r3[column], r2[column]), column
    assert any(np.ptp(r3[c]) > 0 for c in r3.dtype.names if c != "time")  # something moved


# ------------------------------------------------------------------------ the closed loop
@pytest.fixture(scope="module")
def sine_runs(fmu_dir, fmi3_dir, scenarios_dir):
    """The paper's sine closed loop (10 s) from FMI 2.0, from FMI 3.0, and an FMI 3.0 plant with
    FMI 2.0 controller and trajectory."""
    runs = {}
    for label, folder, fmus in (("fmi2", fmu_dir, None), ("fmi3", fmi3_dir, None),
                                ("mixed", fmu_dir, {"plant": str(fmi3_dir / "HydraulicArm.fmu")})):
        run = simulate(scenarios_dir / "sine.toml", fmus=fmus, fmu_dir=folder)
        assert run.complete, run.message
        runs[label] = run
    return runs


def test_closed_loop_from_fmi3_equals_fmi2_bit_for_bit(sine_runs):
    r2, r3 = sine_runs["fmi2"].result, sine_runs["fmi3"].result
    assert r3.dtype.names == r2.dtype.names and len(r2) == 2001
    for column in r2.dtype.names:
        assert np.array_equal(r3[column], r2[column]), column
    assert sine_runs["fmi3"].fmus["plant"]["path"].endswith("fmi3/HydraulicArm.fmu")


def test_mixed_fmi3_plant_and_fmi2_controller_equals_fmi2_bit_for_bit(sine_runs):
    r2, mixed = sine_runs["fmi2"].result, sine_runs["mixed"].result
    for column in r2.dtype.names:
        assert np.array_equal(mixed[column], r2[column]), column
    assert sine_runs["mixed"].fmus["plant"]["path"].endswith("fmi3/HydraulicArm.fmu")
    assert not sine_runs["mixed"].fmus["controller"]["path"].endswith("fmi3/SlidingModeController.fmu")


def test_ecos_runs_the_fmi3_closed_loop_like_ours(fmi3_dir, scenarios_dir, sine_runs, tmp_path):
    """Ecos (fmi4c's FMI 3.0 import) on an SSP of the FMI 3.0 FMUs, against our master's
    jacobi run of the same FMUs (Ecos steps every component from the previous step's outputs)."""
    require_library("libtbb.so.12", "libtbb12")  # before importing ecospy, which loads it
    try:
        from ecospy.EcosSimulation import EcosSimulation
        from ecospy.lib import EcosLib
    except (ImportError, OSError) as error:
        pytest.skip(f"ecospy unavailable: {error}")
    from orchestrator.exchange.ssp import export_ssp

    sc = resolve_scenario(scenarios_dir / "sine.toml", algorithm="jacobi", fmu_dir=fmi3_dir)
    ours = simulate(sc).result
    ssp = export_ssp(sc, tmp_path / "sine_fmi3.ssp")
    EcosLib.set_log_level("err")
    sim = EcosSimulation(sc.step, ssp_path=str(ssp))
    try:
        sim.init(parameter_set="scenario")
        theta = [sim.get_real("plant::theta")]
        for _ in range(len(ours) - 1):
            sim.step(1)
            theta.append(sim.get_real("plant::theta"))
        assert sim.get_time() == pytest.approx(sc.stop_time, abs=1e-9)
    finally:
        sim.terminate()
        sim.free()
    gap_deg = np.abs(np.array(theta) - ours["plant.theta"]).max() / DEG
    assert gap_deg < 1e-3
    # and the run is the paper's: it tracks the reference (a wrong set of parameters would not)
    keep = ours["time"] > 0.5
    assert np.abs(np.array(theta) - ours["trajectory.theta_ref"])[keep].max() / DEG < 0.01


def test_container_embeds_fmi3_components_like_jacobi(fmi3_dir, scenarios_dir, tmp_path):
    """export-fmu with FMI 3.0 parts: the container's interface stays FMI 2.0 (its hosts are
    unchanged), the embedded FMUs are FMI 3.0, the numbers are the orchestrator's jacobi."""
    pytest.importorskip("fmu_manipulation_toolbox")
    from orchestrator.exchange.container import export_fmu

    sc = resolve_scenario(scenarios_dir / "sine.toml", algorithm="jacobi", stop_time=2.0, fmu_dir=fmi3_dir)
    ours = simulate(sc).result
    container = export_fmu(sc, tmp_path / "ClosedLoop3.fmu")
    with zipfile.ZipFile(container) as archive:
        embedded = [n for n in archive.namelist() if n.endswith("modelDescription.xml") and n != "modelDescription.xml"]
        assert len(embedded) == 3 and all(b'fmiVersion="3.0"' in archive.read(n) for n in embedded)
    out = tmp_path / "container.npy"
    code = ("import sys, numpy; from fmpy import simulate_fmu; r = simulate_fmu(sys.argv[1], stop_time=2.0, "
            "output_interval=0.005, output=['plant.theta']); numpy.save(sys.argv[2], r)")
    done = subprocess.run([sys.executable, "-c", code, str(container), str(out)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    result = np.load(out)
    assert len(result) == len(ours) and np.abs(result["plant.theta"] - ours["plant.theta"]).max() < 1e-9


# ------------------------------------------------------------------------ fmi3Error
@pytest.fixture
def arm3(fmi3_dir):
    comp = Component.load("arm3", fmi3_dir / "HydraulicArm.fmu")
    comp.instantiate("arm3")
    comp.slave.setupExperiment(startTime=0.0)
    comp.slave.enterInitializationMode()
    comp.slave.exitInitializationMode()
    yield comp
    comp.free()


def _raw(comp, function, *args) -> int:
    f = comp.slave.dll[function]
    f.restype, f.argtypes = ctypes.c_int, None
    return f(ctypes.c_void_p(comp.slave.component), *args)


def test_fmi3_bad_calls_are_fmi3error_naming_the_problem(arm3):
    vr = arm3.variables["i_valve"].valueReference
    vrs, one = (ctypes.c_uint * 1)(vr), (ctypes.c_double * 1)(math.nan)
    assert _raw(arm3, "fmi3SetFloat64", vrs, ctypes.c_size_t(1), one, ctypes.c_size_t(1)) == FMI3_ERROR
    assert "i_valve" in arm3.last_error and "nan" in arm3.last_error
    # nValues must equal the number of value references: every variable is a scalar
    two = (ctypes.c_double * 2)(1.0, 2.0)
    assert _raw(arm3, "fmi3SetFloat64", vrs, ctypes.c_size_t(1), two, ctypes.c_size_t(2)) == FMI3_ERROR
    assert arm3.last_error == "fmi3SetFloat64: nValues = 2 for 1 value references (every variable of this FMU is a scalar)"
    # a type no variable has, and a value reference that is no variable
    assert _raw(arm3, "fmi3GetInt8", vrs, ctypes.c_size_t(1), (ctypes.c_int8 * 1)(), ctypes.c_size_t(1)) == FMI3_ERROR
    assert arm3.last_error.startswith(f"fmi3GetInt8: value reference {vr} is not a variable of this type")
    bad = (ctypes.c_uint * 1)(10**6)
    assert _raw(arm3, "fmi3GetFloat64", bad, ctypes.c_size_t(1), (ctypes.c_double * 1)(), ctypes.c_size_t(1)) == FMI3_ERROR
    assert "1000000" in arm3.last_error
    # what the modelDescription declares unsupported
    assert _raw(arm3, "fmi3EnterEventMode") == FMI3_ERROR and "hasEventMode is false" in arm3.last_error
    # the instance goes on
    assert arm3.slave.getReal([vr]) == [0.0]
    arm3.slave.doStep(0.0, 0.005)
    assert math.isfinite(arm3.slave.getReal([arm3.variables["theta"].valueReference])[0])


def test_fmi3_do_step_reports_last_successful_time_and_no_event(arm3):
    flags = [ctypes.c_bool(True), ctypes.c_bool(True), ctypes.c_bool(True)]
    last = ctypes.c_double(-1.0)
    status = _raw(arm3, "fmi3DoStep", ctypes.c_double(0.0), ctypes.c_double(0.005), ctypes.c_bool(True),
                  *map(ctypes.byref, flags), ctypes.byref(last))
    assert status == 0 and [f.value for f in flags] == [False, False, False] and last.value == 0.005


def test_fmi3_instantiate_refuses_event_mode(fmi3_dir, tmp_path):
    from fmpy import extract
    from fmpy.fmi3 import FMU3Slave

    unzipped = extract(str(fmi3_dir / "Trajectory.fmu"), unzipdir=str(tmp_path / "x"))
    md = read_model_description(unzipped)
    messages = []
    slave = FMU3Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="Trajectory", instanceName="t")
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.instantiate(eventModeUsed=True, logMessage=lambda env, status, category, message: messages.append((status, message)))
    assert messages == [(FMI3_ERROR, b'fmi3InstantiateCoSimulation: eventModeUsed must be false (this FMU has hasEventMode="false")')]


def test_fmi3_debug_logging_categories(arm3):
    names = (ctypes.c_char_p * 1)(b"noSuchCategory")
    assert _raw(arm3, "fmi3SetDebugLogging", ctypes.c_bool(True), ctypes.c_size_t(1), names) == 1  # fmi3Warning
    names = (ctypes.c_char_p * 1)(b"logStatusError")
    assert _raw(arm3, "fmi3SetDebugLogging", ctypes.c_bool(True), ctypes.c_size_t(1), names) == 0


def test_export_ssp_refuses_an_fmi3_type_ssp10_cannot_carry():
    from types import SimpleNamespace

    from orchestrator.core.system import SystemConfigError
    from orchestrator.exchange.ssp import connector_type

    variables = {"x": SimpleNamespace(type="Float64"), "n": SimpleNamespace(type="Int32"), "f": SimpleNamespace(type="Float32")}
    comp = SimpleNamespace(name="plant", variables=variables, model_description=SimpleNamespace(fmiVersion="3.0"))
    assert (connector_type(comp, "x"), connector_type(comp, "n")) == ("Real", "Integer")
    with pytest.raises(SystemConfigError, match=r"plant\.f is an FMI 3\.0 Float32: SSP 1\.0 has no connector type for it"):
        connector_type(comp, "f")


@pytest.mark.parametrize("name", FMU_NAMES)
def test_hydroarm_validate_passes_the_fmi3_builds(fmi3_dir, name):
    """`hydroarm validate`: fmpy's checks, ours (units, descriptions, ModelStructure) and one
    step through the master's FMI 3.0 path."""
    from orchestrator.exchange.validation import validate_fmu

    assert validate_fmu(fmi3_dir / f"{name}.fmu") == []


# ------------------------------------------------------------------------ the standard's calls
# Issue 24 item 1: the calls a host may make, checked against FMI 3.0 (docs/interop.md, "FMI 3.0
# calls checked against the standard"), on every FMU, through fmpy's FMU3Slave.
@pytest.fixture(scope="module")
def unzipped3(fmi3_dir, tmp_path_factory):
    from fmpy import extract

    return {name: Path(extract(str(fmi3_dir / f"{name}.fmu"), unzipdir=str(tmp_path_factory.mktemp(name))))
            for name in FMU_NAMES}


class Fmu3:
    """One FMI 3.0 instance through fmpy, every message kept as (status, text)."""

    def __init__(self, unzipped, name, **instantiate):
        from fmpy.fmi3 import FMU3Slave

        self.md = read_model_description(str(unzipped))
        self.messages = []
        self.slave = FMU3Slave(guid=self.md.guid, unzipDirectory=str(unzipped), modelIdentifier=name, instanceName=name)
        self.slave.instantiate(logMessage=self._log, **instantiate)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}

    def _log(self, env, status, category, message):
        self.messages.append((status, message.decode()))

    def status(self, call, *args) -> int:
        """The status of self.slave.call(*args): 0 or 1 returned, Error raised by fmpy."""
        from fmpy.fmi1 import FMICallException

        try:
            getattr(self.slave, call)(*args)
        except FMICallException as error:
            return error.status
        return 0

    def start(self, start_time=0.0, stop_time=None):
        self.slave.enterInitializationMode(startTime=start_time, stopTime=stop_time)
        self.slave.exitInitializationMode()

    def time(self) -> float:
        return self.slave.getFloat64([self.vr["time"]])[0]

    def free(self):
        self.slave.freeInstance()


@pytest.fixture
def fmu3(unzipped3):
    made = []

    def make(name, **instantiate):
        made.append(Fmu3(unzipped3[name], name, **instantiate))
        return made[-1]

    yield make
    for instance in made:
        instance.free()


@pytest.mark.parametrize("name", FMU_NAMES)
def test_fmi3_time_reads_the_current_time(fmu3, name):
    """FMI 3.0 2.4.7.4: the independent variable "may be inquired with fmi3Get{VariableType}" and
    must not be set; its value starts at startTime (2.2.6). Today's main: fmi3Error for every get."""
    f = fmu3(name)
    assert f.time() == 0.0  # instantiated: no start time given yet
    f.start(start_time=0.25)
    assert f.time() == 0.25
    h = float(f.md.defaultExperiment.stepSize)
    f.slave.doStep(0.25, h)
    assert f.time() == 0.25 + h
    # with other variables in one call: each value where its reference is
    others = [v.valueReference for v in f.md.modelVariables if v.type == "Float64" and v.causality != "independent"]
    mixed = [others[0], f.vr["time"], *others[1:], f.vr["time"]]
    values = f.slave.getFloat64(mixed)
    assert values[1] == values[-1] == 0.25 + h
    assert values[:1] + values[2:-1] == f.slave.getFloat64(others)
    # the time is part of an FMU state, and of its serialized form
    state = f.slave.getFMUState()
    blob = f.slave.serializeFMUState(state)
    f.slave.doStep(0.25 + h, h)
    assert f.time() == 0.25 + 2 * h
    f.slave.setFMUState(state)
    assert f.time() == 0.25 + h
    f.slave.doStep(0.25 + h, h)
    f.slave.setFMUState(f.slave.deserializeFMUState(blob))
    assert f.time() == 0.25 + h
    f.slave.freeFMUState(state)
    # no set, whatever the value; nothing else of the call is set either
    before = f.slave.getFloat64(others[:1])
    assert f.status("setFloat64", [others[0], f.vr["time"]], [before[0], 0.0]) == FMI3_ERROR
    assert f.messages[-1] == (FMI3_ERROR, f"fmi3SetFloat64: time (value reference {f.vr['time']}) is the independent "
                                          "variable: it cannot be set (0 rejected; nothing set)")
    assert f.time() == 0.25 + h
    f.slave.reset()
    assert f.time() == 0.0


def _getter(kind: str) -> str:
    return {"Float64": "getFloat64", "Int32": "getInt32", "Boolean": "getBoolean", "String": "getString"}[kind]


@pytest.mark.parametrize("name", FMU_NAMES)
def test_fmi3_getters_on_every_variable_kind(fmu3, name):
    """FMI 3.0 2.2.7.2 and the state machine (2.3): fmi3Get{VariableType} of every variable,
    whatever its causality (parameter, input, output, local, independent), in every state that
    allows it (instantiated, initialization mode, initialized, terminated), one by one and all of
    a type in one call: fmi3OK, the same values both ways, finite Float64s. Today's main: the
    independent variable fails everywhere."""
    f = fmu3(name)
    by_type = {}
    for v in f.md.modelVariables:
        by_type.setdefault(v.type, []).append(v)
    assert set(by_type) <= {"Float64", "Int32", "Boolean", "String"}  # the types fmi3_build declares
    causalities = {v.causality for v in f.md.modelVariables}
    assert {"parameter", "output", "independent"} <= causalities, causalities

    def check(where):
        for kind, variables in by_type.items():
            get = getattr(f.slave, _getter(kind))
            one_by_one = [get([v.valueReference])[0] for v in variables]
            assert get([v.valueReference for v in variables]) == one_by_one, (where, kind)
            if kind == "Float64":
                assert all(math.isfinite(x) for x in one_by_one), (where, dict(zip([v.name for v in variables], one_by_one)))
        assert not [m for m in f.messages if m[0] >= FMI3_ERROR], (where, f.messages)

    check("instantiated")
    f.slave.enterInitializationMode(startTime=0.0)
    check("initialization mode")
    f.slave.exitInitializationMode()
    f.slave.doStep(0.0, float(f.md.defaultExperiment.stepSize))
    check("initialized")
    f.slave.terminate()
    check("terminated")


def test_fmi3_state_machine_terminate_and_reset(fmu3):
    """FMI 3.0 2.2.4: "a function call not allowed in the current state according to the
    respective state machine" is fmi3Error. fmi3Terminate leads to Terminated (2.3.4), where no
    step or second terminate is allowed (2.3.8); fmi3EnterInitializationMode only when
    instantiated (2.3.2), fmi3ExitInitializationMode only in initialization mode (2.3.3);
    fmi3Reset from any state back to instantiated (2.3.1); an FMU state restores the state
    machine's state it was taken in (2.2.7.4: all that continuing needs). Today's main: a step after terminate is fmi3OK."""
    f = fmu3("Trajectory")
    h = float(f.md.defaultExperiment.stepSize)
    assert f.status("exitInitializationMode") == FMI3_ERROR
    assert f.messages[-1] == (FMI3_ERROR, "fmi3ExitInitializationMode is not allowed now: the instance is instantiated "
                                          "(not yet initialized), and this call needs it in initialization mode")
    assert f.status("terminate") == FMI3_ERROR
    f.slave.enterInitializationMode(startTime=0.0)
    assert f.status("enterInitializationMode") == FMI3_ERROR
    f.slave.exitInitializationMode()
    f.slave.doStep(0.0, h)
    stepping = f.slave.getFMUState()
    f.slave.terminate()
    theta = f.slave.getFloat64([f.vr["theta_ref"]])
    assert f.status("doStep", h, h) == FMI3_ERROR
    assert f.messages[-1] == (FMI3_ERROR, "fmi3DoStep is not allowed now: the instance is terminated, and this call "
                                          "needs it initialized (reset it to run again)")
    assert f.slave.getFloat64([f.vr["theta_ref"]]) == theta  # the final values stay readable
    assert f.status("terminate") == FMI3_ERROR
    # an FMU state taken while stepping steps again
    f.slave.setFMUState(stepping)
    assert f.status("doStep", h, h) == 0 and f.time() == 2 * h
    f.slave.freeFMUState(stepping)
    # reset: instantiated again, a whole run
    f.slave.terminate()
    f.slave.reset()
    assert f.status("doStep", 0.0, h) == FMI3_ERROR
    f.start()
    assert f.status("doStep", 0.0, h) == 0 and f.status("terminate") == 0


def test_fmi3_do_step_refuses_a_step_past_stop_time_or_not_forward(fmu3):
    """FMI 3.0 2.3.2: "If the environment tries to compute past stopTime, the FMU has to return
    fmi3Error" (a step ending within Reference-FMUs' isClose of stopTime ends on it); 4.2.1: the
    communication step size "must be > 0.0". Today's main: both fmi3OK."""
    f = fmu3("Trajectory")
    h = float(f.md.defaultExperiment.stepSize)
    f.start(stop_time=2 * h)
    assert f.status("doStep", 0.0, h) == 0 and f.status("doStep", h, h) == 0
    assert f.status("doStep", 2 * h, h) == FMI3_ERROR
    g = "%.17g".__mod__  # C's printf of a double, as the layer writes it
    assert f.messages[-1] == (FMI3_ERROR, f"fmi3DoStep: the step from t = {g(2 * h)} s by {g(h)} s ends past stopTime = "
                                          f"{g(2 * h)} s")
    assert f.time() == 2 * h
    for bad in (0.0, -h, math.nan):
        assert f.status("doStep", 2 * h, bad) == FMI3_ERROR
        assert f.messages[-1][1] == (f"fmi3DoStep: communicationStepSize = {g(bad)} s at t = {g(2 * h)} s: it must be "
                                     "larger than 0"), bad
    assert f.time() == 2 * h


def test_fmi3_early_return_allowed_never_returns_early(fmu3):
    """FMI 3.0 2.3.1: earlyReturnAllowed only permits an early return; our FMUs declare
    mightReturnEarlyFromDoStep="false" and complete every step: earlyReturn stays false."""
    f = fmu3("HydraulicArm", earlyReturnAllowed=True)
    f.start()
    h = float(f.md.defaultExperiment.stepSize)
    assert f.slave.doStep(0.0, h) == (False, False, False, h)


def test_fmi3_value_arrays_count_values(fmu3):
    """FMI 3.0 2.2.7.2: nValues counts values, "only equal to nValueReferences if all value
    references point to scalar variables"; every variable here is a scalar, so any other nValues
    is fmi3Error, for getters as for setters; no references is fmi3OK with NULL arrays."""
    f = fmu3("HydraulicArm")
    f.start()
    vr = f.vr["theta"]
    vrs, out = (ctypes.c_uint * 2)(vr, f.vr["time"]), (ctypes.c_double * 3)()
    get = f.slave.dll.fmi3GetFloat64
    get.restype, get.argtypes = ctypes.c_int, None
    instance = ctypes.c_void_p(f.slave.component)
    assert get(instance, vrs, ctypes.c_size_t(2), out, ctypes.c_size_t(3)) == FMI3_ERROR
    assert f.messages[-1] == (FMI3_ERROR, "fmi3GetFloat64: nValues = 3 for 2 value references (every variable of this "
                                          "FMU is a scalar)")
    assert get(instance, vrs, ctypes.c_size_t(2), out, ctypes.c_size_t(2)) == 0 and out[1] == 0.0
    assert get(instance, None, ctypes.c_size_t(0), None, ctypes.c_size_t(0)) == 0


def test_fmi3_other_interfaces_are_refused_at_instantiation(unzipped3):
    """FMI 3.0 2.3.1: fmi3InstantiateModelExchange (ScheduledExecution) "is allowed only if
    modelDescription.xml includes a <ModelExchange> (<ScheduledExecution>) element"; ours have
    CoSimulation only: NULL, and the FMU "must call logMessage with detailed information"."""
    from fmpy.fmi3 import fmi3LogMessageCallback

    unzipped = unzipped3["PIDController"]
    library = ctypes.CDLL(str(unzipped / FMI3_PLATFORM_DIR / "PIDController.so"))
    messages = []
    log = fmi3LogMessageCallback(lambda env, status, category, message: messages.append((status, message.decode())))
    resources = str(unzipped / "resources").encode() + b"/"
    me = library.fmi3InstantiateModelExchange
    me.restype = ctypes.c_void_p
    assert me(b"pid", b"", resources, False, False, None, log) is None
    se = library.fmi3InstantiateScheduledExecution
    se.restype = ctypes.c_void_p
    assert se(b"pid", b"", resources, False, False, None, log, None, None, None) is None
    assert messages == [(FMI3_ERROR, "fmi3InstantiateModelExchange: this FMU supports co-simulation only"),
                        (FMI3_ERROR, "fmi3InstantiateScheduledExecution: this FMU supports co-simulation only")]
