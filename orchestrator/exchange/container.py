"""The closed loop as one co-simulation FMU (`hydroarm export-fmu`), built with
fmu-manipulation-toolbox's FMU Container (fmu_manipulation_toolbox.assembly.AssemblyNode).

The container embeds Trajectory, the controller and HydraulicArm with:
- the connections the orchestrator would make (system.default_connections);
- the scenario's values as start values of the embedded FMUs (controller.Tc = the step);
- every Real output of every embedded FMU exposed as '<component>.<name>' (the orchestrator's
  result columns), and every unconnected input as '<component>.<name>' (plant.tau_ext);
- internal step = the scenario's step; DefaultExperiment stepSize = the step.

Timing: the container's default (non-sequential) schedule gives each embedded FMU the
outputs of the previous step, i.e. the orchestrator's jacobi; see docs/interop.md for the
measured agreement. Pass sequential=True for the container's sequential schedule (each FMU
steps with the outputs just computed by the ones before it), which is not the orchestrator's
gauss-seidel either.
"""
import logging
import shutil
import tempfile
from pathlib import Path

from orchestrator.core.scenario import COMPONENTS, Scenario, ScenarioError
from orchestrator.exchange.ssp import scenario_values, typed_value
from orchestrator.core.simulation import check_controller_timing, load_system
from orchestrator.core.system import value_type

# Embedded file names: the toolbox names the local copy of a linked output "<file stem, lowercased>.<port>",
# which must not clash with the exposed outputs "<component>.<port>".
_FILES = {"trajectory": "Embedded_Trajectory.fmu", "controller": "Embedded_Controller.fmu", "plant": "Embedded_Plant.fmu"}


class ContainerError(RuntimeError):
    """fmu-manipulation-toolbox is missing or refused to build the container."""


def export_fmu(sc: Scenario, out, sequential: bool = False) -> Path:
    """Write the resolved scenario (FMU paths known) as one container FMU; returns its path."""
    try:
        from fmu_manipulation_toolbox.assembly import AssemblyNode
    except ImportError as error:
        raise ContainerError(f"fmu-manipulation-toolbox is not installed ({error}); "
                             "pip install 'hydroarm[interop]'") from None
    out = Path(out)
    if sc.plant_interface == "model-exchange":
        raise ScenarioError("plant interface model-exchange: the container is a co-simulation FMU stepping "
                            "co-simulation FMUs and cannot integrate a Model Exchange plant; export without it (the "
                            "plant goes in as co-simulation), or run it with hydroarm simulate --plant-interface model-exchange")
    if out.suffix != ".fmu":
        raise ScenarioError(f"--out {out}: the file name must end in .fmu")
    if sc.disturbance.kind != "none":
        raise ScenarioError(f"disturbance {sc.disturbance.kind!r}: not carried into the container; remove the "
                            "[disturbance] table and drive the exposed input plant.tau_ext from the host instead")
    components, connections = load_system(sc)
    values = scenario_values(sc, components)
    # the container's default schedule is the orchestrator's jacobi (module docstring)
    check_controller_timing(sc, components, values, "gauss-seidel" if sequential else "jacobi")
    typed = {comp: {name: typed_value(components[comp], name, v) for name, v in values[comp].items()}
             for comp in COMPONENTS}
    identifier = out.stem
    if not identifier.isidentifier():
        raise ScenarioError(f"--out {out}: the file's stem {identifier!r} must be a C identifier (it becomes the modelIdentifier)")
    with tempfile.TemporaryDirectory(prefix="hydroarm_container_") as work:
        work = Path(work)
        for comp in COMPONENTS:
            shutil.copyfile(sc.fmus[comp], work / _FILES[comp])
        node = AssemblyNode(f"{identifier}.fmu", step_size=sc.step, sequential=sequential, auto_link=False,
                            auto_input=False, auto_output=False, auto_parameter=False)
        for comp in COMPONENTS:
            node.add_fmu(_FILES[comp])
        fed = set()
        for source, target in connections:
            s_comp, _, s_var = source.partition(".")
            t_comp, _, t_var = target.partition(".")
            node.add_link(_FILES[s_comp], s_var, _FILES[t_comp], t_var)
            fed.add(target)
        for comp in COMPONENTS:
            for var in components[comp].outputs:
                if value_type(var) == "Real":
                    node.add_output(_FILES[comp], var.name, f"{comp}.{var.name}")
            for var in components[comp].inputs:
                if f"{comp}.{var.name}" not in fed:
                    node.add_input(f"{comp}.{var.name}", _FILES[comp], var.name)
            for name, (kind, text) in typed[comp].items():
                node.add_start_value(_FILES[comp], name, text)
        try:
            node.make_fmu(work)
        except Exception as error:  # the toolbox raises its own error classes and plain exceptions
            raise ContainerError(f"fmu-manipulation-toolbox could not build the container: {error}") from None
        built = work / f"{identifier}.fmu"
        if not built.is_file():
            raise ContainerError("fmu-manipulation-toolbox did not write the container (see its log above)")
        _complete_model_description(built, sc, components)
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(built, out)
    return out


def _complete_model_description(fmu: Path, sc: Scenario, components: dict):
    """Complete the container's XML: DefaultExperiment (start 0, the scenario's stop time and
    step), and on every Real variable the unit (and description) of the variable it stands for
    in the embedded FMU, with those FMUs' unit definitions, so that the container passes the
    same checks (`hydroarm validate`) as its parts."""
    import xml.etree.ElementTree as ET
    import zipfile

    with zipfile.ZipFile(fmu) as archive:
        members = {info.filename: archive.read(info.filename) for info in archive.infolist()}
    root = ET.fromstring(members["modelDescription.xml"])
    experiment = root.find("DefaultExperiment")
    if experiment is None:
        experiment = ET.Element("DefaultExperiment")
        # FMI 2.0 order: ... ModelStructure? no: DefaultExperiment comes before VendorAnnotations/ModelVariables
        anchor = next((i for i, child in enumerate(root) if child.tag in ("VendorAnnotations", "ModelVariables")), len(root))
        root.insert(anchor, experiment)
    experiment.set("startTime", "0.0")
    experiment.set("stopTime", repr(float(sc.stop_time)))
    experiment.set("stepSize", repr(float(sc.step)))
    units = {}
    for comp in components.values():
        with zipfile.ZipFile(comp.path) as archive:
            embedded = ET.fromstring(archive.read("modelDescription.xml"))
        for unit in embedded.iter("Unit"):
            units.setdefault(unit.get("name"), unit)
    used = set()
    for variable in root.iter("ScalarVariable"):
        real = variable.find("Real")
        if real is None:
            continue
        name = variable.get("name")
        if name == "time":
            unit, description = "s", "Simulation time"
        else:
            prefix, _, var_name = name.partition(".")
            source = components.get(prefix.removeprefix("embedded_"))
            var = source.variables.get(var_name) if source is not None else None
            unit = var.unit if var is not None else None
            description = var.description if var is not None else None
        if unit:
            real.set("unit", unit)
            used.add(unit)
        if description and not variable.get("description"):
            variable.set("description", description)
    if used and root.find("UnitDefinitions") is None:
        definitions = ET.Element("UnitDefinitions")
        for name in sorted(used):
            definitions.append(units.get(name, ET.Element("Unit", name=name)))
        cosim = root.find("CoSimulation")
        root.insert(list(root).index(cosim) + 1, definitions)
    members["modelDescription.xml"] = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    tmp = fmu.with_name(fmu.name + ".part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    tmp.replace(fmu)


def export_fmu_command(args):
    from orchestrator.options import CliError, parse_sets
    from orchestrator.core.simulation import resolve_scenario

    fmus = {"controller": args.controller, "plant": args.plant, "trajectory": args.trajectory_fmu}
    sc = resolve_scenario(args.scenario, fmus, parse_sets(args.set), args.algorithm, args.stop_time, args.fmu_dir,
                          plant_interface=args.plant_interface)
    if sc.algorithm != "jacobi":
        logging.getLogger("hydroarm").warning(
            "the container's timing is the orchestrator's jacobi (one period of delay), not %s", sc.algorithm)
    try:
        path = export_fmu(sc, args.out)
    except ContainerError as error:
        raise CliError(str(error)) from None
    print(f"wrote {path} (step {sc.step} s, stop time {sc.stop_time} s; outputs named component.variable)")


__all__ = ["export_fmu", "export_fmu_command", "ContainerError"]
