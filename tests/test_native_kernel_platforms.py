"""The native kernel's other platforms, as the FMUs carry them: the aarch64-linux library under
qemu-aarch64 gives the x86-64 Python model's numbers bit for bit (right-hand sides with their
details on states reaching every branch, macro steps of dopri5, rk4x1 and rk4x4); the
x86_64-windows DLL loads and runs under wine with ucrtbase's math handed over. What is not
tested here: bit equality on Windows, which needs a Windows CPython (docs/performance.md,
"Windows")."""
import math
import random
import re
import struct
import subprocess

import pytest

from fmu_build.kernel_build import build_kernel
from fmu_build.native_shim import TARGETS
from plant_fmu import arm_model, native_kernel
from plant_fmu.arm_integration import ERROR_FLOORS, ArmIntegrator
from system_packages import require_program
from test_cross_platform import _compile_for, _windows_path
from test_native_kernel import random_state
from test_native_shim import DATA

PROBE = DATA / "kernel_probe.c"


def bits(values):
    return [struct.pack("<d", v).hex() for v in values]


def _line(kind, P, cfg, io):
    return " ".join([kind, str(len(P)), str(len(cfg)), str(len(io))] + [float(v).hex() for v in (*P, *cfg, *io)])


def requests(seed=7, count=300):
    """(request lines, what the Python model gives for each)."""
    k = native_kernel.load()
    rng = random.Random(seed)
    lines, expected = [], []
    for air, stroke in ((0.0, 1.0), (0.02, 0.3)):
        p = arm_model.default_parameters()
        p.update(air_fraction=air, L0=stroke)
        f = arm_model.make_derivatives(p)
        P = list(k.parameters(f))
        for _ in range(count):
            state, u = random_state(rng, p), (rng.uniform(-60.0, 60.0), rng.uniform(-300.0, 300.0))
            rates, details = f(state, *u, True)
            lines.append(_line("d", P, [len(k.detail_names)], [*state, *u] + [0.0] * (5 + len(k.detail_names))))
            expected.append(("d", [*state, *u, *rates, *details.values()]))
    p = arm_model.default_parameters()
    f = arm_model.make_derivatives(p)
    P = list(k.parameters(f))
    for solver, substeps in (("dopri5", 1), ("rk4", 1), ("rk4", 4)):
        arm = ArmIntegrator(p, solver=solver, rk4_substeps=substeps, kernel="python")
        for _ in range(count // 3):
            state = (rng.uniform(-0.3, 0.9), rng.uniform(-1.5, 1.5), rng.uniform(-1e5, 3.6e7), rng.uniform(-1e5, 3.6e7),
                     rng.uniform(-0.01, 0.01))
            h_next, i_valve, tau = 10 ** rng.uniform(-6.0, -2.5), rng.uniform(-80.0, 80.0), rng.uniform(-200.0, 200.0)
            arm.state, arm.h_next, arm.internal_steps, arm.rejected_steps = state, h_next, 0, 0
            arm.advance(0.005, i_valve, tau)
            if not all(map(math.isfinite, arm.state)):
                continue  # the kernel hands such a step back (its own test)
            if solver == "dopri5":
                cfg = [1e-6, *ERROR_FLOORS, p["p_vapor"], 100000.0, 0.0, arm_model.relief_setting(p)]
                lines.append(_line("p", P, cfg, [*state, 0.005, h_next, i_valve, tau] + [0.0] * 30))
                expected.append(("p", [*arm.state, arm.h_next, float(arm.internal_steps), float(arm.rejected_steps)]))
            else:
                lines.append(_line("k", P, [float(substeps), p["p_vapor"], 0.0, arm_model.relief_setting(p)],
                                   [*state, 0.005, i_valve, tau] + [0.0] * 30))
                expected.append(("k", list(arm.state)))
    return lines, expected


def _answers(stdout):
    out = []
    for line in stdout.splitlines():
        if line.startswith(("set_math", "done")):
            continue
        status, *values = line.split()
        out.append((int(status), [float.fromhex(v) for v in values]))
    return out


def test_aarch64_kernel_under_qemu_is_the_pythons_bit_for_bit(tmp_path):
    qemu = require_program("qemu-aarch64", "qemu-user")
    library = build_kernel(TARGETS["aarch64-linux"])
    probe = _compile_for("aarch64-linux", tmp_path / "kernel_probe", PROBE, "-ldl")
    lines, expected = requests()
    p = subprocess.run([qemu, "-L", "/", str(probe), str(library)], input="\n".join(lines) + "\n", capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0 and p.stdout.endswith("done\n"), p.stderr
    answers = _answers(p.stdout)
    assert len(answers) == len(expected) > 500
    for (status, values), (kind, wanted) in zip(answers, expected):
        assert status == 0, kind
        got = values[: len(wanted)] if kind == "d" else values[: len(wanted)]
        assert bits(got) == bits(wanted), kind


def test_windows_kernel_loads_and_runs_under_wine_with_the_ucrts_math(tmp_path):
    wine = require_program("/usr/lib/wine/wine64", "wine64")
    library = build_kernel(TARGETS["x86_64-windows"])
    probe = _compile_for("x86_64-windows", tmp_path / "kernel_probe.exe", PROBE)
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "WINEPREFIX": str(tmp_path / "prefix"), "WINEDEBUG": "-all"}
    lines, expected = requests(seed=11, count=60)
    p = subprocess.run([wine, str(probe), _windows_path(library), "ucrt"], input="\n".join(lines) + "\n", capture_output=True,
                       text=True, env=env, timeout=600)
    assert p.returncode == 0 and p.stdout.endswith("done\n"), p.stdout[-500:] + p.stderr[-2000:]
    assert p.stdout.splitlines()[0] == "set_math 1"  # the DLL takes the UCRT's functions
    answers = _answers(p.stdout)
    assert len(answers) == len(expected)
    equal = 0
    for (status, values), (kind, wanted) in zip(answers, expected):
        assert status == 0, kind
        equal += bits(values[: len(wanted)]) == bits(wanted)
        # wine's ucrtbase is not Microsoft's (nor glibc's): close, not asserted equal; dopri5's
        # step control turns a last-bit difference into another step size (so only its state here).
        n = 5 if kind == "p" else len(wanted)
        assert values[:n] == pytest.approx(wanted[:n], rel=1e-6, abs=1e-9), kind
    print(f"under wine: {equal} of {len(expected)} answers bit-equal to the x86-64 Linux Python")


def _glibc_versions(library: bytes) -> set:
    """Every GLIBC_x.y a library's bytes name: a superset of the versions its symbols need (each
    needed version's name is a string of .dynstr), so a bound on it is a bound on those."""
    return {tuple(int(part) for part in m.group(1).split(b".")) for m in re.finditer(rb"GLIBC_([0-9]+(?:\.[0-9]+)+)", library)}


def test_a_zig_built_x86_64_kernel_needs_no_glibc_newer_than_2_17(tmp_path, monkeypatch):
    """The x86-64 Linux kernel as a machine without a system compiler builds it (the ziglang
    package's clang) loads on glibc 2.17: without the baseline the same build links
    pow@GLIBC_2.29 (the control, which shows the check can fail)."""
    from fmu_build import kernel_build
    from fmu_build.native_shim import zig_cc

    target = TARGETS["x86_64-linux"]
    monkeypatch.setattr(kernel_build, "find_c_compiler", zig_cc)
    assert kernel_build._compiler(target)[-2:] == ["-target", "x86_64-linux-gnu.2.17"]
    built = kernel_build.build_kernel(target, dest=tmp_path / "kernel.so")
    versions = _glibc_versions(built.read_bytes())
    assert (2, 2, 5) in versions and max(versions) <= (2, 17), sorted(versions)
    monkeypatch.setitem(kernel_build._ZIG_TARGETS, "x86_64-linux", "x86_64-linux-gnu")
    unversioned = _glibc_versions(kernel_build.build_kernel(target, dest=tmp_path / "unversioned.so").read_bytes())
    assert max(unversioned) == (2, 29), sorted(unversioned)
    native_kernel.Kernel(str(built))  # and it loads here
