"""`hydroarm build-controller MODULE:CLASS --out X.fmu`: a controller FMU from a user's own control
law (docs/controller-interface.md, "A controller of your own").

The law is a class of the controller interface (controller_fmu/controller_interface.py) in the
user's own module or package, found on --path (default: the current folder) or given as a .py
file. Everything is checked before anything is built, each mistake with one line that says what
to change:
- the module's imports, read with ast: inside an FMU only the standard library (the modules
  of every CPython 3.10-3.13, fmu_standard_modules.py, whatever the building interpreter), the
  project's packed packages (builder.PACKAGES) and the user's own
  package (packed with the law) can be imported;
- the interface: PARAMETERS and OUTPUTS as VariableSpecs with units of UNIT_DEFINITIONS, the
  constructor (params, Tc), compute(ref, meas) -> (i_mA, outputs), advance(ref, meas, i_applied_mA,
  i_requested_mA) -> predicted meas, `state` a tuple of floats: the law is run for a few samples
  through SampledController, under both timings, with the interface's start values.
Then a slave script is written for it (a module and class of names no other FMU uses) and built
like the project's own FMUs (builder.build_fmu; fmi3_build for --fmi-version 3).
"""
from __future__ import annotations

import ast
import hashlib
import importlib
import importlib.machinery
import math
import shutil
import sys
import tempfile
from pathlib import Path

from fmu_build.builder import PACKAGES, RECIPES, REPO, FmuRecipe, build_fmu
from fmu_build.fmu_standard_modules import IN_ANY_VERSION, IN_EVERY_VERSION

FMI_VERSIONS = ("2", "3")
INTERFACE_DOC = "docs/controller-interface.md"
_CHECKS = ("finite", "positive", "nonnegative", "choice", "any")


class ControllerBuildError(ValueError):
    """A user's law that cannot become an FMU; the message says what to change."""


class LawSource:
    """Where the law's code is: its module name, the folder that holds its top-level module or
    package (None for the project's own packages), and that top-level name."""

    def __init__(self, module: str, root: Path | None, top: str, file: Path):
        self.module, self.root, self.top, self.file = module, root, top, file


def parse_target(target: str) -> tuple:
    """'MODULE:CLASS' or 'path/to/file.py:CLASS' -> (module or file, class name)."""
    module, sep, class_name = target.rpartition(":")
    if not sep or not module or not class_name.isidentifier():
        raise ControllerBuildError(f"{target!r}: give MODULE:CLASS (e.g. my_controller:ProportionalLaw) or "
                                   "path/to/my_controller.py:ProportionalLaw")
    return module, class_name


def locate_law(module: str, search_path=()) -> LawSource:
    """Find the law's module without importing it: a .py file, or a dotted name on search_path
    (then sys.path)."""
    if module.endswith(".py") or "/" in module or "\\" in module:
        file = Path(module).resolve()
        if not file.is_file():
            raise ControllerBuildError(f"{module}: no such file")
        if not file.stem.isidentifier():
            raise ControllerBuildError(f"{module}: {file.stem!r} is not a Python module name (letters, digits, _)")
        source = LawSource(file.stem, file.parent, file.stem, file)
    else:
        if not all(part.isidentifier() for part in module.split(".")):
            raise ControllerBuildError(f"{module!r} is not a module name")
        top = module.split(".")[0]
        folders = [str(Path(p).resolve()) for p in search_path] + sys.path
        spec = importlib.machinery.PathFinder.find_spec(top, folders)
        if spec is None or spec.origin in (None, "built-in", "frozen"):
            where = ", ".join(str(p) for p in search_path) or "the current folder"
            raise ControllerBuildError(f"module {top!r} not found in {where} nor on sys.path (give --path FOLDER, "
                                       "or the law's .py file as FILE.py:CLASS)")
        origin = Path(spec.origin)
        root = origin.parent.parent if spec.submodule_search_locations else origin.parent
        file = _module_file(root, module)
        if file is None:
            raise ControllerBuildError(f"module {module!r} not found in {root}")
        source = LawSource(module, root, top, file)
    if source.top in IN_ANY_VERSION:
        raise ControllerBuildError(f"module {source.top!r} has the name of a standard-library module of CPython 3.10-3.13: "
                                   "rename your law's module (inside an FMU the standard library's would be imported)")
    if source.top in PACKAGES:
        if source.root != REPO:
            raise ControllerBuildError(f"module {source.top!r} has the name of a hydroarm package: rename your "
                                       "law's module")
        source.root = None  # the project's own: packed as its packages are
    return source


def _module_file(root: Path, module: str) -> Path | None:
    base = root.joinpath(*module.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


# ----------------------------------------------------------------------------------- imports

def _user_module_files(source: LawSource) -> list:
    """The law's module and every module of the user's package it imports (directly or through
    each other), as files; read with ast, nothing is imported."""
    if source.root is None:
        return [source.file]
    todo, seen = [(source.module, source.file)], {}
    while todo:
        name, file = todo.pop()
        if file in seen:
            continue
        seen[file] = name
        package = name if file.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(_parse(file)):
            for target in _imported_modules(node, package):
                if target.split(".")[0] != source.top:
                    continue
                parts = target.split(".")
                for k in range(1, len(parts) + 1):  # the packages on the way are imported too
                    found = _module_file(source.root, ".".join(parts[:k]))
                    if found is not None:
                        todo.append((".".join(parts[:k]), found))
    return list(seen)


def _parse(file: Path) -> ast.AST:
    try:
        return ast.parse(file.read_text(encoding="utf-8"), str(file))
    except SyntaxError as error:
        raise ControllerBuildError(f"{file}, line {error.lineno}: {error.msg}") from None


def _imported_modules(node, package: str) -> list:
    """Absolute names of the modules an import statement may load (for 'from X import y', X and X.y)."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if isinstance(node, ast.ImportFrom):
        if node.level:
            base = package.split(".")[: len(package.split(".")) - node.level + 1] if package else []
            module = ".".join(base + ([node.module] if node.module else []))
        else:
            module = node.module or ""
        return [module] + [f"{module}.{alias.name}" for alias in node.names if alias.name != "*"]
    return []


def check_imports(source: LawSource) -> list:
    """Files of the user's code to pack; ControllerBuildError for an import that an FMU cannot
    satisfy (not the standard library, not packed), or that packing would break."""
    allowed = IN_EVERY_VERSION | set(PACKAGES) | {source.top}
    files = _user_module_files(source)
    for file in files:
        for node in ast.walk(_parse(file)):
            if isinstance(node, ast.Import):
                names = [(alias.name, alias.asname) for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [(node.module, "from")]
            else:
                continue
            for name, asname in names:
                top = name.split(".")[0]
                if top in IN_ANY_VERSION and top not in IN_EVERY_VERSION:
                    raise ControllerBuildError(
                        f"{file}, line {node.lineno}: imports {name!r}, which is not in the standard library of every "
                        f"CPython 3.10-3.13 an FMU may run in (fmu_build/fmu_standard_modules.py): the FMU would fail "
                        f"to start in the others")
                if top not in allowed:
                    raise ControllerBuildError(
                        f"{file}, line {node.lineno}: imports {name!r}, which is not in the standard library nor packed "
                        f"into the FMU: inside an FMU only the standard library, the hydroarm packages "
                        f"{', '.join(PACKAGES)} and your own package {source.top!r} can be imported")
                if top != "__future__" and top not in IN_EVERY_VERSION and asname is None:
                    raise ControllerBuildError(
                        f"{file}, line {node.lineno}: write 'from {name.rpartition('.')[0] or name} import ...' (or "
                        f"'import {name} as ...'): a plain 'import {name}' binds a name that packing the code changes")
    return files


# --------------------------------------------------------------------------------- interface

def _interface():
    from controller_fmu.controller_interface import COMMON_PARAMETERS, INPUTS, OUTPUT, TIMINGS, SampledController
    from slave_support.specs import UNIT_DEFINITIONS, VariableSpec, check_value

    return COMMON_PARAMETERS, INPUTS, OUTPUT, TIMINGS, SampledController, UNIT_DEFINITIONS, VariableSpec, check_value


def _check_specs(law_name: str, attribute: str, specs, causality: str) -> None:
    COMMON_PARAMETERS, INPUTS, OUTPUT, _, _, UNIT_DEFINITIONS, VariableSpec, check_value = _interface()
    where = f"{law_name}.{attribute}"
    if not isinstance(specs, (tuple, list)):
        raise ControllerBuildError(f"{where} must be a tuple of slave_support.specs.VariableSpec (may be empty), "
                                   f"not {type(specs).__name__} ({INTERFACE_DOC})")
    taken = {spec.name for spec in INPUTS + (OUTPUT,) + COMMON_PARAMETERS}
    seen = set()
    for k, spec in enumerate(specs):
        if not (isinstance(spec, tuple) and getattr(spec, "_fields", None) == VariableSpec._fields):
            raise ControllerBuildError(f"{where}[{k}] = {spec!r} is not a VariableSpec(name, causality, unit, start, "
                                       f"description, check, choices) ({INTERFACE_DOC})")
        label = f"{where}: {spec.name!r}"
        if not (isinstance(spec.name, str) and spec.name.isidentifier()):
            raise ControllerBuildError(f"{where}[{k}]: name {spec.name!r} must be an identifier")
        if spec.name in taken or spec.name in seen:
            raise ControllerBuildError(f"{label} is declared twice (the interface's variables: {', '.join(sorted(taken))})")
        seen.add(spec.name)
        if spec.causality != causality:
            raise ControllerBuildError(f"{label} has causality {spec.causality!r}; {attribute} holds {causality}s")
        if (spec.unit or "1") not in UNIT_DEFINITIONS:
            raise ControllerBuildError(f"{label} has unit {spec.unit!r}, which is not in "
                                       f"slave_support.specs.UNIT_DEFINITIONS; use one of: {', '.join(sorted(UNIT_DEFINITIONS))} "
                                       "(or '' for dimensionless)")
        if spec.check not in _CHECKS:
            raise ControllerBuildError(f"{label} has check {spec.check!r}; one of {', '.join(_CHECKS)}")
        if isinstance(spec.start, bool) or not isinstance(spec.start, (int, float, str)):
            raise ControllerBuildError(f"{label} has start {spec.start!r}: a float (Real), an int (Integer) or a "
                                       "str (String)")
        if causality == "output" and not isinstance(spec.start, float):
            raise ControllerBuildError(f"{label}: an output is a Real: give a float start value (e.g. 0.0)")
        reason = check_value(spec, spec.start)
        if reason:
            raise ControllerBuildError(f"{label}: its start value {spec.start!r} fails its own check ({reason})")


def _call(law_name: str, what: str, function, *args):
    try:
        return function(*args)
    except Exception as error:  # the user's code: any exception is a build error naming the call
        raise ControllerBuildError(f"{law_name}.{what} raised {type(error).__name__}: {error}") from None


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_law(law) -> None:
    """ControllerBuildError for the first way `law` (a class) differs from the controller interface."""
    COMMON_PARAMETERS, INPUTS, _, TIMINGS, SampledController, *_ = _interface()
    name = getattr(law, "__name__", repr(law))
    if not isinstance(law, type):
        raise ControllerBuildError(f"{name} is not a class: the law is a class with PARAMETERS, OUTPUTS, "
                                   f"__init__(params, Tc), compute, advance and state ({INTERFACE_DOC})")
    for attribute in ("PARAMETERS", "OUTPUTS"):
        if not hasattr(law, attribute):
            raise ControllerBuildError(f"{name} has no {attribute}: a tuple of VariableSpec, () if none ({INTERFACE_DOC})")
    _check_specs(name, "PARAMETERS", law.PARAMETERS, "parameter")
    _check_specs(name, "OUTPUTS", law.OUTPUTS, "output")
    for method in ("compute", "advance"):
        if not callable(getattr(law, method, None)):
            raise ControllerBuildError(f"{name} has no method {method} ({INTERFACE_DOC})")
    start = {spec.name: spec.start for spec in INPUTS}
    ref = (start["theta_ref"], start["omega_ref"], start["alpha_ref"], start["jerk_ref"])
    meas = (start["theta"], start["omega"], start["p1"], start["p2"])
    Tc = next(spec.start for spec in COMMON_PARAMETERS if spec.name == "Tc")
    params = {spec.name: spec.start for spec in law.PARAMETERS}
    output_names = [spec.name for spec in law.OUTPUTS]
    for timing in TIMINGS:
        instance = _call(name, "__init__(params, Tc)", law, dict(params), Tc)
        if getattr(instance, "Tc", None) != Tc:
            raise ControllerBuildError(f"{name}(params, Tc) must keep the sample period as the attribute Tc "
                                       f"(got {getattr(instance, 'Tc', 'no attribute')!r} for Tc = {Tc!r})")
        result = _call(name, "compute(ref, meas)", instance.compute, ref, meas)
        if not (isinstance(result, tuple) and len(result) == 2 and _is_number(result[0]) and isinstance(result[1], dict)):
            raise ControllerBuildError(f"{name}.compute(ref, meas) returned {result!r}: it must return (i_mA, outputs), "
                                       "a number and a dict of the OUTPUTS' values")
        if sorted(result[1]) != sorted(output_names) or not all(_is_number(v) for v in result[1].values()):
            raise ControllerBuildError(f"{name}.compute(ref, meas) returned outputs {result[1]!r}: a number for each "
                                       f"of OUTPUTS, {output_names} (the same keys every time)")
        predicted = _call(name, "advance(ref, meas, i_applied_mA, i_requested_mA)", instance.advance, ref, meas, 0.0, 0.0)
        if not (isinstance(predicted, (tuple, list)) and len(predicted) == 4 and all(map(_is_number, predicted))):
            raise ControllerBuildError(f"{name}.advance(ref, meas, i_applied_mA, i_requested_mA) returned {predicted!r}: "
                                       "it must return the predicted meas one period later, (theta, omega, p1, p2)")
        state = _call(name, "state", getattr, instance, "state")
        if not (isinstance(state, (tuple, list)) and all(_is_number(v) for v in state)):
            raise ControllerBuildError(f"{name}.state = {state!r}: it must be a tuple of floats (the law's memory; () if "
                                       "none), settable with the same tuple (FMU state save and restore)")
        _call(name, "state = (its own state)", setattr, instance, "state", tuple(state))
        # The wrapper every FMU runs the law in, for a few samples.
        controller = _call(name, "__init__(params, Tc)", law, dict(params), Tc)
        sampled = SampledController(controller, 200.0, "measured", timing)
        for _ in range(3):
            _call(name, f"compute/advance (timing = {timing})", sampled.command, ref, *meas)
            _call(name, f"compute/advance (timing = {timing})", sampled.advance, ref, *meas)
        sampled.state = sampled.state
        if not all(math.isfinite(v) for v in sampled.state if not math.isnan(v)):
            raise ControllerBuildError(f"{name}: its state after three samples is not finite: {sampled.state!r}")


def load_law(source: LawSource, class_name: str, files: list):
    """Import the law's class from its own folder (then forget the imported modules)."""
    added = source.root is not None and str(source.root) not in sys.path
    if added:
        sys.path.insert(0, str(source.root))
    before = set(sys.modules)
    try:
        try:
            module = importlib.import_module(source.module)
        except Exception as error:  # the user's code
            raise ControllerBuildError(f"importing {source.module} ({source.file}) failed: "
                                       f"{type(error).__name__}: {error}") from None
        law = getattr(module, class_name, None)
        if law is None:
            raise ControllerBuildError(f"{source.module} ({source.file}) has no {class_name!r}")
        return law
    finally:
        if added:
            sys.path.remove(str(source.root))
        if source.root is not None:
            for name in set(sys.modules) - before:
                if name.split(".")[0] == source.top:
                    del sys.modules[name]


# ------------------------------------------------------------------------------------- build

def slave_script(identifier: str, source: LawSource, class_name: str, law) -> str:
    summary = (law.__doc__ or "").strip().splitlines()
    description = (summary[0] if summary else f"{class_name} of {source.module}").replace('"', "'")
    return f'''"""{identifier}.fmu: the control law {source.module}:{class_name} on the hydroarm controller interface,
written by `hydroarm build-controller` (fmu_build/user_controller.py).

Module and class names are unique among FMUs: pythonfmu shares one sys.modules per process.
"""
from controller_fmu.controller_slave import ControllerSlave
from {source.module} import {class_name} as _Law


class {identifier}(ControllerSlave):
    """{description}"""

    LAW = _Law
    VARIABLES = ControllerSlave.variables_for(LAW)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = {description!r}
'''


def model_identifier(out: Path) -> str:
    identifier = out.stem
    if out.suffix != ".fmu":
        raise ControllerBuildError(f"--out {out}: give a file name ending in .fmu")
    if not identifier.isidentifier() or identifier.startswith("_"):
        raise ControllerBuildError(f"--out {out}: the file name is the FMU's model identifier and class name, so "
                                   f"{identifier!r} must be a Python identifier not starting with _ (e.g. MyController.fmu)")
    taken = [recipe.model_identifier for recipe in RECIPES]
    if identifier in taken:
        raise ControllerBuildError(f"--out {out}: {identifier} is the name of one of hydroarm's FMUs "
                                   f"({', '.join(taken)}); give yours another")
    return identifier


def build_controller(target: str, out, fmi_version: str = "2", search_path=()) -> Path:
    """Check the law `target` (MODULE:CLASS) and build its controller FMU at `out`; returns the path."""
    from fmu_build.fmi3_build import build_fmi3_fmu

    if fmi_version not in FMI_VERSIONS:
        raise ControllerBuildError(f"--fmi-version {fmi_version!r}: 2 or 3")
    out = Path(out)
    identifier = model_identifier(out)
    module, class_name = parse_target(target)
    source = locate_law(module, search_path or [Path.cwd()])
    files = check_imports(source)
    law = load_law(source, class_name, files)
    check_law(law)
    script_text = slave_script(identifier, source, class_name, law)
    digest = hashlib.sha256(script_text.encode())
    for file in files:
        digest.update(file.read_bytes())
    with tempfile.TemporaryDirectory(prefix="hydroarm_controller_") as staging:
        staging = Path(staging)
        # unique among FMUs: the identifier and a hash of the law's sources
        script = staging / f"{identifier.lower()}_slave_{digest.hexdigest()[:10]}.py"
        script.write_text(script_text)
        recipe = FmuRecipe(identifier, script, source.root, (source.top,) if source.root is not None else ())
        built = build_fmu(recipe, staging / "fmi2")
        if fmi_version == "3":
            built = build_fmi3_fmu(built, staging / "fmi3")
            if built is None:
                raise ControllerBuildError("the FMI 3.0 layer cannot be compiled on this machine (see the warning above)")
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(built), str(out))
    return out
