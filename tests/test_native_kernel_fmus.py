"""The native kernel inside the FMUs: every result column of a closed loop through the FMUs is
identical with kernel = python on the plant and the controller and without it (the default,
native), on both paper scenarios and three real-oil points, Gauss-Seidel and Jacobi; and an FMU
whose kernel cannot load says so once and runs the Python model (the same numbers)."""
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from bench.real_oil_envelope import ENVELOPE, latin_hypercube
from orchestrator.core.simulation import simulate

PYTHON = {"plant": {"kernel": "python"}, "controller": {"kernel": "python"}}
# Three points of the real-oil hypercube drawn with a seed no choice was made on (the envelope's
# own is 20261218; this one was drawn for this test and looked at only after it passed).
REAL_OIL = latin_hypercube(3, 25)
STOP_TIME = 0.6  # s: past the start-up move, the relief and the first reversals of the sine


def _columns(run):
    assert run.complete, run.message
    return {name: run.result[name].tobytes() for name in run.result.dtype.names}


def _with(overrides, plant=None):
    merged = {component: dict(values) for component, values in overrides.items()}
    if plant:
        merged.setdefault("plant", {}).update(plant)
    return merged


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("case", ["sine", "step"] + [f"real_oil_{k}" for k in range(3)])
def test_every_column_is_the_pythons(case, algorithm, fmu_dir, scenarios_dir):
    if case.startswith("real_oil"):
        plant, scenario = REAL_OIL[int(case[-1])], ("sine", "step")[int(case[-1]) % 2]
    else:
        plant, scenario = None, case
    runs = [simulate(scenarios_dir / f"{scenario}.toml", overrides=_with(overrides, plant), algorithm=algorithm,
                     stop_time=STOP_TIME, fmu_dir=fmu_dir)
            for overrides in ({}, PYTHON)]
    assert runs[0].parameters["plant"]["kernel"] == "native" and runs[1].parameters["plant"]["kernel"] == "python"
    native, python = (_columns(run) for run in runs)
    assert native.keys() == python.keys()
    assert [name for name in native if native[name] != python[name]] == []
    assert np.ptp(runs[0].result["plant.theta"]) > 0.01  # the arm moved


def test_a_kernel_that_cannot_load_is_logged_once_and_the_python_runs(fmu_dir, scenarios_dir, tmp_path):
    """The plant and controller FMUs without their kernel libraries: one log line each, then the
    same results as with the kernel. Each run in a fresh process (in this one, an FMU with the
    same sources shares the packed modules of the first one loaded, and with them its kernel)."""
    folder = tmp_path / "fmus"
    shutil.copytree(fmu_dir, folder, ignore=shutil.ignore_patterns("fmi3"))
    for name in ("HydraulicArm", "SlidingModeController"):
        path = folder / f"{name}.fmu"
        with zipfile.ZipFile(path) as zin:
            items = [(item, zin.read(item)) for item in zin.infolist() if "/plant_fmu/kernel/" not in item.filename]
        assert len(items) + 3 == len(zipfile.ZipFile(fmu_dir / f"{name}.fmu").infolist())  # the three platforms' kernels
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zout:
            for item, data in items:
                zout.writestr(item, data)
    runs = {}
    for label, fmus in (("without", folder), ("with", fmu_dir)):
        p = subprocess.run([sys.executable, "-m", "orchestrator.cli", "simulate", str(scenarios_dir / "sine.toml"),
                            "--fmu-dir", str(fmus), "--stop-time", "0.2", "--out", str(tmp_path / label)],
                           capture_output=True, text=True, timeout=600)
        assert p.returncode == 0, p.stdout + p.stderr
        runs[label] = [line for line in (p.stdout + p.stderr).splitlines() if "kernel = native unavailable" in line]
    assert (tmp_path / "without" / "results.csv").read_bytes() == (tmp_path / "with" / "results.csv").read_bytes()
    assert runs["with"] == []
    assert len(runs["without"]) == 2, runs
    assert sorted(line.split(":")[0] for line in runs["without"]) == ["hydroarm.fmu.controller", "hydroarm.fmu.plant"]
    assert all(line.endswith("/x86_64-linux/hydroarm_kernel.so not found") for line in runs["without"]), runs


def test_every_fmu_that_integrates_the_model_packs_every_targets_kernel(fmu_dir):
    """FMI 2.0 and 3.0: the FMUs that pack native_kernel.py carry the kernel of each of the three
    targets, the very library the build makes from this model (the Model Exchange plant too:
    its layer calls the kernel for the derivatives and indicators); the others carry none."""
    from fmu_build.builder import RECIPES, packed_modules
    from fmu_build.kernel_build import KERNEL_DIR, build_kernel, kernel_file_name, uses_kernel
    from fmu_build.native_shim import TARGETS

    users = {recipe.model_identifier for recipe in RECIPES if uses_kernel(packed_modules(recipe))}
    assert users == {"HydraulicArm", "HydraulicArmME", "SlidingModeController"}
    libraries = {name: build_kernel(target).read_bytes() for name, target in TARGETS.items()}
    for folder in (fmu_dir, fmu_dir / "fmi3"):
        for recipe in RECIPES:
            with zipfile.ZipFile(folder / f"{recipe.model_identifier}.fmu") as z:
                kernels = {item: z.read(item) for item in z.namelist() if f"/plant_fmu/{KERNEL_DIR}/" in item}
            if recipe.model_identifier not in users:
                assert kernels == {}, (folder.name, recipe.model_identifier)
                continue
            for name, target in TARGETS.items():
                found = [item for item in kernels if item.startswith("resources/")
                         and item.endswith(f"/plant_fmu/{KERNEL_DIR}/{name}/{kernel_file_name(target)}")]
                assert len(found) == 1, (folder.name, recipe.model_identifier, name, sorted(kernels))
                assert kernels[found[0]] == libraries[name], (folder.name, recipe.model_identifier, name)
            assert len(kernels) == len(TARGETS)


def test_a_build_that_cannot_make_a_targets_kernel_stops(fmu_dir, tmp_path, monkeypatch):
    """No FMU ships without one of its platforms' kernels: pack_kernel raises, naming the target,
    and leaves the FMU as it was."""
    from fmu_build import kernel_build
    from fmu_build.native_shim import NativeShimError

    built = kernel_build.build_kernel

    def no_aarch64(target=None, dest=None):
        if target is not None and target.name == "aarch64-linux":
            raise NativeShimError("no C compiler found for aarch64-linux")
        return built(target, dest)

    monkeypatch.setattr(kernel_build, "build_kernel", no_aarch64)
    fmu = tmp_path / "HydraulicArm.fmu"
    shutil.copy(fmu_dir / "HydraulicArm.fmu", fmu)
    before = fmu.read_bytes()
    with zipfile.ZipFile(fmu) as z:
        vendor = next(item.split("/")[1] for item in z.namelist() if item.endswith("/plant_fmu/native_kernel.py"))
    with pytest.raises(NativeShimError, match=r"^HydraulicArm.fmu: the native kernel for aarch64-linux cannot be built "
                                              r"\(no C compiler found for aarch64-linux\); the FMU would run the Python"):
        kernel_build.pack_kernel(fmu, vendor)
    assert fmu.read_bytes() == before
