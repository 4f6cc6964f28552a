"""One closed-loop run, read straight: scenario -> system of FMUs -> stepping loop -> result.

Python API: `simulate(...)` returns a SimulationRun whose `result` is a numpy structured array
like fmpy's simulate_fmu (a 'time' field plus 'component.variable' fields), so that
fmpy.util.plot_result and write_csv work on it.
"""
import logging
import math
import os
import platform
from dataclasses import dataclass, field
from pathlib import Path

from fmpy.fmi1 import FMICallException

from orchestrator.core.algorithm import run_fixed_step
from orchestrator.core.file_cache import hold_fmus
from orchestrator.core.metrics import pressure_limits
from orchestrator.core.model_exchange import DEFAULT_RELATIVE_TOLERANCE, ModelExchangeIntegrator
from orchestrator.core.recorder import RecordingTooLarge, check_recording_fits
from orchestrator.core.scenario import ALGORITHMS, COMPONENTS, Scenario, ScenarioError, load_scenario, output_every
from orchestrator.core.ssp_scenario import load_ssp_scenario
from orchestrator.core.system import (INTERFACES, Component, SystemConfigError, check_all_inputs_fed, check_connections,
                                      default_connections, value_type)
from orchestrator.core.units import UnitError, in_declared_unit

DEFAULT_FMU_FILES = {"trajectory": "Trajectory.fmu", "controller": "SlidingModeController.fmu", "plant": "HydraulicArm.fmu"}
# The plant's Model Exchange build is a sibling FMU of the same model (docs/interop.md, "Model Exchange").
DEFAULT_MODEL_EXCHANGE_PLANT = "HydraulicArmME.fmu"
REPO_FMU_DIR = Path(__file__).resolve().parents[2] / "fmus"
_LOG = logging.getLogger("hydroarm.run")


class RunError(RuntimeError):
    """The run could not start or stopped early; the message is meant for the user."""


@dataclass
class SimulationRun:
    scenario: Scenario
    result: object  # numpy structured array
    complete: bool
    message: str
    fmus: dict = field(default_factory=dict)  # component -> {path, sha256, guid, modelIdentifier}
    parameters: dict = field(default_factory=dict)  # component -> {name: value actually used}
    connections: list = field(default_factory=list)
    interrupted: bool = False  # stopped by Ctrl-C: incomplete, with the rows up to that step
    metrics: dict = None  # core/metrics.py's metrics from every step (None: the signals are missing)
    output_interval: float = None  # s between two rows of result (and its last row); metrics see every step
    # what the run took by default: {"run": {key: value} of [run] keys not given, component:
    # {name: value} of the FMU parameters neither the scenario nor --set gave}
    defaults: dict = field(default_factory=dict)
    # component -> {name: {"start": value, "in_force": value}}: the parameters whose value after
    # initialization is not the one the run set (or, not set, the declared start): the FMU
    # resolved them itself (a gain left at 0 to its rule's, a preset's structure)
    resolved: dict = field(default_factory=dict)
    # a Model Exchange plant: its integrator's tolerance and counts (steps, restarts, state, time
    # and step events, right-hand-side calls); None for a co-simulation plant
    plant_integration: dict = None


def default_fmu_dir() -> Path:
    """$HYDROARM_FMU_DIR, else ./fmus if it exists, else the repository's fmus/ folder."""
    env = os.environ.get("HYDROARM_FMU_DIR")
    if env:
        return Path(env)
    local = Path("fmus")
    return local if local.is_dir() else REPO_FMU_DIR


def package_versions() -> dict:
    """{package: version or None} for a run's manifest. importlib.metadata is imported here, not at
    the top: it is a fifth of the orchestrator's import time, and a run that writes no manifest
    (simulate() itself) should not pay it."""
    from importlib import metadata

    versions = {"python": platform.python_version()}
    for name in ("hydroarm", "fmpy", "pythonfmu", "numpy", "matplotlib", "dask", "distributed"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def _co_simulation_description(path):
    """The model description of a co-simulation FMU file, None if it is not a readable one."""
    md = _fmu_description(path)
    return md if md is not None and md.coSimulation is not None else None


def _fmu_description(path):
    """The model description of an FMU file, None if it is not a readable one."""
    from fmpy import read_model_description

    try:
        return read_model_description(str(path), validate=False)
    except Exception:  # fmpy raises plain Exceptions for broken archives/XML
        return None


def _model_identifiers(md) -> list:
    """The modelIdentifiers of an FMU's interfaces (co-simulation first; one if they agree)."""
    return list(dict.fromkeys(e.modelIdentifier for e in (md.coSimulation, md.modelExchange) if e is not None))


def model_identifier(path) -> str | None:
    """The co-simulation modelIdentifier of an FMU file, None if it is not a readable one."""
    md = _co_simulation_description(path)
    return md.coSimulation.modelIdentifier if md is not None else None


# The variable that makes an FMU one for a slot, by the controller interface's names
# (docs/controller-interface.md): a controller outputs i_valve, the plant takes it, the trajectory
# outputs theta_ref. An FMU with none of them (another tool's names, wired by [[connections]])
# may fill any slot.
SLOT_MARKS = {"trajectory": ("output", "theta_ref"), "controller": ("output", "i_valve"), "plant": ("input", "i_valve")}


def _slots_for(md, path: Path, sc: Scenario) -> set:
    """The slots the FMU (model description md, file path) can fill: those it fills now, and
    those its variables mark it for (SLOT_MARKS; every slot if none does)."""
    variables = {(v.causality, v.name) for v in md.modelVariables}
    marked = {comp for comp, mark in SLOT_MARKS.items() if mark in variables} or set(COMPONENTS)
    return marked | {comp for comp, in_slot in sc.fmus.items() if Path(in_slot) == path}


def check_model_tables(sc: Scenario, fmu_dir: Path, reachable=()) -> None:
    """ScenarioError for a [component.<modelIdentifier>] table of the scenario that no FMU it can
    reach has (its slots' FMUs, `reachable`'s, those of the FMU folder), or only FMUs that cannot
    fill that component's slot ([plant.SlidingModeController]): such a table would never apply.
    The message names the modelIdentifiers it can reach, or the slot's FMU."""
    tables = [(comp, name) for comp in COMPONENTS for name in sc.model_parameters[comp]]
    if not tables:
        return
    paths = dict.fromkeys([*map(Path, sc.fmus.values()), *map(Path, reachable), *sorted(Path(fmu_dir).glob("*.fmu"))])
    known = {}  # modelIdentifier -> its settable names (the first FMU found with it)
    slots = {}  # modelIdentifier -> the slots an FMU with it can fill
    for path in (p for p in paths if p.is_file()):
        md = _fmu_description(path)
        for identifier in _model_identifiers(md) if md is not None else ():
            known.setdefault(identifier, {v.name for v in md.modelVariables if v.causality in ("parameter", "input")})
            slots.setdefault(identifier, set()).update(_slots_for(md, path, sc))
    where = f"{sc.source}: " if sc.source else ""
    for comp, name in tables:
        if name not in known:
            raise ScenarioError(f"{where}[{comp}.{name}]: no FMU this scenario can reach has the modelIdentifier {name!r}, "
                                f"so its values would never apply; the FMUs it can reach (its slots, the command line's "
                                f"and {fmu_dir}) are: {', '.join(sorted(known)) or 'none'}")
        if comp not in slots[name]:
            in_slot = model_identifier(sc.fmus[comp]) or "no readable FMU"
            raise ScenarioError(f"{where}[{comp}.{name}]: {name} is an FMU for the {' or '.join(sorted(slots[name]))} slot, "
                                f"not the {comp}, so its values would never apply; the {comp} slot holds {in_slot} "
                                f"({sc.fmus[comp]}): values for it go in [{comp}] or [{comp}.{in_slot}]")
        # A table of an FMU not in its slot now would be read only when it is: its names are
        # checked here, so a misspelt one is not silently carried until then.
        unknown = sorted(set(sc.model_parameters[comp][name]) - known[name])
        if unknown:
            raise ScenarioError(f"{where}[{comp}.{name}]: {name} has no parameter or input named "
                                f"{', '.join(map(repr, unknown))}")


def resolve_scenario(scenario, fmus=None, overrides=None, algorithm=None, stop_time=None, fmu_dir=None,
                     output_interval=None, reachable=(), plant_interface=None, plant_tolerance=None) -> Scenario:
    """The scenario (object or path) with command-line choices applied and FMU paths resolved.
    A scenario read from a file has its model tables checked (check_model_tables; reachable:
    more FMU files the command puts in a slot, e.g. compare's controllers). plant_interface,
    plant_tolerance: see simulate()."""
    if isinstance(scenario, Scenario):
        sc = scenario
    elif str(scenario).endswith(".ssp"):
        sc = load_ssp_scenario(scenario)
    else:
        sc = load_scenario(scenario)
    fmu_dir = Path(fmu_dir) if fmu_dir else default_fmu_dir()
    set_plant_interface(sc, plant_interface, plant_tolerance)
    for comp in COMPONENTS:
        if fmus and fmus.get(comp):
            sc.fmus[comp] = Path(fmus[comp])
        elif comp not in sc.fmus:
            exchange = comp == "plant" and sc.plant_interface == "model-exchange"
            sc.fmus[comp] = fmu_dir / (DEFAULT_MODEL_EXCHANGE_PLANT if exchange else DEFAULT_FMU_FILES[comp])
    if not isinstance(scenario, Scenario):
        check_model_tables(sc, fmu_dir, reachable)
    for comp, values in (overrides or {}).items():
        if comp not in COMPONENTS:
            raise ScenarioError(f"unknown component {comp!r} (components: {', '.join(COMPONENTS)})")
        sc.parameters[comp].update(values)
        for table in sc.model_parameters[comp].values():  # the command line overrides the file, model tables too
            for name in values:
                table.pop(name, None)
    if algorithm:
        if algorithm not in ALGORITHMS:
            raise ScenarioError(f"algorithm {algorithm!r} is not one of {', '.join(ALGORITHMS)}")
        sc.algorithm = algorithm
    if stop_time is not None:
        if not (stop_time > 0 and math.isfinite(stop_time)):
            raise ScenarioError(f"stop time {stop_time!r} must be a positive finite number of seconds")
        sc.stop_time = float(stop_time)
    if output_interval is not None:
        output_every(output_interval, sc.step)  # a ScenarioError naming it if it is not a multiple
        sc.output_interval = float(output_interval)
    given = {"algorithm": algorithm, "stop_time": stop_time, "output_interval": output_interval}
    sc.run_defaults = [key for key in sc.run_defaults if given.get(key) is None]
    if not isinstance(scenario, Scenario):
        _warn_of_missing_tables(sc)
    return sc


def set_plant_interface(sc: Scenario, interface=None, tolerance=None) -> None:
    """sc.plant_interface and sc.plant_tolerance from the caller's choice (None: leave as is);
    ScenarioError for an unknown interface, a tolerance that is not a positive number below 1, or
    a tolerance without model-exchange (co-simulation's plant has its own, plant.rtol)."""
    if interface is not None:
        if interface not in INTERFACES:
            raise ScenarioError(f"plant interface {interface!r} is not one of {', '.join(INTERFACES)}")
        sc.plant_interface = interface
    if tolerance is not None:
        if isinstance(tolerance, bool) or not (0 < tolerance < 1):
            raise ScenarioError(f"plant tolerance {tolerance!r} must be a relative tolerance, a number in (0, 1)")
        if sc.plant_interface != "model-exchange":
            raise ScenarioError("a plant tolerance is the model-exchange master's CVode tolerance: give it with "
                                "plant interface model-exchange (a co-simulation plant integrates itself: plant.rtol)")
        sc.plant_tolerance = float(tolerance)


def _warn_of_missing_tables(sc: Scenario) -> None:
    """A warning if the scenario (and --set) gives the trajectory no value at all: the run then
    follows the reference its FMU makes by default, which a reader of the file cannot see (the
    manifest lists every default under "defaults"). The plant's and the controller's defaults
    are the nominal plant and the documented controller, which the shipped scenarios rely on."""
    for comp in ("trajectory",):
        if not sc.parameters[comp] and not sc.model_parameters[comp]:
            _LOG.warning("%s gives no [%s] values: %s runs with its own defaults (listed in the run's manifest.json "
                         "under \"defaults\"; docs/scenarios.md, \"Defaults\")",
                         sc.source or sc.name, comp, Path(sc.fmus[comp]).name)


def load_system(sc: Scenario):
    """(components by name, checked connections) of a resolved scenario; nothing instantiated."""
    components = {name: Component.load(name, Path(sc.fmus[name]), sc.plant_interface if name == "plant" else "co-simulation")
                  for name in COMPONENTS}
    connections = default_connections(components, sc.connections)
    check_connections(components, connections)
    return components, connections


def defaults_taken(sc: Scenario, values: dict, parameters: dict) -> dict:
    """{"run": {key: value}, component: {name: value}}: the [run] keys the scenario left at their
    defaults (docs/scenarios.md) and each FMU's parameters that nothing set (their values as the
    FMU reports them after initialization)."""
    run = {key: getattr(sc, key) for key in sc.run_defaults}
    return {"run": run, **{comp: {name: value for name, value in parameters[comp].items() if name not in values[comp]}
                            for comp in COMPONENTS}}


def _declared_start(variable):
    """A variable's declared start value as a Python value of its type (None if it has none)."""
    start, kind = variable.start, value_type(variable)
    if start is None or not isinstance(start, str):
        return start
    if kind == "Real":
        return float(start)
    if kind == "Integer":
        return int(start)
    if kind == "Boolean":
        return start in ("true", "1")
    return start


def resolved_at_initialization(components: dict, values: dict, parameters: dict) -> dict:
    """{component: {name: {"start": value, "in_force": value}}} of the parameters that an FMU
    reports after initialization with another value than it started from (the value the run set,
    else the declared start): those it resolved itself, e.g. the PID's Kp = 0 under gain_rule =
    model reads the rule's gain (docs/controller-interface.md), so the manifest says what ran."""
    resolved = {}
    for comp in COMPONENTS:
        variables = components[comp].variables
        for name, in_force in parameters[comp].items():
            start = values[comp][name] if name in values[comp] else _declared_start(variables[name])
            if start is not None and start != in_force and not (isinstance(start, float) and isinstance(in_force, float)
                                                                 and math.isclose(start, in_force, rel_tol=1e-15)):
                resolved.setdefault(comp, {})[name] = {"start": start, "in_force": in_force}
    return resolved


def check_timing_fits_algorithm(timing, algorithm: str) -> None:
    """ScenarioError for a controller whose timing (the controller interface's parameter, as the
    FMU reports it after initialization: the timing in force) its master cannot serve:
    same_instant under Jacobi (docs/controller-interface.md, "Timing")."""
    if timing == "same_instant" and algorithm == "jacobi":
        raise ScenarioError("controller timing = same_instant needs algorithm = gauss-seidel: a Jacobi master reads "
                            "i_valve before it sets the inputs of t_k, so the current held over [t_k, t_k+1) is the "
                            "one of t_k-1 and the loop diverges (use gauss-seidel, or timing = predictive)")


def start_values(sc: Scenario, components: dict) -> dict:
    """{component: {name: value}} that a run (or an export) sets before initialization: the
    scenario's values, with those of its [component.<modelIdentifier>] table for the FMU in the
    slot over them; a value with a unit ('40mA') converted to the unit its variable declares
    (core/units.py); controller.Tc the step unless given. Raises SystemConfigError for a name the
    FMU does not have, ScenarioError for a unit that does not fit or a Tc that is not the step."""
    values = {}
    for comp in COMPONENTS:
        component = components[comp]
        model = component.model_identifier
        values[comp] = {name: value_in_declared_unit(component, name, value)
                        for name, value in {**sc.parameters[comp], **sc.model_parameters[comp].get(model, {})}.items()}
    if "Tc" in components["controller"].variables:
        Tc = values["controller"].setdefault("Tc", sc.step)
        if isinstance(Tc, (bool, str)) or abs(float(Tc) - sc.step) > 1e-12 * sc.step:
            raise ScenarioError(f"controller.Tc = {Tc!r} s differs from the run's step {sc.step!r} s")
    return values


def _initialize(c: Component, values: dict, stop_time: float, tolerance=None) -> None:
    """Set an instantiated component's start values and initialize it for a run from 0 to
    stop_time s; RunError with the FMU's message if it refuses. A Model Exchange component gets
    its integrator (core/model_exchange.py) at relative tolerance `tolerance` (None: the
    default), which the FMU is told in fmi2SetupExperiment too."""
    exchange = c.interface == "model-exchange"
    tolerance = (DEFAULT_RELATIVE_TOLERANCE if tolerance is None else tolerance) if exchange else None
    c.slave.setupExperiment(tolerance=tolerance, startTime=0.0, stopTime=stop_time)
    try:
        c.set_start_values(values)
        c.slave.enterInitializationMode()
        c.slave.exitInitializationMode()
    except FMICallException as error:
        raise RunError(f"{c.name} ({c.path.name}) rejected its initialization: {c.last_error or error}") from None
    if exchange:
        c.integrator = ModelExchangeIntegrator(c, 0.0, tolerance)


def check_controller_timing(sc: Scenario, components: dict, values: dict, algorithm: str) -> None:
    """check_timing_fits_algorithm for the controller of an export (export-ssp, export-fmu) that
    a master of `algorithm` will run: the timing in force is what the controller reports after
    initialization with the scenario's values (a law may fix it: the SMC's preset = paper), so it
    is initialized here alone, then freed. The export is then refused with simulate's message
    instead of writing a pairing that simulate refuses."""
    c = components["controller"]
    if algorithm != "jacobi" or "timing" not in c.variables:
        return
    try:
        c.instantiate("controller")
    except Exception as error:
        raise RunError(f"controller: {c.path} could not be instantiated ({error}); see the FMU log above") from None
    try:
        _initialize(c, values["controller"], sc.stop_time)
        timing = c.start_values().get("timing")
    finally:
        c.free()
    check_timing_fits_algorithm(timing, algorithm)


def value_in_declared_unit(component: Component, name: str, value):
    """value, or for a text value ('40mA') of a Real or Integer variable its number in the
    variable's declared unit; ScenarioError if the unit does not fit (core/units.py)."""
    variable = component.variable(name, "parameter or input")
    if not isinstance(value, str) or value_type(variable) not in ("Real", "Integer"):
        return value
    try:
        return in_declared_unit(f"{component.name}.{name}", value, variable, component.model_description)
    except UnitError as error:
        raise ScenarioError(str(error)) from None


def simulate(scenario, fmus=None, overrides=None, algorithm=None, stop_time=None, fmu_dir=None,
             progress=None, output_interval=None, results_file=None, reachable=(), interrupt=None, plant_interface=None,
             plant_tolerance=None) -> SimulationRun:
    """Run a scenario (a Scenario or a path to its TOML file).

    fmus: {component: path} replacing the scenario's FMUs; overrides: {component: {name: value}}
    applied over the scenario's values. output_interval (s, a multiple of the step; default the
    scenario's [run] output_interval, else every step): the result keeps a row every that many
    seconds and the last one; run.metrics are computed from every step whatever it is.
    results_file: stream the rows to this file (float64 rows, the result a read-only memmap of
    it) instead of keeping them in memory. reachable: FMU files the caller may put in a slot in
    other runs (resolve_scenario). interrupt: an InterruptFlag that the stepping loop installs
    and leaves installed for the caller to restore (algorithm.run_fixed_step): a Ctrl-C from
    the loop's start on is then never raised here, and one after the last step waits for the
    caller (results.run_into_folder holds it until the run folder is complete). plant_interface:
    "co-simulation" (default) or "model-exchange": the plant FMU's Model Exchange interface,
    integrated by the master's CVode between communication points (core/model_exchange.py) with
    relative tolerance plant_tolerance (default model_exchange.DEFAULT_RELATIVE_TOLERANCE, 1e-8).
    Raises ScenarioError / SystemConfigError / RunError
    before the run starts (a RunError too if the rows would not fit in memory or on the disk); a
    run that stops early returns complete=False with the rows recorded so far, and Ctrl-C
    (SIGINT, main thread) during the stepping loop stops it so too, with interrupted=True.
    """
    sc = resolve_scenario(scenario, fmus, overrides, algorithm, stop_time, fmu_dir, output_interval, reachable,
                          plant_interface, plant_tolerance)
    every = output_every(sc.output_interval, sc.step)
    with hold_fmus():  # a bounded FMU store (a Dask worker's) keeps this run's FMUs until it ends
        return _simulate(sc, every, progress, results_file, interrupt)


def _simulate(sc: Scenario, every: int, progress, results_file, interrupt) -> SimulationRun:
    components, connections = load_system(sc)
    drivers = []
    if "tau_ext" in components["plant"].variables and not any(t == "plant.tau_ext" for _, t in connections):
        drivers.append(("plant", "tau_ext", sc.disturbance.torque))
    elif sc.disturbance.kind != "none":
        raise ScenarioError("disturbance given but plant.tau_ext is missing or already connected")
    check_all_inputs_fed(components, connections, [f"{comp}.{var}" for comp, var, _ in drivers])
    values = start_values(sc, components)
    n_columns = 1 + len(drivers) + sum(v.type == "Real" for c in components.values() for v in c.outputs)
    try:  # before anything is instantiated or allocated
        check_recording_fits(int(round(sc.stop_time / sc.step)), sc.step, every, n_columns, results_file)
    except RecordingTooLarge as error:
        raise RunError(f"stop time {sc.stop_time:g} s: {error}") from None
    started = []
    try:
        for comp in COMPONENTS:
            c = components[comp]
            try:
                c.instantiate(comp)
            except Exception as error:
                raise RunError(f"{comp}: {c.path} could not be instantiated ({error}); see the FMU log above") from None
            started.append(c)
            _initialize(c, values[comp], sc.stop_time, sc.plant_tolerance)
        parameters = {comp: components[comp].start_values() for comp in COMPONENTS}
        check_timing_fits_algorithm(parameters["controller"].get("timing"), sc.algorithm)
        defaults = defaults_taken(sc, values, parameters)
        resolved = resolved_at_initialization(components, values, parameters)
        _LOG.info("defaults taken: %s", "; ".join(f"{part}: " + ", ".join(f"{k} = {v!r}" for k, v in taken.items())
                                                    for part, taken in defaults.items() if taken))
        outcome = run_fixed_step([components[c] for c in COMPONENTS], connections, sc.stop_time, sc.step,
                                 sc.algorithm, 0.0, drivers, progress, every, results_file, sc.settle_time,
                                 pressure_limits(parameters["plant"]), interrupt)
    finally:
        for c in started:
            c.free()
    integrator = components["plant"].integrator
    integration = (None if integrator is None else
                   {"relative_tolerance": integrator.relative_tolerance, **integrator.counts, "rhs_calls": integrator.rhs_calls})
    fmu_info = {comp: {"path": str(c.path.resolve()), "sha256": c.sha256, "guid": c.model_description.guid,
                       "modelIdentifier": c.model_identifier, **({"interface": c.interface} if c.interface != "co-simulation" else {})}
                for comp, c in components.items()}
    return SimulationRun(sc, outcome.result, outcome.complete, outcome.message, fmu_info, parameters,
                         [list(c) for c in connections], outcome.interrupted, outcome.metrics, every * sc.step,
                         defaults, resolved, integration)


def start_component(c: Component, values: dict, stop_time: float, tolerance=None) -> None:
    """Instantiate c alone (instance name: its component name) and initialise it (_initialize);
    freed again if that fails. RunError naming the component."""
    try:
        c.instantiate(c.name)
    except Exception as error:
        raise RunError(f"{c.name}: {c.path} could not be instantiated ({error}); see the FMU log above") from None
    try:
        _initialize(c, values, stop_time, tolerance)
    except BaseException:  # the FMU's refusal, a value of the wrong type, Ctrl-C: nothing left instantiated
        c.free()
        raise


def metrics_of(run: SimulationRun) -> dict:
    """The run's metrics: run.metrics (core/metrics.py's, from every step), else compute_metrics
    over run.result (a system without the signals they need: it raises naming one), {} for a run
    that recorded nothing."""
    if run.metrics is not None:
        return run.metrics
    from orchestrator.core.metrics import compute_metrics

    return (compute_metrics(run.result, run.scenario.settle_time, **pressure_limits(run.parameters.get("plant", {})))
            if len(run.result) else {})


__all__ = ["simulate", "metrics_of", "SimulationRun", "RunError", "ScenarioError", "SystemConfigError", "resolve_scenario"]
