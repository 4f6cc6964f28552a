"""A scenario read from an SSP 1.0 package (`hydroarm simulate X.ssp`): a scenario is a TOML file
(scenario.py) or an SSP package, as exchange/ssp.py writes it (the format is described there).

The SSP namespaces and names live here, shared with the writer in exchange/ssp.py.
"""
import hashlib
import shutil
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from orchestrator.core.file_cache import process_folder
from orchestrator.core.scenario import COMPONENTS, Scenario, ScenarioError
from orchestrator.core.units import BASE_DIMENSIONS, Dimension, in_base_units

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
HYDROARM_NS = "https://hydroarm.invalid/SSP/RunAnnotation"
OSP_ANNOTATION = "com.opensimulationplatform"
HYDROARM_ANNOTATION = "org.hydroarm.run"
PARAMETER_SET = "scenario"
SSD_NAME = "SystemStructure.ssd"
PREFIXES = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS, "osp": OSP_NS, "hydroarm": HYDROARM_NS}
for _prefix, _uri in PREFIXES.items():
    ET.register_namespace(_prefix, _uri)

_EXTRACTED = {}  # sha256 of the .ssp -> folder it was extracted to (once per process, in its folder)


def qualified(prefix: str, tag: str) -> str:
    return f"{{{PREFIXES[prefix]}}}{tag}"



def extracted_ssp(path) -> Path:
    """The folder an .ssp is extracted to (once per process, keyed by its sha256)."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"SSP file not found: {path}")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    owned = process_folder().path
    if digest not in _EXTRACTED or _EXTRACTED[digest].parent != owned:  # a forked child's own, not its parent's
        folder = owned / f"ssp-{digest}"  # removed with the process's folder (file_cache.py)
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir()
        try:
            with zipfile.ZipFile(path) as archive:
                for member in archive.namelist():
                    target = (folder / member).resolve()
                    if folder.resolve() not in target.parents and target != folder.resolve():
                        raise ScenarioError(f"{path}: unsafe member name {member!r}")
                archive.extractall(folder)
        except zipfile.BadZipFile:
            shutil.rmtree(folder, ignore_errors=True)
            raise ScenarioError(f"{path}: not an SSP package (not a zip file)") from None
        _EXTRACTED[digest] = folder
    return _EXTRACTED[digest]


def _unit_definitions(holder: ET.Element, units_tag: str) -> dict:
    """{unit name: Dimension} of the ssc:Unit elements (with an ssc:BaseUnit) under holder's
    <units_tag> (ssd:Units of the package, ssv:Units of a parameter set)."""
    units = holder.find(units_tag)
    definitions = {}
    for unit in ([] if units is None else units.findall(qualified("ssc", "Unit"))):
        base = unit.find(qualified("ssc", "BaseUnit"))
        if unit.get("name") and base is not None:
            definitions[unit.get("name")] = Dimension.of({k: int(base.get(k, "0")) for k in BASE_DIMENSIONS},
                                                        float(base.get("factor", "1")), float(base.get("offset", "0")))
    return definitions


def _parse_value(node: ET.Element, where: str, units: dict):
    """The value of an ssv:Parameter. A Real with a unit attribute becomes the text '<value>
    <unit>' (in its base units if the package defines the unit, `units`), converted to the
    variable's declared unit, or refused naming both, once the FMU is known (core/units.py),
    as a TOML scenario's '22 kg' is."""
    for child in node:
        kind = child.tag.rpartition("}")[2]
        text = child.get("value")
        if text is None:
            continue
        if kind == "Real":
            unit = child.get("unit")
            if not unit:
                return float(text)
            return in_base_units(float(text), units[unit]) if unit in units else f"{float(text)!r} {unit}"
        if kind == "Integer":
            return int(text)
        if kind == "Boolean":
            return text.strip().lower() in ("true", "1")
        if kind == "String":
            return text
        raise ScenarioError(f"{where}: parameter type {kind} is not supported")
    raise ScenarioError(f"{where}: parameter without a value")


def _parameter_set_values(pset: ET.Element, where: str, units: dict) -> dict:
    units = {**units, **_unit_definitions(pset, qualified("ssv", "Units"))}
    values = {}
    params = pset.find(qualified("ssv", "Parameters"))
    for param in ([] if params is None else params.findall(qualified("ssv", "Parameter"))):
        name = param.get("name")
        values[name] = _parse_value(param, f"{where}.{name}", units)
    return values


def load_ssp_scenario(path) -> Scenario:
    """A Scenario from an SSP package: components named trajectory/controller/plant, their
    parameter bindings (inline or .ssv, the set named 'scenario' or the first), the connections,
    DefaultExperiment stop time and the step (hydroarm or OSP annotation, else the controller's
    Tc binding, else the default)."""
    path = Path(path)
    folder = extracted_ssp(path)
    ssd_path = folder / SSD_NAME
    if not ssd_path.is_file():
        raise ScenarioError(f"{path}: no {SSD_NAME} in the package")
    try:
        root = ET.parse(ssd_path).getroot()
    except ET.ParseError as error:
        raise ScenarioError(f"{path}: {SSD_NAME} is not valid XML: {error}") from None
    if root.tag != qualified("ssd", "SystemStructureDescription"):
        raise ScenarioError(f"{path}: {SSD_NAME} is not an SSP 1.0 SystemStructureDescription")
    sc = Scenario(name=root.get("name") or path.stem, source=str(path))
    units = _unit_definitions(root, qualified("ssd", "Units"))
    system = root.find(qualified("ssd", "System"))
    if system is None:
        raise ScenarioError(f"{path}: no ssd:System")
    found = {}
    elements = system.find(qualified("ssd", "Elements"))
    for element in ([] if elements is None else elements.findall(qualified("ssd", "Component"))):
        found[element.get("name")] = element
    missing = [c for c in COMPONENTS if c not in found]
    if missing:
        raise ScenarioError(f"{path}: the system must have components named {', '.join(COMPONENTS)}; "
                            f"missing {', '.join(missing)} (found {', '.join(map(str, found)) or 'none'})")
    extra = [name for name in found if name not in COMPONENTS]
    if extra:
        raise ScenarioError(f"{path}: unexpected component(s) {', '.join(extra)} (hydroarm runs exactly {', '.join(COMPONENTS)})")
    for comp in COMPONENTS:
        element = found[comp]
        source = element.get("source", "")
        fmu = (folder / source).resolve()
        if not fmu.is_file():
            raise ScenarioError(f"{path}: component {comp}: source {source!r} is not in the package")
        sc.fmus[comp] = fmu
        values, sets = {}, []
        bindings = element.find(qualified("ssd", "ParameterBindings"))
        for binding in ([] if bindings is None else bindings.findall(qualified("ssd", "ParameterBinding"))):
            if binding.get("source"):
                ssv = (ssd_path.parent / binding.get("source")).resolve()
                if not ssv.is_file():
                    raise ScenarioError(f"{path}: component {comp}: parameter file {binding.get('source')!r} is missing")
                pset = ET.parse(ssv).getroot()
            else:
                holder = binding.find(qualified("ssd", "ParameterValues"))
                pset = None if holder is None else holder.find(qualified("ssv", "ParameterSet"))
            if pset is not None:
                sets.append(pset)
        chosen = [s for s in sets if s.get("name") == PARAMETER_SET] or sets[:1]
        for pset in chosen:
            values.update(_parameter_set_values(pset, f"{path}: {comp}", units))
        sc.parameters[comp] = values
    conns = system.find(qualified("ssd", "Connections"))
    for conn in ([] if conns is None else conns.findall(qualified("ssd", "Connection"))):
        start, end = conn.get("startElement"), conn.get("endElement")
        if start not in COMPONENTS or end not in COMPONENTS:
            raise ScenarioError(f"{path}: connection {start}.{conn.get('startConnector')} -> "
                                f"{end}.{conn.get('endConnector')} is not between two components")
        if any(child.tag.rpartition("}")[2] not in ("Annotations", "ConnectionGeometry") for child in conn):
            raise ScenarioError(f"{path}: connection {start}.{conn.get('startConnector')}: transformations are not supported")
        sc.connections.append((f"{start}.{conn.get('startConnector')}", f"{end}.{conn.get('endConnector')}"))
    step = None
    experiment = root.find(qualified("ssd", "DefaultExperiment"))
    if experiment is not None:
        start_time = float(experiment.get("startTime", "0"))
        if start_time != 0.0:
            raise ScenarioError(f"{path}: DefaultExperiment startTime {start_time} is not 0 (hydroarm runs start at 0)")
        if experiment.get("stopTime"):
            sc.stop_time = float(experiment.get("stopTime"))
        run = experiment.find(f"{qualified('ssd', 'Annotations')}/{qualified('ssc', 'Annotation')}/{qualified('hydroarm', 'Run')}")
        if run is not None:
            step = float(run.get("step")) if run.get("step") else None
            sc.algorithm = run.get("algorithm", sc.algorithm)
            sc.settle_time = float(run.get("settle_time", sc.settle_time))
            sc.description = run.get("description", "")
        fixed = experiment.find(f"{qualified('ssd', 'Annotations')}/{qualified('ssc', 'Annotation')}/{qualified('osp', 'Algorithm')}/"
                                f"{qualified('osp', 'FixedStepAlgorithm')}")
        if step is None and fixed is not None:
            step = float(fixed.get("baseStepSize"))
    if step is None and isinstance(sc.parameters["controller"].get("Tc"), float):
        step = sc.parameters["controller"]["Tc"]
    if step is not None:
        sc.step = step
    if sc.step > sc.stop_time:
        raise ScenarioError(f"{path}: step {sc.step!r} s is longer than the stop time {sc.stop_time!r} s")
    return sc


__all__ = ["load_ssp_scenario", "extracted_ssp", "qualified", "PARAMETER_SET", "SSD_NAME"]
