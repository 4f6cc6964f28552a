"""Builds every hydroarm FMU: pythonfmu packs the slave script and our pure modules, the slave's
own to_xml writes the complete modelDescription, and the native shim replaces pythonfmu's binary.
Each FMI 2.0 FMU then gets its FMI 3.0 build beside it (fmus/fmi3/, fmu_build/fmi3_build.py).

Isolation: a Python host imports every FMU's code into one sys.modules. If the FMUs' packed
modules kept their repository names (plant_fmu, ...), an FMU would silently run whichever copy
the process imported first: another FMU's, or the host's installed hydroarm of another version.
So each FMU gets its own copy of the packages under a private top-level package whose name
carries the model identifier and a hash of the sources, with the imports rewritten to it.
"""
import hashlib
import modulefinder
import re
import sys
import tempfile
import warnings
import zipfile
from pathlib import Path
from typing import NamedTuple
from xml.sax.saxutils import quoteattr, unescape

from pythonfmu.builder import FmuBuilder

from fmu_build.fmi3_build import FMI3_SUBDIR, build_fmi3_fmu
from fmu_build.fmu_archive import rewrite_fmu
from fmu_build.kernel_build import pack_kernel, uses_kernel
from fmu_build.native_shim import PLATFORM_FOLDERS, install_native_shim
from fmu_build.runtime_code import pack_runtime_code

REPO = Path(__file__).resolve().parent.parent
# Where the slaves' code comes from (beside the standard library and pythonfmu); each FMU packs
# the modules of these that its own slave imports (packed_modules).
PACKAGES = ("slave_support", "plant_fmu", "controller_fmu", "trajectory_fmu")


# Appended to every modelDescription's description when the FMU carries our native library:
# the first thing a user of another machine needs to know (docs/interop.md).
RUNTIME_NOTE = ("Runs in any CPython 3.10 to 3.13 found at run time: $HYDROARM_PYTHON, else the building "
                "interpreter, else python3 on PATH, else libpython3.13 ... 3.10 (docs/interop.md).")
_ROOT_ELEMENT = re.compile(r"<fmiModelDescription\b")
_ROOT_DESCRIPTION = re.compile(r"""(<fmiModelDescription\b[^>]*?\sdescription=)("[^"]*"|'[^']*')""")


class FmuRecipe(NamedTuple):
    model_identifier: str  # = the slave class name = the .fmu file stem
    script: Path
    # A user's own code packed beside PACKAGES (`hydroarm build-controller`): the folder on
    # sys.path that holds it, and its top-level module or package names.
    user_root: Path = None
    user_packages: tuple = ()
    model_exchange: bool = False  # a Model Exchange FMU (no co-simulation: docs/interop.md)

    def roots(self) -> dict:
        """Top-level name -> the folder its sources come from, for every package packed."""
        return {**{name: REPO for name in PACKAGES}, **{name: Path(self.user_root) for name in self.user_packages}}


RECIPES = (
    FmuRecipe("HydraulicArm", REPO / "plant_fmu" / "hydraulic_arm_slave.py"),
    # The same plant as Model Exchange, a sibling FMU (docs/interop.md, "Model Exchange").
    FmuRecipe("HydraulicArmME", REPO / "plant_fmu" / "hydraulic_arm_me_slave.py", model_exchange=True),
    FmuRecipe("SlidingModeController", REPO / "controller_fmu" / "sliding_mode_controller_slave.py"),
    FmuRecipe("PIDController", REPO / "controller_fmu" / "pid_controller_slave.py"),
    FmuRecipe("Trajectory", REPO / "trajectory_fmu" / "trajectory_slave.py"),
)


def packed_modules(recipe: FmuRecipe) -> list:
    """Paths (relative to the repository) of the modules of PACKAGES that the slave script imports,
    directly or through each other, lazily inside functions too (stdlib modulefinder reads the
    bytecode): what the FMU packs. An FMU carries only its own code, not every slave's."""
    roots = recipe.roots()
    finder = modulefinder.ModuleFinder(path=[str(REPO)] + ([str(recipe.user_root)] if recipe.user_packages else []))
    finder.run_script(str(recipe.script))
    return sorted(Path(module.__file__).relative_to(roots[name.split(".")[0]]) for name, module in finder.modules.items()
                  if name.split(".")[0] in roots and module.__file__)


def vendor_package_name(recipe: FmuRecipe, modules: list) -> str:
    """Private top-level package of one FMU build: model identifier + hash of the slave script
    and of every packed module (`modules`, as packed_modules gives them)."""
    digest = hashlib.sha256()
    roots = recipe.roots()
    for label, path in [(recipe.script.name, recipe.script)] + [(str(rel), roots[_top_level(rel)] / rel) for rel in modules]:
        digest.update(label.encode())
        digest.update(path.read_bytes())
    return f"_hydroarm_{recipe.model_identifier}_{digest.hexdigest()[:10]}"


def _top_level(rel: Path) -> str:
    """The top-level module name of a packed module's path relative to its root."""
    return rel.parts[0][:-3] if len(rel.parts) == 1 and rel.suffix == ".py" else rel.parts[0]


def rewrite_imports(source: str, vendor: str, packages=PACKAGES) -> str:
    """Point 'from plant_fmu ...' (and the other packages) at the vendor package.

    Packed code imports with 'from X import ...' only: a plain 'import X.y' is rewritten too, but
    the name it binds then changes, so tests/test_fmu_isolation.py keeps that form out (and
    fmu_build/user_controller.py refuses it in a user's law)."""
    pattern = re.compile(r"^(\s*)(from|import)\s+(" + "|".join(map(re.escape, packages)) + r")\b", re.MULTILINE)
    return pattern.sub(lambda m: f"{m.group(1)}{m.group(2)} {vendor}.{m.group(3)}", source)


def build_fmu(recipe: FmuRecipe, out_dir: Path) -> Path:
    """Build one FMU into out_dir; returns its path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    dest = out_dir / f"{recipe.model_identifier}.fmu"
    modules = packed_modules(recipe)
    vendor = vendor_package_name(recipe, modules)
    with tempfile.TemporaryDirectory(prefix="hydroarm_build_") as staging:
        staging = Path(staging)
        vendor_dir = staging / vendor
        vendor_dir.mkdir()
        (vendor_dir / "__init__.py").write_text('"""hydroarm code packed for one FMU build."""\n')
        roots = recipe.roots()
        for rel in modules:
            (vendor_dir / rel).parent.mkdir(parents=True, exist_ok=True)
            (vendor_dir / rel).write_text(rewrite_imports((roots[_top_level(rel)] / rel).read_text(), vendor, tuple(roots)))
        for package in {rel.parts[0] for rel in modules if len(rel.parts) > 1}:
            # A namespace package of the user's (no __init__.py) gets one, as the vendor copy needs.
            init = vendor_dir / package / "__init__.py"
            if not init.exists():
                init.write_text("")
        script = staging / recipe.script.name
        script.write_text(rewrite_imports(recipe.script.read_text(), vendor, tuple(roots)))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                FmuBuilder.build_FMU(script, dest=dest, project_files=[vendor_dir])
        finally:
            # pythonfmu imports the script to write the modelDescription; forget it and the
            # vendor package so that a later build in this process reads the sources anew.
            for name in [n for n in sys.modules if n == script.stem or n == vendor or n.startswith(vendor + ".")]:
                del sys.modules[name]
            while str(staging) in sys.path:
                sys.path.remove(str(staging))
    pack_runtime_code(dest)
    # The plant's native kernel beside the packed native_kernel.py, in the FMUs that integrate the
    # model (the FMI 3.0 build copies the resources as they are).
    if uses_kernel(modules):
        pack_kernel(dest, vendor)
    # Our layer for every platform, in the folders FMI 2.0 names (native_shim.PLATFORM_FOLDERS).
    if install_native_shim(dest, recipe.model_identifier, PLATFORM_FOLDERS["2.0"]):
        add_runtime_note(dest)
    return dest


def add_runtime_note(fmu_path: Path) -> None:
    """Append RUNTIME_NOTE to the description of the FMU's modelDescription.xml (in place).

    Only the attribute's text changes: the file is otherwise kept byte for byte."""
    fmu_path = Path(fmu_path)
    with zipfile.ZipFile(fmu_path) as zin:
        xml = zin.read("modelDescription.xml").decode("utf-8")
    match = _ROOT_DESCRIPTION.search(xml)
    if match is None:
        # A slave without a description (pythonfmu then writes no attribute): the note is all of it.
        root = _ROOT_ELEMENT.search(xml)
        if root is None:
            raise ValueError(f"{fmu_path}: modelDescription.xml has no fmiModelDescription element")
        xml = xml[: root.end()] + f" description={quoteattr(RUNTIME_NOTE)}" + xml[root.end():]
    else:
        old = unescape(match.group(2)[1:-1], {"&quot;": '"', "&apos;": "'"})
        if RUNTIME_NOTE in old:
            return
        new_text = f"{old.rstrip().rstrip('.')}. {RUNTIME_NOTE}" if old.strip() else RUNTIME_NOTE
        xml = xml[: match.start(2)] + quoteattr(new_text) + xml[match.end(2):]
    with zipfile.ZipFile(fmu_path) as zin:
        rewrite_fmu(fmu_path, ((item, xml.encode("utf-8") if item.filename == "modelDescription.xml" else zin.read(item.filename))
                               for item in zin.infolist()))


def build_all(out_dir: Path) -> list:
    """Build every FMU of the project: FMI 2.0 into out_dir, FMI 3.0 into out_dir/fmi3
    (fmu_build/fmi3_build.py); returns their paths, the FMI 2.0 ones first."""
    fmi2 = [build_fmu(recipe, Path(out_dir)) for recipe in RECIPES]
    fmi3 = [build_fmi3_fmu(path, Path(out_dir) / FMI3_SUBDIR) for path in fmi2]
    return fmi2 + [path for path in fmi3 if path is not None]
