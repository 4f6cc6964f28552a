"""Scenario files: TOML (read with tomllib) describing one closed-loop run; see docs/scenarios.md.

Every key is checked: an unknown key or a wrong type is rejected with an error naming it.
A sub-table [controller.<modelIdentifier>] holds values applied only when that FMU is the
controller, so that one scenario can serve controllers with different parameters.
Values of FMU variables may be numbers, booleans or strings. A plain number is in the unit the
variable declares (its modelDescription's: currents in mA, pressures in Pa); a string
"<number><unit>" ("40mA", "315 bar", "22.5 deg") is converted to that unit when the variable is
known, before the run (core/units.py); its unit is read here already, so that a misspelt one is
refused with the file's name.
"""
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

from orchestrator.core.units import UnitError, in_unit


COMPONENTS = ("trajectory", "controller", "plant")
ALGORITHMS = ("gauss-seidel", "jacobi")
DISTURBANCES = ("none", "step", "pulse", "sine")
RUN_KEYS = ("name", "description", "stop_time", "step", "algorithm", "settle_time", "output_interval")
# The unit of each quantity of [run] and [disturbance]: a plain number is in it, a text
# '<number><unit>' ("10 s", "5ms", "1.5 kN.m") is converted to it (core/units.py).
RUN_UNITS = {"stop_time": "s", "step": "s", "settle_time": "s", "output_interval": "s"}
DISTURBANCE_UNITS = {"start": "s", "duration": "s", "magnitude": "N.m", "frequency": "Hz"}


class ScenarioError(ValueError):
    """A scenario file or value that cannot be used; the message names the key."""


@dataclass
class Disturbance:
    """External torque on the arm (plant.tau_ext), N.m, as a function of time (s)."""

    kind: str = "none"
    start: float = 0.0  # s
    duration: float = math.inf  # s (pulse)
    magnitude: float = 0.0  # N.m
    frequency: float = 0.0  # Hz (sine)

    def torque(self, t: float) -> float:
        if self.kind == "none" or t < self.start:
            return 0.0
        if self.kind == "step":
            return self.magnitude
        if self.kind == "pulse":
            return self.magnitude if t < self.start + self.duration else 0.0
        return self.magnitude * math.sin(2.0 * math.pi * self.frequency * (t - self.start))


@dataclass
class Scenario:
    name: str = "scenario"
    description: str = ""
    stop_time: float = 10.0  # s
    step: float = 0.005  # s, the macro step = the controller period
    algorithm: str = "gauss-seidel"
    settle_time: float = 0.5  # s, metrics "after settle" start here
    output_interval: float = None  # s, a multiple of step: the results keep every n-th step (None: every step)
    fmus: dict = field(default_factory=dict)  # component -> FMU path (absolute after loading)
    parameters: dict = field(default_factory=lambda: {c: {} for c in COMPONENTS})  # component -> {name: value}
    # component -> {modelIdentifier: {name: value}}: applied only when that FMU fills the slot
    model_parameters: dict = field(default_factory=lambda: {c: {} for c in COMPONENTS})
    disturbance: Disturbance = field(default_factory=Disturbance)
    connections: list = field(default_factory=list)  # [("controller.i_valve", "plant.i_valve"), ...]
    source: str = ""  # path of the file it was read from
    run_defaults: list = field(default_factory=list)  # the [run] keys the file did not give (RUN_KEYS)
    # which FMI interface of the plant the master runs (system.INTERFACES); for model-exchange, the
    # relative tolerance of the master's CVode (None: model_exchange.DEFAULT_RELATIVE_TOLERANCE)
    plant_interface: str = "co-simulation"
    plant_tolerance: float = None

    def to_dict(self) -> dict:
        """Plain data for the manifest (paths as strings)."""
        return {
            "name": self.name, "description": self.description, "stop_time": self.stop_time,
            "step": self.step, "algorithm": self.algorithm, "settle_time": self.settle_time,
            **({"output_interval": self.output_interval} if self.output_interval is not None else {}),
            "fmus": {k: str(v) for k, v in self.fmus.items()},
            "parameters": self.parameters,
            "model_parameters": self.model_parameters,
            "disturbance": {f.name: getattr(self.disturbance, f.name) for f in fields(Disturbance)
                            if not math.isinf(getattr(self.disturbance, f.name) if f.name != "kind" else 0.0)},
            "connections": [list(c) for c in self.connections], "source": self.source,
            **({"plant_interface": self.plant_interface, "plant_tolerance": self.plant_tolerance}
               if self.plant_interface != "co-simulation" else {}),
        }


def parse_value(key: str, value):
    """A scenario or --set value: number, bool or string. A string stays as it is: for a Real or
    Integer variable it is '<number><unit>', converted (or refused, naming the unit) once the
    variable is known (simulation.value_in_declared_unit, core/units.py); for a String variable
    it is the text itself, digits and commas included (a Trajectory's ramp_times = "0,1,2")."""
    if isinstance(value, bool) or isinstance(value, (int, float)):
        return value
    if isinstance(value, str):
        return value
    raise ScenarioError(f"{key}: expected a number, boolean or string, got {type(value).__name__}")


def parse_assignment(option: str, item: str, usage: str, error=ScenarioError):
    """'component.name=text' given to a command-line option -> (component, name, text); a
    malformed item raises `error` naming the option, the item and the expected `usage`."""
    key, eq, text = item.partition("=")
    comp, dot, name = key.strip().partition(".")
    if not eq or not dot or not name.strip():
        raise error(f"{option} {item!r}: expected {usage}")
    if comp not in COMPONENTS:
        raise error(f"{option} {item!r}: unknown component {comp!r} (components: {', '.join(COMPONENTS)})")
    return comp, name.strip(), text


def parse_text_value(key: str, text: str):
    """A value typed on the command line: int, float, true/false, else the string (a
    '<number><unit>' one, e.g. 40mA or 20deg, is converted when the variable is set: parse_value)."""
    text = text.strip()
    if text in ("true", "false"):
        return text == "true"
    for convert in (int, float):
        try:
            return convert(text)
        except ValueError:
            pass
    return parse_value(key, text)


def _expect(table: dict, key: str, kinds, where: str):
    value = table[key]
    if isinstance(value, bool) and bool not in kinds:
        raise ScenarioError(f"{where}.{key}: expected {' or '.join(k.__name__ for k in kinds)}, got bool")
    if not isinstance(value, kinds):
        raise ScenarioError(f"{where}.{key}: expected {' or '.join(k.__name__ for k in kinds)}, got {type(value).__name__}")
    return value


def _quantity(table: dict, key: str, unit: str, where: str) -> float:
    """table[key] as a number in `unit`: a number (in that unit) or a text '<number><unit>'."""
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ScenarioError(f"{where}.{key}: expected a number in {unit} or a text with a unit (e.g. \"2.5 {unit}\"), "
                            f"got {type(value).__name__}")
    try:
        return in_unit(f"{where}.{key}", value, unit)
    except UnitError as error:
        raise ScenarioError(str(error)) from None


def _check_keys(table: dict, allowed, where: str):
    for key in table:
        if key not in allowed:
            raise ScenarioError(f"unknown key {where + '.' if where else ''}{key} (allowed: {', '.join(allowed)})")


def scenario_from_dict(data: dict, base_dir: Path = Path("."), source: str = "") -> Scenario:
    _check_keys(data, ("run", "fmus", "disturbance", "connections") + COMPONENTS, "")
    sc = Scenario(source=source)
    run = data.get("run", {})
    if not isinstance(run, dict):
        raise ScenarioError("run: expected a table")
    _check_keys(run, RUN_KEYS, "run")
    sc.run_defaults = [key for key in RUN_KEYS if key not in run]
    for key in ("name", "description", "algorithm"):
        if key in run:
            setattr(sc, key, _expect(run, key, (str,), "run"))
    for key, unit in RUN_UNITS.items():
        if key in run:
            value = _quantity(run, key, unit, "run")
            if not (math.isfinite(value) and (value > 0 or key == "settle_time" and value >= 0)):
                raise ScenarioError(f"run.{key}: {value!r} must be a positive finite number")
            setattr(sc, key, value)
    if sc.algorithm not in ALGORITHMS:
        raise ScenarioError(f"run.algorithm: {sc.algorithm!r} is not one of {', '.join(ALGORITHMS)}")
    fmus = data.get("fmus", {})
    if not isinstance(fmus, dict):
        raise ScenarioError("fmus: expected a table")
    _check_keys(fmus, COMPONENTS, "fmus")
    for comp in fmus:
        path = Path(_expect(fmus, comp, (str,), "fmus"))
        sc.fmus[comp] = path if path.is_absolute() else (base_dir / path)
    for comp in COMPONENTS:
        table = data.get(comp, {})
        if not isinstance(table, dict):
            raise ScenarioError(f"{comp}: expected a table of variable values")
        for key, value in table.items():
            if isinstance(value, dict):  # [controller.PIDController]: for that model only
                sc.model_parameters[comp][key] = {k: parse_value(f"{comp}.{key}.{k}", v) for k, v in value.items()}
            else:
                sc.parameters[comp][key] = parse_value(f"{comp}.{key}", value)
    dist = data.get("disturbance", {})
    if not isinstance(dist, dict):
        raise ScenarioError("disturbance: expected a table")
    _check_keys(dist, ("type", "start", "duration", "magnitude", "frequency"), "disturbance")
    if "type" in dist:
        sc.disturbance.kind = _expect(dist, "type", (str,), "disturbance")
        if sc.disturbance.kind not in DISTURBANCES:
            raise ScenarioError(f"disturbance.type: {sc.disturbance.kind!r} is not one of {', '.join(DISTURBANCES)}")
    for key, unit in DISTURBANCE_UNITS.items():
        if key in dist:
            setattr(sc.disturbance, key, _quantity(dist, key, unit, "disturbance"))
    conns = data.get("connections", [])
    if not isinstance(conns, list):
        raise ScenarioError("connections: expected an array of tables [[connections]]")
    for n, conn in enumerate(conns):
        where = f"connections[{n}]"
        if not isinstance(conn, dict):
            raise ScenarioError(f"{where}: expected a table with 'from' and 'to'")
        _check_keys(conn, ("from", "to"), where)
        for key in ("from", "to"):
            if key not in conn:
                raise ScenarioError(f"{where}.{key}: missing")
            text = _expect(conn, key, (str,), where)
            comp, _, var = text.partition(".")
            if comp not in COMPONENTS or not var:
                raise ScenarioError(f"{where}.{key}: {text!r} must be component.variable with component one of {', '.join(COMPONENTS)}")
        sc.connections.append((conn["from"], conn["to"]))
    if sc.step > sc.stop_time:
        raise ScenarioError(f"run.step: {sc.step!r} s is longer than run.stop_time {sc.stop_time!r} s")
    if sc.output_interval is not None:
        try:
            output_every(sc.output_interval, sc.step)
        except ScenarioError as error:
            raise ScenarioError(f"run.{error}") from None
    return sc


def output_every(output_interval, step: float) -> int:
    """The number of steps between two kept rows for an output interval (s) that must be a
    whole multiple of the step (s); None keeps every step."""
    if output_interval is None:
        return 1
    if isinstance(output_interval, bool) or not isinstance(output_interval, (int, float)) or \
            not (math.isfinite(output_interval) and output_interval > 0):
        raise ScenarioError(f"output_interval: {output_interval!r} must be a positive number of seconds")
    every = round(output_interval / step)
    if every < 1 or abs(every * step - output_interval) > 1e-9 * output_interval:
        raise ScenarioError(f"output_interval: {output_interval!r} s is not a whole multiple of the step {step!r} s")
    return int(every)


def load_scenario(path) -> Scenario:
    """Read and check a scenario file; raises ScenarioError naming the file and the key."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"scenario file not found: {path}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(f"{path}: not valid TOML: {error}") from None
    try:
        scenario = scenario_from_dict(data, path.parent, str(path))
    except ScenarioError as error:
        raise ScenarioError(f"{path}: {error}") from None
    if scenario.name == "scenario":
        scenario.name = path.stem
    return scenario
