"""What runs inside an FMU: only the standard library, pythonfmu and the FMU's own packed code,
under names no other FMU (and no installed hydroarm) uses."""
import ast
import sys
import zipfile
from pathlib import Path

import pytest

from fmu_build.builder import RECIPES, rewrite_imports


def packed_sources(fmu_path):
    with zipfile.ZipFile(fmu_path) as archive:
        return {name: archive.read(name).decode() for name in archive.namelist()
                if name.startswith("resources/") and name.endswith(".py")}


def imported_top_levels(source):
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module.split(".")[0]


@pytest.mark.parametrize("recipe", RECIPES, ids=lambda r: r.model_identifier)
def test_fmu_imports_only_stdlib_and_packed_code(fmu_dir, recipe):
    sources = packed_sources(fmu_dir / f"{recipe.model_identifier}.fmu")
    vendors = {name.split("/")[1] for name in sources if name.count("/") >= 3 and name.split("/")[1].startswith("_hydroarm_")}
    assert len(vendors) == 1, vendors
    allowed = set(sys.stdlib_module_names) | {"pythonfmu"} | vendors
    for name, source in sources.items():
        if name.startswith("resources/pythonfmu/"):
            continue  # pythonfmu's own package, packed by pythonfmu
        bad = set(imported_top_levels(source)) - allowed
        assert not bad, f"{name} imports {bad}"


def test_each_fmu_has_its_own_package_name(fmu_dir):
    names = []
    for recipe in RECIPES:
        sources = packed_sources(fmu_dir / f"{recipe.model_identifier}.fmu")
        names.append({n.split("/")[1] for n in sources if n.split("/")[1].startswith("_hydroarm_")}.pop())
    assert len(set(names)) == len(RECIPES)
    assert all(recipe.model_identifier in name for recipe, name in zip(RECIPES, names))


def test_rewrite_imports():
    src = "from plant_fmu import arm_model\nimport slave_support.specs\n    from controller_fmu.x import y\nfrom plant_fmu_extra import z\n"
    out = rewrite_imports(src, "_v")
    assert out == "from _v.plant_fmu import arm_model\nimport _v.slave_support.specs\n    from _v.controller_fmu.x import y\nfrom plant_fmu_extra import z\n"


def test_packed_packages_use_from_imports_only():
    """'import plant_fmu.x' would bind another name once rewritten; only 'from ... import' is safe."""
    import re

    from fmu_build.builder import PACKAGES, REPO

    pattern = re.compile(r"^\s*import\s+(" + "|".join(PACKAGES) + r")\b", re.MULTILINE)
    for package in PACKAGES:
        for path in (REPO / package).glob("*.py"):
            assert not pattern.search(path.read_text()), path


# --- what an FMU carries (fmu_build/builder.py packed_modules, fmu_build/runtime_code.py) ------
def vendored_modules(fmu_path):
    """{"plant_fmu/arm_model.py", ...}: the repository modules packed under the FMU's vendor package."""
    return {name.split("/", 2)[2] for name in packed_sources(fmu_path)
            if name.split("/")[1].startswith("_hydroarm_") and name.count("/") >= 3}


def test_each_fmu_packs_the_modules_its_slave_imports_and_no_other(fmu_dir):
    packed = {recipe.model_identifier: vendored_modules(fmu_dir / f"{recipe.model_identifier}.fmu") for recipe in RECIPES}
    # Worked out by reading the slaves' imports: the plant needs no controller code, the
    # trajectory no plant and no controller code (the reference specs it shares with the
    # controllers are slave_support's), the controllers no trajectory code, the PID the plant's model for its gain rule and feed-forward (not the SMC's rule) but not its
    # integrators; the SMC predicts with the plant's model.
    assert not any(m.startswith("controller_fmu/") for m in packed["HydraulicArm"])
    assert {"plant_fmu/arm_model.py", "plant_fmu/ode_solvers.py", "plant_fmu/arm_integration.py"} <= packed["HydraulicArm"]
    assert not any(m.startswith("plant_fmu/") for m in packed["Trajectory"])
    assert not any(m.startswith("controller_fmu/") for m in packed["Trajectory"])
    assert {"trajectory_fmu/trajectory_shapes.py", "slave_support/reference_signals.py"} <= packed["Trajectory"]
    assert not any(m.startswith("trajectory_fmu/") for name in ("HydraulicArm", "SlidingModeController", "PIDController")
                   for m in packed[name])
    assert "slave_support/reference_signals.py" in packed["SlidingModeController"]
    assert "plant_fmu/arm_model.py" in packed["PIDController"]
    assert "controller_fmu/smc_gain_rule.py" not in packed["PIDController"]  # the plant facts are the plant model's
    assert not {"plant_fmu/ode_solvers.py", "plant_fmu/arm_integration.py"} & packed["PIDController"]
    assert {"plant_fmu/arm_model.py", "controller_fmu/sliding_mode_law.py"} <= packed["SlidingModeController"]
    assert "controller_fmu/pid_law.py" not in packed["SlidingModeController"]
    assert "controller_fmu/sliding_mode_law.py" not in packed["PIDController"]


@pytest.mark.parametrize("recipe", RECIPES, ids=lambda r: r.model_identifier)
def test_every_import_of_packed_code_finds_a_packed_module(fmu_dir, recipe):
    """Statically, lazy imports inside functions included: a module left out would only fail at
    run time, on the path that imports it."""
    sources = packed_sources(fmu_dir / f"{recipe.model_identifier}.fmu")
    vendor = {n.split("/")[1] for n in sources if n.split("/")[1].startswith("_hydroarm_")}.pop()
    for name, source in sources.items():
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith(vendor + "."):
                parts = node.module.split(".")
                if len(parts) == 2:  # from vendor.package import module
                    wanted = [f"resources/{vendor}/{parts[1]}/{alias.name}.py" for alias in node.names]
                else:
                    wanted = [f"resources/{'/'.join(parts)}.py"]
                missing = [w for w in wanted if w not in sources]
                assert not missing, f"{name} imports {node.module}: {missing} not packed"


@pytest.mark.parametrize("recipe", RECIPES, ids=lambda r: r.model_identifier)
def test_pythonfmu_is_packed_without_its_builder(fmu_dir, recipe):
    from fmu_build.runtime_code import BUILD_ONLY_MODULES

    sources = packed_sources(fmu_dir / f"{recipe.model_identifier}.fmu")
    assert not [m for m in BUILD_ONLY_MODULES if f"resources/pythonfmu/{m}" in sources]
    assert "resources/pythonfmu/fmi2slave.py" in sources


def test_runtime_init_exports_what_pythonfmus_own_does_but_its_builder():
    import pythonfmu

    from fmu_build.runtime_code import RUNTIME_INIT

    def exported(source):
        return {alias.asname or alias.name for node in ast.parse(source).body if isinstance(node, ast.ImportFrom)
                for alias in node.names}

    own = (Path(pythonfmu.__file__)).read_text()
    assert exported(RUNTIME_INIT) == exported(own) - {"FmuBuilder"}


@pytest.mark.parametrize("recipe", RECIPES, ids=lambda r: r.model_identifier)
def test_every_packed_source_has_a_checked_hash_pyc_of_itself(fmu_dir, recipe):
    """PEP 552 header: magic of this interpreter, flags 0b11 (hash-based, checked), then the
    source hash; the importer compiles again if the source next to it differs."""
    import importlib.util

    from fmu_build.runtime_code import _pyc_name

    with zipfile.ZipFile(fmu_dir / f"{recipe.model_identifier}.fmu") as archive:
        names = set(archive.namelist())
        sources = [n for n in names if n.startswith("resources/") and n.endswith(".py")]
        assert len(sources) > 10
        for name in sources:
            pyc_name = _pyc_name(name)
            assert pyc_name in names, f"no {pyc_name}"
            header = archive.read(pyc_name)[:16]
            assert header[:4] == importlib.util.MAGIC_NUMBER
            assert int.from_bytes(header[4:8], "little") == 0b11
            assert header[8:16] == importlib.util.source_hash(archive.read(name)), name
        assert len([n for n in names if n.endswith(".pyc")]) == len(sources)


# Run in a fresh interpreter: instantiate the plant FMU from an extracted folder and report which
# packed modules the importer compiled from source, and whether the edited marker is seen.
_INSTANTIATE_AND_REPORT = """
import importlib._bootstrap_external as external, json, sys
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
folder, fmu = sys.argv[1], sys.argv[2]
compiled = []
original = external.SourceLoader.source_to_code
def recording(self, data, path, *args, **kwargs):
    compiled.append(path)
    return original(self, data, path, *args, **kwargs)
external.SourceLoader.source_to_code = recording
md = read_model_description(fmu)
slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
slave.instantiate()
model = [m for n, m in sys.modules.items() if n.endswith(".plant_fmu.arm_model")]
print(json.dumps({"compiled": [p for p in compiled if p.startswith(folder)],
                  "edited": bool(model) and getattr(model[0], "EDITED_AFTER_PACKING", False)}))
slave.freeInstance()
"""


def test_instantiation_compiles_no_packed_module_and_an_edited_source_wins(fmu_dir, tmp_path):
    """The packed .pyc files are what the interpreter loads (nothing is compiled at
    fmi2Instantiate); a resource edited after packing is compiled and used, never shadowed."""
    import json
    import subprocess

    fmu = fmu_dir / "HydraulicArm.fmu"
    folder = tmp_path / "extracted"
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder)

    def instantiate():
        proc = subprocess.run([sys.executable, "-c", _INSTANTIATE_AND_REPORT, str(folder), str(fmu)],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        return json.loads(proc.stdout.strip().splitlines()[-1])

    first = instantiate()
    assert first == {"compiled": [], "edited": False}
    model = next(folder.glob("resources/_hydroarm_*/plant_fmu/arm_model.py"))
    model.write_text(model.read_text() + "\nEDITED_AFTER_PACKING = True\n")
    second = instantiate()
    assert second["edited"] is True
    assert second["compiled"] == [str(model)]


def test_runtime_packing_is_idempotent_and_refuses_an_unknown_pythonfmu(fmu_dir, tmp_path):
    import shutil

    from fmu_build.runtime_code import PYTHONFMU_DIR, pack_runtime_code, runtime_entries

    fmu = tmp_path / "Trajectory.fmu"
    shutil.copy(fmu_dir / "Trajectory.fmu", fmu)
    before = fmu.read_bytes()
    pack_runtime_code(fmu)  # already packed at build time: left as it is
    assert fmu.read_bytes() == before
    other = tmp_path / "other.fmu"
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(other, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            zout.writestr(item, b"from .fmi2slave import Fmi2Slave\n" if item.filename == PYTHONFMU_DIR + "__init__.py" else data)
    with zipfile.ZipFile(other) as archive, pytest.raises(ValueError, match="not pythonfmu 0.7.0's"):
        runtime_entries(archive)
