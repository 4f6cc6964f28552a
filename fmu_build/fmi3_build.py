"""The FMI 3.0 co-simulation build of an FMU: the same slave, packed code and variables as its
FMI 2.0 build, under an FMI 3.0 modelDescription and our native layer's FMI 3.0 entry points.

Why not pythonfmu3: it is another package with another slave base class (our slaves derive from
pythonfmu's Fmi2Slave through slave_support/adapter.py) and has no FMI 2.0, so the two builds
would come from two declarations and two runtimes. Here one declaration serves both: the slave's
VariableSpecs write the FMI 2.0 modelDescription (pythonfmu + SpecSlave.to_xml), and
:func:`fmi3_model_description` translates that document element by element (each variable keeps
its name, value reference, causality, variability, description, unit, display unit and start);
the same resources/ (slave script, packed modules, pythonfmu's run-time code) run in the same
native core (fmu_build/native/slave_*.c) through fmi3_functions.c. docs/interop.md says more.

Layout: fmus/<id>.fmu is FMI 2.0 (unchanged), fmus/fmi3/<id>.fmu is FMI 3.0
(builder.build_all).
"""
from __future__ import annotations

import warnings
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from fmu_build.fmu_archive import rewrite_fmu
from fmu_build.native_shim import (PLATFORM_FOLDERS, NativeShimError, compile_shim, find_libpython,
                                   install_native_shim, native_target)

__all__ = ["FMI3_PLATFORM_DIR", "fmi3_model_description", "build_fmi3_fmu", "FMI3_SUBDIR", "INDEPENDENT_VARIABLE_FILE",
           "independent_variable_resource"]

# FMI 3.0 names platforms by <arch>-<os> (FMI 3.0, 2.5.1.1); FMI 2.0's linux64 is this one. The
# FMU carries the other platforms' layers too (native_shim.PLATFORM_FOLDERS["3.0"]).
FMI3_PLATFORM_DIR = f"binaries/{PLATFORM_FOLDERS['3.0']['x86_64-linux']}"
FMI3_SUBDIR = "fmi3"  # fmus/fmi3/ beside the FMI 2.0 FMUs in fmus/
# FMI 2.0 type element -> FMI 3.0 variable element, for the types our slaves use.
_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
# The independent variable FMI 3.0 asks for (FMI 2.0 has none declared): the FMU's time. The
# layer serves it itself (fmi3GetFloat64 gives the current time, FMI 3.0 2.4.7.4; a set is an
# error), found through resources/INDEPENDENT_VARIABLE_FILE ("<valueReference> <name>"; the
# same name in native/fmi3_functions.c).
TIME_VARIABLE = "time"
# FMI 3.0 declares each event indicator as a variable (ModelStructure/EventIndicator), FMI 2.0
# only their number: a Model Exchange slave names the local variable of its indicators so, in
# the order of its indicators (plant_fmu/hydraulic_arm_me_slave.py, indicator_variable_name).
EVENT_INDICATOR_PREFIX = "switch."
INDEPENDENT_VARIABLE_FILE = "fmi3_independent_variable.txt"


def _text_attributes(element: ET.Element, names) -> dict:
    return {name: element.get(name) for name in names if element.get(name) is not None}


def fmi3_model_description(fmi2_xml: bytes | str) -> bytes:
    """The FMI 3.0 co-simulation modelDescription of the FMU whose FMI 2.0 modelDescription is
    ``fmi2_xml``: same variables (names, value references, causalities, variabilities,
    descriptions, units, display units, start values), unit definitions, log categories,
    default experiment and dependencies (ModelStructure, by value reference instead of index),
    plus the independent time variable. Capabilities: as FMI 2.0 declares them (state get/set and
    serialization, variable step size), no event mode, no early return, no intermediate update."""
    root2 = ET.fromstring(fmi2_xml)
    if root2.get("fmiVersion") != "2.0":
        raise ValueError(f"not an FMI 2.0 modelDescription (fmiVersion={root2.get('fmiVersion')!r})")
    cosim2 = root2.find("CoSimulation")
    me2 = root2.find("ModelExchange")
    if cosim2 is None and me2 is None:
        raise ValueError("the FMI 2.0 modelDescription has neither a CoSimulation nor a ModelExchange element")
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0",
        **_text_attributes(root2, ("modelName", "description", "author", "version", "copyright", "license")),
        "instantiationToken": root2.get("guid"),
        "generationTool": f"hydroarm fmu_build (FMI 3.0 from the FMI 2.0 description by {root2.get('generationTool')})",
        **_text_attributes(root2, ("generationDateAndTime", "variableNamingConvention")),
    })
    if me2 is not None:
        # Model Exchange (HydraulicArmME): event mode always (FMI 3.0 3.1), no completed step needed.
        ET.SubElement(root, "ModelExchange", {
            "modelIdentifier": me2.get("modelIdentifier"),
            "needsExecutionTool": me2.get("needsExecutionTool", "false"),
            "canBeInstantiatedOnlyOncePerProcess": me2.get("canBeInstantiatedOnlyOncePerProcess", "false"),
            "canGetAndSetFMUState": me2.get("canGetAndSetFMUstate", "false"),
            "canSerializeFMUState": me2.get("canSerializeFMUstate", "false"),
            "providesDirectionalDerivatives": "false",
            "providesAdjointDerivatives": "false",
            "providesPerElementDependencies": "false",
            "needsCompletedIntegratorStep": "false" if me2.get("completedIntegratorStepNotNeeded") == "true" else "true",
            "providesEvaluateDiscreteStates": "false",
        })
    if cosim2 is not None:
        _co_simulation(root, cosim2)
    _body(root, root2)
    ET.indent(root, "\t")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def _co_simulation(root: ET.Element, cosim2: ET.Element) -> None:
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": cosim2.get("modelIdentifier"),
        "needsExecutionTool": cosim2.get("needsExecutionTool", "false"),
        "canBeInstantiatedOnlyOncePerProcess": cosim2.get("canBeInstantiatedOnlyOncePerProcess", "false"),
        "canGetAndSetFMUState": cosim2.get("canGetAndSetFMUstate", "false"),
        "canSerializeFMUState": cosim2.get("canSerializeFMUstate", "false"),
        "providesDirectionalDerivatives": "false",
        "providesAdjointDerivatives": "false",
        "providesPerElementDependencies": "false",
        "maxOutputDerivativeOrder": "0",
        "providesIntermediateUpdate": "false",
        "mightReturnEarlyFromDoStep": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false",
        "canHandleVariableCommunicationStepSize": cosim2.get("canHandleVariableCommunicationStepSize", "false"),
        "hasEventMode": "false",
    })


def _body(root: ET.Element, root2: ET.Element) -> None:
    """Units, log categories, experiment, variables and structure of the FMI 2.0 description."""
    units = root2.find("UnitDefinitions")
    units = ET.fromstring(ET.tostring(units)) if units is not None else ET.Element("UnitDefinitions")
    if not any(unit.get("name") == "s" for unit in units):  # the time variable's unit
        ET.SubElement(ET.SubElement(units, "Unit", name="s"), "BaseUnit", s="1")
    root.append(units)
    categories = root2.find("LogCategories")
    if categories is not None:
        node = ET.SubElement(root, "LogCategories")
        for category in categories:
            description = (category.get("description") or "").replace("fmi2", "fmi3")
            ET.SubElement(node, "Category", {"name": category.get("name"), **({"description": description} if description else {})})
    experiment = root2.find("DefaultExperiment")
    if experiment is not None:
        ET.SubElement(root, "DefaultExperiment", dict(experiment.attrib))

    variables = ET.SubElement(root, "ModelVariables")
    value_reference_of_index = {}
    derivatives_of = {}  # index of a derivative -> index of its state
    used_vrs = set()
    names = set()
    for index, scalar in enumerate(root2.find("ModelVariables"), start=1):
        typed = scalar[0]
        kind = _TYPES.get(typed.tag)
        if kind is None:
            raise ValueError(f"variable {scalar.get('name')!r}: type {typed.tag} has no FMI 3.0 translation here")
        attrs = _text_attributes(scalar, ("name", "valueReference", "description", "causality", "variability", "initial"))
        value_reference_of_index[index] = attrs["valueReference"]
        used_vrs.add(int(attrs["valueReference"]))
        names.add(attrs["name"])
        if kind == "Float64":
            attrs.update(_text_attributes(typed, ("declaredType", "quantity", "unit", "displayUnit", "relativeQuantity",
                                                  "min", "max", "nominal", "unbounded")))
            if typed.get("derivative") is not None:  # FMI 2.0 names the state by index, 3.0 by value reference
                derivatives_of[index] = int(typed.get("derivative"))
        elif kind == "Int32":
            attrs.update(_text_attributes(typed, ("declaredType", "quantity", "min", "max")))
        start = typed.get("start")
        if kind == "String":
            element = ET.SubElement(variables, kind, attrs)
            if start is not None:
                ET.SubElement(element, "Start", value=start)
            continue
        if start is not None:
            attrs["start"] = start.lower() if kind == "Boolean" else start
        ET.SubElement(variables, kind, attrs)
    if TIME_VARIABLE in names:
        raise ValueError(f"the slave has a variable named {TIME_VARIABLE!r}, the name of FMI 3.0's independent variable here")
    ET.SubElement(variables, "Float64", {"name": TIME_VARIABLE, "valueReference": str(max(used_vrs, default=-1) + 1),
                                         "description": "Simulation time (the independent variable)",
                                         "causality": "independent", "variability": "continuous", "unit": "s"})

    structure = ET.SubElement(root, "ModelStructure")
    structure2 = root2.find("ModelStructure")

    def unknowns(group: str, tag: str):
        node = structure2.find(group) if structure2 is not None else None
        for unknown in (node if node is not None else []):
            attrs = {"valueReference": value_reference_of_index[int(unknown.get("index"))]}
            dependencies = unknown.get("dependencies")
            if dependencies is not None:  # absent: depends on every known, in both versions
                attrs["dependencies"] = " ".join(value_reference_of_index[int(i)] for i in dependencies.split())
                if unknown.get("dependenciesKind") is not None:
                    attrs["dependenciesKind"] = unknown.get("dependenciesKind")
            ET.SubElement(structure, tag, attrs)

    for element in variables:
        index = next((i for i, vr in value_reference_of_index.items() if vr == element.get("valueReference")), None)
        if index in derivatives_of:
            element.set("derivative", value_reference_of_index[derivatives_of[index]])
    unknowns("Outputs", "Output")
    unknowns("Derivatives", "ContinuousStateDerivative")
    unknowns("InitialUnknowns", "InitialUnknown")
    indicators = [v for v in variables if v.get("name", "").startswith(EVENT_INDICATOR_PREFIX) and v.get("causality") == "local"]
    declared = int(root2.get("numberOfEventIndicators", "0"))
    if len(indicators) != declared:
        raise ValueError(f"{declared} event indicators declared, {len(indicators)} local variables named "
                         f"{EVENT_INDICATOR_PREFIX}*: FMI 3.0 needs one variable per indicator")
    for variable in indicators:
        ET.SubElement(structure, "EventIndicator", valueReference=variable.get("valueReference"))


def independent_variable_resource(fmi3_xml: bytes | str) -> bytes:
    """The contents of resources/INDEPENDENT_VARIABLE_FILE for the FMI 3.0 modelDescription
    ``fmi3_xml``: its independent variable's value reference and name."""
    independent = [v for v in ET.fromstring(fmi3_xml).find("ModelVariables") if v.get("causality") == "independent"]
    if len(independent) != 1:
        raise ValueError(f"{len(independent)} independent variables: FMI 3.0 asks for exactly one")
    return f"{independent[0].get('valueReference')} {independent[0].get('name')}\n".encode()


def build_fmi3_fmu(fmi2_fmu: Path, out_dir: Path) -> Path | None:
    """Write the FMI 3.0 build of the FMI 2.0 FMU ``fmi2_fmu`` (one of ours, finished) to
    ``out_dir/<id>.fmu``: its modelDescription translated, its resources as they are, and our
    native layer's FMI 3.0 library for every platform of PLATFORM_FOLDERS["3.0"]
    (binaries/x86_64-linux, aarch64-linux, x86_64-windows). Returns the path, or None with a
    warning when this machine's layer cannot be compiled here (FMI 3.0 has no fallback binary);
    a cross-compiled one that cannot be built is left out with a warning (install_native_shim)."""
    fmi2_fmu, out_dir = Path(fmi2_fmu), Path(out_dir)
    with zipfile.ZipFile(fmi2_fmu) as zin:
        fmi2_xml = zin.read("modelDescription.xml")
    interface = ET.fromstring(fmi2_xml).find("CoSimulation")
    if interface is None:
        interface = ET.fromstring(fmi2_xml).find("ModelExchange")
    model_identifier = interface.get("modelIdentifier")
    try:
        libpython = find_libpython()
    except NativeShimError:
        libpython = None  # the FMU finds a CPython at run time
    try:
        native = native_target()
        if native is None:
            raise NativeShimError("no native layer for this machine")
        layer = compile_shim(libpython, target=native, fmi_version="3.0")
    except NativeShimError as exc:
        warnings.warn(f"{model_identifier}: FMI 3.0 FMU not built ({exc})", RuntimeWarning, stacklevel=2)
        return None
    out_dir.mkdir(parents=True, exist_ok=True)
    dest = out_dir / fmi2_fmu.name
    # This machine's library first (install_native_shim needs it), then the cross-compiled ones.
    binary = zipfile.ZipInfo(f"binaries/{PLATFORM_FOLDERS['3.0'][native.name]}/{model_identifier}{native.suffix}",
                             date_time=(2020, 1, 1, 0, 0, 0))
    binary.external_attr = 0o755 << 16

    fmi3_xml = fmi3_model_description(fmi2_xml)

    def entries(zin):
        yield "modelDescription.xml", fmi3_xml
        for item in zin.infolist():
            if item.filename.startswith("resources/"):
                yield item, zin.read(item.filename)
        yield f"resources/{INDEPENDENT_VARIABLE_FILE}", independent_variable_resource(fmi3_xml)
        yield binary, layer.read_bytes()

    with zipfile.ZipFile(fmi2_fmu) as zin:
        rewrite_fmu(dest, entries(zin))
    install_native_shim(dest, model_identifier, PLATFORM_FOLDERS["3.0"], fmi_version="3.0")
    return dest
