"""FMU validation: fmpy's checks plus ours (units, ModelStructure, descriptions, one short step
through each interface the FMU declares: a co-simulation step, a Model Exchange step integrated
by the master's CVode)."""
import ctypes
from pathlib import Path

from fmpy.validation import validate_fmu as fmpy_validate_fmu

from orchestrator.core.model_exchange import ModelExchangeIntegrator
from orchestrator.core.system import (INTERFACES, Component, SystemConfigError, extracted_fmu, interface_description,
                                      value_type)


def model_description_problems(md) -> list:
    """What hydroarm requires of a modelDescription beyond the FMI schema."""
    problems = []
    for var in md.modelVariables:
        if value_type(var) == "Real" and not var.unit and not (var.declaredType and var.declaredType.unit):
            problems.append(f"Real variable {var.name!r} has no unit")
        if not var.description:
            problems.append(f"variable {var.name!r} has no description")
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    if outputs and not md.outputs:
        problems.append("ModelStructure has no Outputs")
    if outputs and not md.initialUnknowns:
        problems.append("ModelStructure has no InitialUnknowns")
    if md.defaultExperiment is None:
        problems.append("no DefaultExperiment")
    return problems


def smoke_test_problems(path: Path, interface: str = "co-simulation") -> list:
    """Instantiate, initialize with the start values and take one default step (a Model Exchange
    one integrated by the master's CVode, core/model_exchange.py)."""
    try:
        comp = Component.load("validate", path, interface)
    except SystemConfigError as error:
        return [str(error)]
    md = comp.model_description
    step = float(md.defaultExperiment.stepSize) if md.defaultExperiment and md.defaultExperiment.stepSize else 1e-3
    try:
        comp.instantiate("validate")
        comp.slave.setupExperiment(startTime=0.0)
        comp.slave.enterInitializationMode()
        comp.slave.exitInitializationMode()
        if interface == "model-exchange":
            ModelExchangeIntegrator(comp, 0.0).advance(ctypes.c_double(0.0), float(step))
        else:
            comp.slave.doStep(0.0, float(step))
    except Exception as error:  # any failure of the FMU (IntegrationFailed too) is a validation finding, not a crash
        return [f"simulation smoke test failed ({interface}): {error} {comp.last_error}".strip()]
    finally:
        if comp.slave is not None:
            comp.free()
    return []


def validate_fmu(path) -> list:
    """All problems found in the FMU at `path` (empty list when it passes)."""
    path = Path(path)
    if not path.is_file():
        return [f"file not found: {path}"]
    try:
        problems = list(fmpy_validate_fmu(str(path)))
    except Exception as error:  # unreadable archive
        return [f"not a readable FMU: {error}"]
    if problems:
        return problems
    _, md, _ = extracted_fmu(path)
    return model_description_problems(md) + [problem for interface in INTERFACES if interface_description(md, interface)
                                             for problem in smoke_test_problems(path, interface)]
