"""The closed loop on aarch64 bit for bit (issue 25): plant, SMC and trajectory, on both paper
scenarios in Gauss-Seidel and in Jacobi and on the three real-oil points of
tests/test_native_kernel_fmus.py, run by our C master
(tests/data/fmi2_closed_loop_host.c, which makes the orchestrator's FMI calls in its order:
orchestrator.core.algorithm.calls_of_a_point) with the FMUs' aarch64-linux layer and kernel under
`qemu-aarch64 -L /` and Debian's arm64 CPython. Every column of every row has the float64 bits of
the orchestrator's run on x86-64, whether the plant's and the controller's kernel is native or
python, on either side. The same host built for x86-64 gives them too, so the host replays the
orchestrator's calls, and a difference under qemu would be the platform's.

The module's name says aarch64, not arm64: CI's bare-machine pass (qemu-user hidden) expects every
test whose id contains "arm64" to skip, and the x86-64 replay here runs there."""
import shutil
import struct
import subprocess

import numpy as np
import pytest

from bench.real_oil_envelope import latin_hypercube
from orchestrator.core.algorithm import calls_of_a_point
from orchestrator.core.scenario import COMPONENTS
from orchestrator.core.simulation import load_system, resolve_scenario, simulate, start_values
from orchestrator.core.system import value_type
from test_cross_platform import ARM64_LIBPYTHON, FOLDERS, _compile_for, qemu_aarch64  # noqa: F401 -- a fixture
from test_native_shim import DATA, _extract

HOST = DATA / "fmi2_closed_loop_host.c"
STOP_TIME = 2.0  # s: 400 steps, the start-up move, the sine's first rise and its top (qemu: about 2 s a run)
PYTHON = {"plant": {"kernel": "python"}, "controller": {"kernel": "python"}}


def _u64(value: float) -> int:
    return struct.unpack("<Q", struct.pack("<d", value))[0]


def closed_loop_plan(scenario, fmu_dir, unzipped, platform_folder, overrides=None, algorithm=None, stop_time=STOP_TIME):
    """(plan text, column names) for fmi2_closed_loop_host: the run of `simulate(scenario,
    overrides=..., algorithm=..., stop_time=..., fmu_dir=...)` as the orchestrator makes it, its values,
    connections and calls taken from the orchestrator's own functions. unzipped: component ->
    the folder its FMU is extracted in; platform_folder: binaries/<this> of the library to load."""
    sc = resolve_scenario(scenario, overrides=overrides, algorithm=algorithm, stop_time=stop_time, fmu_dir=fmu_dir)
    components, connections = load_system(sc)
    assert sc.disturbance.kind == "none", "the host drives tau_ext from the values the plan lists"
    values = start_values(sc, components)
    lines, columns = [], ["time"]
    column_of = {}
    for index, comp in enumerate(COMPONENTS):
        c = components[comp]
        md = c.model_description
        folder = unzipped[comp]
        lines.append(f"load {folder / 'binaries' / platform_folder / md.coSimulation.modelIdentifier}.so")
        lines.append(f"instantiate {index} {comp} {md.guid} {folder / 'resources'}")
        lines.append(f"setup {index} {_u64(sc.stop_time):016x}")
        for name, value in values[comp].items():
            var = c.variable(name)
            kind = value_type(var)
            if kind == "Real":
                lines.append(f"real {index} {var.valueReference} {_u64(float(value)):016x}")
            elif kind == "Integer":
                lines.append(f"integer {index} {var.valueReference} {int(value)}")
            elif kind == "Boolean":
                lines.append(f"boolean {index} {var.valueReference} {int(bool(value))}")
            else:
                assert "\n" not in value, value  # the host takes a string to the end of its line
                lines.append(f"string {index} {var.valueReference} {value}")
        lines.append(f"init {index}")
    for index, comp in enumerate(COMPONENTS):
        outputs = [v for v in components[comp].outputs if value_type(v) == "Real"]
        lines.append(f"outputs {index} " + " ".join(str(v.valueReference) for v in outputs))
        for v in outputs:
            column_of[f"{comp}.{v.name}"] = len(columns)
            columns.append(f"{comp}.{v.name}")
    n = int(round(sc.stop_time / sc.step))
    driven = []
    if "tau_ext" in components["plant"].variables and not any(t == "plant.tau_ext" for _, t in connections):
        driven.append(("plant", "tau_ext"))
        lines.append("driven " + " ".join(f"{_u64(sc.disturbance.torque(k * sc.step)):016x}" for k in range(n + 1)))
        column_of["plant.tau_ext"] = len(columns)
        columns.append("plant.tau_ext")
    fed = {comp: [] for comp in COMPONENTS}
    for source, target in connections:
        comp, _, var = target.partition(".")
        fed[comp].append((var, column_of[source]))
    for comp, var in driven:
        fed[comp].append((var, column_of[f"{comp}.{var}"]))
    for index, comp in enumerate(COMPONENTS):
        if fed[comp]:
            lines.append(f"inputs {index} " + " ".join(f"{components[comp].variable(var).valueReference} {column}"
                                                      for var, column in fed[comp]))
    ordered = [components[comp] for comp in COMPONENTS]
    calls = calls_of_a_point(ordered, connections, sc.algorithm, {comp for comp in COMPONENTS if fed[comp]})
    lines.append("calls " + " ".join(f"{kind} {COMPONENTS.index(name)}" for kind, name in calls))
    lines.append(f"run {n} {_u64(sc.step):016x}")
    return "\n".join(lines) + "\n", columns


def host_rows(stdout: str) -> np.ndarray:
    """The host's rows as float64 bits (uint64), one row per communication point."""
    rows = [[int(word, 16) for word in line.split()[2:]] for line in stdout.splitlines() if line.startswith("row ")]
    return np.array(rows, dtype=np.uint64)


def differences(run, columns, rows) -> list:
    """[(column, first differing row, orchestrator value, host value, relative difference)]."""
    out = []
    for j, name in enumerate(columns):
        mine = run.result[name].astype(np.float64).view(np.uint64)
        where = np.nonzero(mine != rows[:, j])[0]
        if len(where):
            k = int(where[0])
            a, b = float(run.result[name][k]), float(rows[k, j:j + 1].view(np.float64)[0])
            out.append((name, k, a.hex(), b.hex(), abs(a - b) / max(abs(a), abs(b), 1e-300)))
    return out


# (scenario, algorithm, plant values): both paper scenarios in Gauss-Seidel and in Jacobi, and the
# three real-oil points of tests/test_native_kernel_fmus.py (seed 25; the first is beta_e 3.11e9 Pa
# with 0.93 % air, so the air's branch of the model runs), point k on the sine for even k and on
# the step for odd k, as there.
CASES = {"sine": ("sine", "gauss-seidel", {}), "step": ("step", "gauss-seidel", {}), "sine-jacobi": ("sine", "jacobi", {}),
         "step-jacobi": ("step", "jacobi", {}),
         **{f"real-oil-{k}": (("sine", "step")[k % 2], "gauss-seidel", point) for k, point in enumerate(latin_hypercube(3, 25))}}
KERNELS = {"native": {}, "python": PYTHON}


def overrides(kernel, plant):
    merged = {component: dict(values) for component, values in KERNELS[kernel].items()}
    merged.setdefault("plant", {}).update(plant)
    return merged


@pytest.fixture(scope="module")
def orchestrator_runs(fmu_dir, scenarios_dir):
    """The x86-64 reference: the orchestrator's runs of each case, kernels native and python."""
    runs = {}
    for case, (scenario, algorithm, plant) in CASES.items():
        for label in KERNELS:
            run = simulate(scenarios_dir / f"{scenario}.toml", overrides=overrides(label, plant), algorithm=algorithm,
                           stop_time=STOP_TIME, fmu_dir=fmu_dir)
            assert run.complete, run.message
            assert run.parameters["plant"]["kernel"] == label and run.parameters["controller"]["kernel"] == label
            assert all(run.parameters["plant"][name] == value for name, value in plant.items())
            assert np.ptp(run.result["plant.theta"]) > 0.05  # the arm moved (rad)
            runs[case, label] = run
    return runs


@pytest.fixture(scope="module")
def unzipped(fmu_dir, tmp_path_factory):
    from orchestrator.core.simulation import DEFAULT_FMU_FILES

    return {comp: _extract(fmu_dir / DEFAULT_FMU_FILES[comp], tmp_path_factory.mktemp(f"loop_{comp}")) for comp in COMPONENTS}


def _run_host(command, plan, tmp_path, **env):
    path = tmp_path / "plan.txt"
    path.write_text(plan)
    base = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    p = subprocess.run(command + [str(path)], capture_output=True, text=True, env={**base, **env}, timeout=600)
    assert p.returncode == 0 and p.stdout.endswith("done\n"), p.stdout[-3000:] + p.stderr[-3000:]
    return p


def _unavailable(stdout):
    return [line for line in stdout.splitlines() if line.startswith("LOG ") and "kernel = native unavailable" in line]


def test_the_host_replays_the_orchestrator_on_x86_64(orchestrator_runs, fmu_dir, scenarios_dir, unzipped, tmp_path):
    host = _compile_for("x86_64-linux", tmp_path / "closed_loop_host", HOST, "-ldl")
    for case, (scenario, algorithm, plant) in CASES.items():
        plan, columns = closed_loop_plan(scenarios_dir / f"{scenario}.toml", fmu_dir, unzipped, FOLDERS["x86_64-linux"],
                                         overrides("native", plant), algorithm)
        p = _run_host([str(host)], plan, tmp_path)
        assert _unavailable(p.stdout) == []
        rows = host_rows(p.stdout)
        run = orchestrator_runs[case, "native"]
        assert sorted(columns) == sorted(run.result.dtype.names) and rows.shape == (len(run.result), len(columns))
        assert differences(run, columns, rows) == [], case


@pytest.fixture(scope="module")
def arm64_host(qemu_aarch64, tmp_path_factory):  # noqa: F811
    return qemu_aarch64 + [str(_compile_for("aarch64-linux", tmp_path_factory.mktemp("arm64_loop") / "closed_loop_host", HOST,
                                            "-ldl"))]


@pytest.mark.parametrize("kernel", list(KERNELS))
@pytest.mark.parametrize("case", list(CASES))
def test_the_closed_loop_on_arm64_is_x86_64s_bit_for_bit(case, kernel, arm64_host, orchestrator_runs, fmu_dir, scenarios_dir,
                                                        unzipped, tmp_path):
    """Every column of every row of the aarch64 run (kernel native: the aarch64 kernel; python:
    the Python model in arm64 CPython) has the bits of the x86-64 orchestrator's, with either
    kernel there."""
    scenario, algorithm, plant = CASES[case]
    plan, columns = closed_loop_plan(scenarios_dir / f"{scenario}.toml", fmu_dir, unzipped, FOLDERS["aarch64-linux"],
                                     overrides(kernel, plant), algorithm)
    p = _run_host(arm64_host, plan, tmp_path, HYDROARM_PYTHON=ARM64_LIBPYTHON)
    assert _unavailable(p.stdout) == []  # kernel native: the aarch64 kernel ran, not the Python
    rows = host_rows(p.stdout)
    assert np.isfinite(rows.view(np.float64)).all()
    for label in KERNELS:
        run = orchestrator_runs[case, label]
        assert rows.shape == (len(run.result), len(columns)), label
        assert differences(run, columns, rows) == [], label


def test_without_its_aarch64_kernel_the_arm64_run_says_so(arm64_host, fmu_dir, scenarios_dir, unzipped, tmp_path):
    """The check above has teeth: with the aarch64 kernels taken out of the plant and the
    controller, each logs that it runs the Python model (and the numbers stay the same)."""
    stripped = {}
    for comp, folder in unzipped.items():
        stripped[comp] = tmp_path / comp
        shutil.copytree(folder, stripped[comp])
        for library in stripped[comp].glob("resources/*/plant_fmu/kernel/aarch64-linux/*.so"):
            library.unlink()
    plan, _ = closed_loop_plan(scenarios_dir / "sine.toml", fmu_dir, stripped, FOLDERS["aarch64-linux"], stop_time=0.05)
    p = _run_host(arm64_host, plan, tmp_path, HYDROARM_PYTHON=ARM64_LIBPYTHON)
    assert [line.split()[2] for line in _unavailable(p.stdout)] == ["instance=controller", "instance=plant"], p.stdout[-3000:]
