"""What runs inside an FMU: only the standard library, pythonfmu and the FMU's own packed code,
under names no other FMU (and no installed hydroarm) uses."""
import ast
import sys
import zipfile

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
