"""SSP 1.0 packages of the closed loop: export (`hydroarm export-ssp`); core/ssp_scenario.py reads them back
(`hydroarm simulate X.ssp`).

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
import math
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from orchestrator.core.scenario import COMPONENTS, Scenario, ScenarioError
from orchestrator.core.simulation import check_controller_timing, load_system, start_values
from orchestrator.core.ssp_scenario import (HYDROARM_ANNOTATION, OSP_ANNOTATION, PARAMETER_SET, SSD_NAME,
                                            qualified as _q)
from orchestrator.core.system import Component, SystemConfigError, value_type

# SSP 1.0's connector types (ssc:Real, ...): an FMI 3.0 Float64 is a Real, an Int32 an Integer.
_SSP_CONNECTOR_TYPES = ("Real", "Integer", "Boolean", "String")


def connector_type(comp: Component, name: str) -> str:
    """The SSP 1.0 connector type of comp's variable `name`; SystemConfigError for an FMI 3.0
    type that SSP 1.0 cannot carry (Float32, Int8 ... UInt64, Binary, Clock: SSP 1.0 predates them)."""
    var = comp.variables[name]
    kind = value_type(var)
    if kind not in _SSP_CONNECTOR_TYPES:
        raise SystemConfigError(f"{comp.name}.{name} is an FMI {comp.model_description.fmiVersion} {var.type}: SSP 1.0 "
                                f"has no connector type for it (only {', '.join(_SSP_CONNECTOR_TYPES)})")
    return kind


def _fmt(x: float) -> str:
    return repr(float(x))


def typed_value(comp: Component, name: str, value):
    """(ssv type name, XML text) of a scenario value for comp.name, checked against the FMU's type."""
    var = comp.variable(name, "parameter or input")
    if var.causality not in ("parameter", "input"):
        raise SystemConfigError(f"{comp.name}.{name} is an {var.causality}, not a parameter or input: it cannot be set")
    where = f"{comp.name}.{name}"
    kind = value_type(var)  # an FMI 3.0 Float64 / Int32 is SSP 1.0's Real / Integer
    if kind == "Real":
        if isinstance(value, (bool, str)):
            raise SystemConfigError(f"{where} is Real; got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise SystemConfigError(f"{where}: {value!r} cannot be written to an SSP file")
        return "Real", _fmt(value)
    if kind == "Integer":
        if isinstance(value, (bool, str)) or not float(value).is_integer():
            raise SystemConfigError(f"{where} is Integer; got {value!r}")
        return "Integer", str(int(value))
    if kind == "Boolean":
        if not isinstance(value, bool):
            raise SystemConfigError(f"{where} is Boolean; got {value!r}")
        return "Boolean", "true" if value else "false"
    if kind == "String":
        if not isinstance(value, str):
            raise SystemConfigError(f"{where} is String; got {value!r}")
        return "String", value
    raise SystemConfigError(f"{where} has type {var.type}, which hydroarm cannot bind")


def scenario_values(sc: Scenario, components: dict) -> dict:
    """{component: {name: value}} the run would set (simulation.start_values: the slot's model
    table, values with units converted, controller.Tc defaulting to the step)."""
    return start_values(sc, components)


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
            ET.SubElement(conn, _q("ssc", connector_type(c, name)))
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
    if sc.plant_interface == "model-exchange":
        raise ScenarioError("plant interface model-exchange: an SSP package here names no solver for a Model Exchange "
                            "plant, and its co-simulation masters (ours, libcosim, Ecos) step co-simulation FMUs; export "
                            "without it (the plant goes in as co-simulation), or run it with hydroarm simulate "
                            "--plant-interface model-exchange")
    if out.suffix != ".ssp":
        raise ScenarioError(f"--out {out}: the file name must end in .ssp")
    if sc.disturbance.kind != "none":
        raise ScenarioError(f"disturbance {sc.disturbance.kind!r}: a time-varying plant.tau_ext cannot be carried "
                            "in an SSP package (SSP has no signal sources); remove the [disturbance] table")
    components, connections = load_system(sc)
    check_controller_timing(sc, components, scenario_values(sc, components), sc.algorithm)  # as simulate X.ssp will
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
    from orchestrator.options import parse_sets
    from orchestrator.core.simulation import resolve_scenario

    fmus = {"controller": args.controller, "plant": args.plant, "trajectory": args.trajectory_fmu}
    sc = resolve_scenario(args.scenario, fmus, parse_sets(args.set), args.algorithm, args.stop_time, args.fmu_dir,
                          plant_interface=args.plant_interface)
    path = export_ssp(sc, args.out)
    print(f"wrote {path} (step {sc.step} s, stop time {sc.stop_time} s; parameter set {PARAMETER_SET!r})")


__all__ = ["export_ssp", "export_ssp_command", "build_ssd"]
