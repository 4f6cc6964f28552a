"""SSP 1.0 packages of the closed loop: export (`hydroarm export-ssp`) and import (`hydroarm simulate X.ssp`).

The package is a zip with SystemStructure.ssd and resources/<FMU files>. The .ssd holds:

- one ssd:Component per component, named trajectory, controller and plant (the names the
  import maps back to the orchestrator's components), source="resources/<file>.fmu";
- connectors for every input and output used by a connection and every parameter bound;
- the connections the orchestrator itself would make (system.default_connections);
- one inline parameter binding per component (ssd:ParameterValues/ssv:ParameterSet named
  PARAMETER_SET = "scenario") with every value the scenario sets, typed as the FMU declares
  it (Real, Integer, Boolean, String), plus controller.Tc = the step;
- ssd:DefaultExperiment startTime/stopTime, with two annotations: the OSP one
  (osp:FixedStepAlgorithm baseStepSize = the step; libcosim reads it) and a hydroarm one
  (hydroarm:Run step, algorithm, settle_time, description) read back by load_ssp_scenario.
  Ecos takes the step from its command line (--stepSize) and the parameter set by name
  (--parameterSet scenario).

Written with xml.etree (no maintained Python SSP writer fitted: see docs/interop.md); the
namespace prefixes are the conventional ssd/ssc/ssv/osp because libcosim's parser (boost
property_tree) matches the prefixed names literally.
"""
import atexit
import hashlib
import math
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from orchestrator.scenario import COMPONENTS, Scenario, ScenarioError
from orchestrator.simulation import load_system
from orchestrator.system import Component, SystemConfigError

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

_EXTRACTED = {}  # sha256 of the .ssp -> folder it was extracted to (once per process)


def _q(prefix: str, tag: str) -> str:
    return f"{{{PREFIXES[prefix]}}}{tag}"


def _fmt(x: float) -> str:
    return repr(float(x))


def typed_value(comp: Component, name: str, value):
    """(ssv type name, XML text) of a scenario value for comp.name, checked against the FMU's type."""
    var = comp.variable(name, "parameter or input")
    if var.causality not in ("parameter", "input"):
        raise SystemConfigError(f"{comp.name}.{name} is an {var.causality}, not a parameter or input: it cannot be set")
    where = f"{comp.name}.{name}"
    if var.type == "Real":
        if isinstance(value, (bool, str)):
            raise SystemConfigError(f"{where} is Real; got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise SystemConfigError(f"{where}: {value!r} cannot be written to an SSP file")
        return "Real", _fmt(value)
    if var.type == "Integer":
        if isinstance(value, (bool, str)) or not float(value).is_integer():
            raise SystemConfigError(f"{where} is Integer; got {value!r}")
        return "Integer", str(int(value))
    if var.type == "Boolean":
        if not isinstance(value, bool):
            raise SystemConfigError(f"{where} is Boolean; got {value!r}")
        return "Boolean", "true" if value else "false"
    if var.type == "String":
        if not isinstance(value, str):
            raise SystemConfigError(f"{where} is String; got {value!r}")
        return "String", value
    raise SystemConfigError(f"{where} has type {var.type}, which hydroarm cannot bind")


def scenario_values(sc: Scenario, components: dict) -> dict:
    """{component: {name: value}} the run would set, with controller.Tc defaulting to the step."""
    values = {comp: dict(sc.parameters.get(comp, {})) for comp in COMPONENTS}
    if "Tc" in components["controller"].variables:
        Tc = values["controller"].setdefault("Tc", sc.step)
        if isinstance(Tc, (bool, str)) or abs(float(Tc) - sc.step) > 1e-12 * sc.step:
            raise ScenarioError(f"controller.Tc = {Tc!r} s differs from the run's step {sc.step!r} s")
    return values


def _resource_names(sc: Scenario) -> dict:
    names, used = {}, set()
    for comp in COMPONENTS:
        base = Path(sc.fmus[comp]).name
        name = base if base not in used else f"{comp}_{base}"
        used.add(name)
        names[comp] = f"resources/{name}"
    return names


def build_ssd(sc: Scenario, components: dict, connections, sources: dict) -> ET.Element:
    """The SystemStructureDescription element of the closed loop."""
    values = scenario_values(sc, components)
    typed = {comp: {name: typed_value(components[comp], name, v) for name, v in values[comp].items()}
             for comp in COMPONENTS}
    used = {comp: {} for comp in COMPONENTS}  # name -> kind, in first-use order
    for source, target in connections:
        s_comp, _, s_var = source.partition(".")
        t_comp, _, t_var = target.partition(".")
        used[s_comp].setdefault(s_var, "output")
        used[t_comp].setdefault(t_var, "input")
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": sc.name})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": "ClosedLoop", "description": sc.description or sc.name})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    for comp in COMPONENTS:
        c = components[comp]
        element = ET.SubElement(elements, _q("ssd", "Component"),
                                {"name": comp, "type": "application/x-fmu-sharedlibrary", "source": sources[comp]})
        connectors = ET.SubElement(element, _q("ssd", "Connectors"))
        kinds = dict(used[comp])
        for name in typed[comp]:
            kinds.setdefault(name, c.variables[name].causality)
        for name, kind in kinds.items():
            conn = ET.SubElement(connectors, _q("ssd", "Connector"), {"name": name, "kind": kind})
            ET.SubElement(conn, _q("ssc", c.variables[name].type))
        if typed[comp]:
            bindings = ET.SubElement(element, _q("ssd", "ParameterBindings"))
            binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
            holder = ET.SubElement(binding, _q("ssd", "ParameterValues"))
            pset = ET.SubElement(holder, _q("ssv", "ParameterSet"), {"version": "1.0", "name": PARAMETER_SET})
            params = ET.SubElement(pset, _q("ssv", "Parameters"))
            for name, (kind, text) in typed[comp].items():
                param = ET.SubElement(params, _q("ssv", "Parameter"), {"name": name})
                ET.SubElement(param, _q("ssv", kind), {"value": text})
        annotations = ET.SubElement(element, _q("ssd", "Annotations"))
        annotation = ET.SubElement(annotations, _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
        ET.SubElement(annotation, _q("osp", "StepSizeHint"), {"value": _fmt(sc.step)})
    conns = ET.SubElement(system, _q("ssd", "Connections"))
    for source, target in connections:
        s_comp, _, s_var = source.partition(".")
        t_comp, _, t_var = target.partition(".")
        ET.SubElement(conns, _q("ssd", "Connection"), {"startElement": s_comp, "startConnector": s_var,
                                                        "endElement": t_comp, "endConnector": t_var})
    experiment = ET.SubElement(root, _q("ssd", "DefaultExperiment"), {"startTime": "0.0", "stopTime": _fmt(sc.stop_time)})
    annotations = ET.SubElement(experiment, _q("ssd", "Annotations"))
    osp = ET.SubElement(annotations, _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
    algorithm = ET.SubElement(osp, _q("osp", "Algorithm"))
    ET.SubElement(algorithm, _q("osp", "FixedStepAlgorithm"), {"baseStepSize": _fmt(sc.step)})
    ours = ET.SubElement(annotations, _q("ssc", "Annotation"), {"type": HYDROARM_ANNOTATION})
    ET.SubElement(ours, _q("hydroarm", "Run"), {"step": _fmt(sc.step), "algorithm": sc.algorithm,
                                                 "settle_time": _fmt(sc.settle_time), "description": sc.description})
    ET.indent(root)
    return root


def export_ssp(sc: Scenario, out) -> Path:
    """Write the resolved scenario (FMU paths known) as an SSP 1.0 package; returns its path."""
    out = Path(out)
    if out.suffix != ".ssp":
        raise ScenarioError(f"--out {out}: the file name must end in .ssp")
    if sc.disturbance.kind != "none":
        raise ScenarioError(f"disturbance {sc.disturbance.kind!r}: a time-varying plant.tau_ext cannot be carried "
                            "in an SSP package (SSP has no signal sources); remove the [disturbance] table")
    components, connections = load_system(sc)
    sources = _resource_names(sc)
    root = build_ssd(sc, components, connections, sources)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(SSD_NAME, ET.tostring(root, encoding="UTF-8", xml_declaration=True))
        for comp in COMPONENTS:
            archive.write(sc.fmus[comp], sources[comp], compress_type=zipfile.ZIP_STORED)
    tmp.replace(out)
    return out


def export_ssp_command(args):
    from orchestrator.cli import parse_sets
    from orchestrator.simulation import resolve_scenario

    fmus = {"controller": args.controller, "plant": args.plant, "trajectory": args.trajectory_fmu}
    sc = resolve_scenario(args.scenario, fmus, parse_sets(args.set), args.algorithm, args.stop_time, args.fmu_dir)
    path = export_ssp(sc, args.out)
    print(f"wrote {path} (step {sc.step} s, stop time {sc.stop_time} s; parameter set {PARAMETER_SET!r})")


# ---------------------------------------------------------------------------------------- import

def extracted_ssp(path) -> Path:
    """The folder an .ssp is extracted to (once per process, keyed by its sha256)."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"SSP file not found: {path}")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    if digest not in _EXTRACTED:
        folder = Path(tempfile.mkdtemp(prefix="hydroarm_ssp_"))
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


@atexit.register
def _forget_extracted():
    for folder in _EXTRACTED.values():
        shutil.rmtree(folder, ignore_errors=True)
    _EXTRACTED.clear()


def _parse_value(node: ET.Element, where: str):
    for child in node:
        kind = child.tag.rpartition("}")[2]
        text = child.get("value")
        if text is None:
            continue
        if kind == "Real":
            return float(text)
        if kind == "Integer":
            return int(text)
        if kind == "Boolean":
            return text.strip().lower() in ("true", "1")
        if kind == "String":
            return text
        raise ScenarioError(f"{where}: parameter type {kind} is not supported")
    raise ScenarioError(f"{where}: parameter without a value")


def _parameter_set_values(pset: ET.Element, where: str) -> dict:
    values = {}
    params = pset.find(_q("ssv", "Parameters"))
    for param in ([] if params is None else params.findall(_q("ssv", "Parameter"))):
        name = param.get("name")
        values[name] = _parse_value(param, f"{where}.{name}")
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
    if root.tag != _q("ssd", "SystemStructureDescription"):
        raise ScenarioError(f"{path}: {SSD_NAME} is not an SSP 1.0 SystemStructureDescription")
    sc = Scenario(name=root.get("name") or path.stem, source=str(path))
    system = root.find(_q("ssd", "System"))
    if system is None:
        raise ScenarioError(f"{path}: no ssd:System")
    found = {}
    elements = system.find(_q("ssd", "Elements"))
    for element in ([] if elements is None else elements.findall(_q("ssd", "Component"))):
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
        bindings = element.find(_q("ssd", "ParameterBindings"))
        for binding in ([] if bindings is None else bindings.findall(_q("ssd", "ParameterBinding"))):
            if binding.get("source"):
                ssv = (ssd_path.parent / binding.get("source")).resolve()
                if not ssv.is_file():
                    raise ScenarioError(f"{path}: component {comp}: parameter file {binding.get('source')!r} is missing")
                pset = ET.parse(ssv).getroot()
            else:
                holder = binding.find(_q("ssd", "ParameterValues"))
                pset = None if holder is None else holder.find(_q("ssv", "ParameterSet"))
            if pset is not None:
                sets.append(pset)
        chosen = [s for s in sets if s.get("name") == PARAMETER_SET] or sets[:1]
        for pset in chosen:
            values.update(_parameter_set_values(pset, f"{path}: {comp}"))
        sc.parameters[comp] = values
    conns = system.find(_q("ssd", "Connections"))
    for conn in ([] if conns is None else conns.findall(_q("ssd", "Connection"))):
        start, end = conn.get("startElement"), conn.get("endElement")
        if start not in COMPONENTS or end not in COMPONENTS:
            raise ScenarioError(f"{path}: connection {start}.{conn.get('startConnector')} -> "
                                f"{end}.{conn.get('endConnector')} is not between two components")
        if any(child.tag.rpartition("}")[2] not in ("Annotations", "ConnectionGeometry") for child in conn):
            raise ScenarioError(f"{path}: connection {start}.{conn.get('startConnector')}: transformations are not supported")
        sc.connections.append((f"{start}.{conn.get('startConnector')}", f"{end}.{conn.get('endConnector')}"))
    step = None
    experiment = root.find(_q("ssd", "DefaultExperiment"))
    if experiment is not None:
        start_time = float(experiment.get("startTime", "0"))
        if start_time != 0.0:
            raise ScenarioError(f"{path}: DefaultExperiment startTime {start_time} is not 0 (hydroarm runs start at 0)")
        if experiment.get("stopTime"):
            sc.stop_time = float(experiment.get("stopTime"))
        run = experiment.find(f"{_q('ssd', 'Annotations')}/{_q('ssc', 'Annotation')}/{_q('hydroarm', 'Run')}")
        if run is not None:
            step = float(run.get("step")) if run.get("step") else None
            sc.algorithm = run.get("algorithm", sc.algorithm)
            sc.settle_time = float(run.get("settle_time", sc.settle_time))
            sc.description = run.get("description", "")
        fixed = experiment.find(f"{_q('ssd', 'Annotations')}/{_q('ssc', 'Annotation')}/{_q('osp', 'Algorithm')}/"
                                f"{_q('osp', 'FixedStepAlgorithm')}")
        if step is None and fixed is not None:
            step = float(fixed.get("baseStepSize"))
    if step is None and isinstance(sc.parameters["controller"].get("Tc"), float):
        step = sc.parameters["controller"]["Tc"]
    if step is not None:
        sc.step = step
    if sc.step > sc.stop_time:
        raise ScenarioError(f"{path}: step {sc.step!r} s is longer than the stop time {sc.stop_time!r} s")
    return sc


__all__ = ["export_ssp", "export_ssp_command", "load_ssp_scenario", "build_ssd", "PARAMETER_SET"]
