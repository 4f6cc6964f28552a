"""The plant's native kernel (plant_fmu/native_kernel.py over C generated from arm_model.py by
fmu_build/kernel_codegen.py) against the Python model, bit for bit: right-hand sides on random
states that reach every branch, macro steps of dopri5 / rk4x1 / rk4x4, the SMC's prediction,
the steps handed back to Python, and the translator's refusals.

Equality is of the bits (float.hex), never isclose. The session's kernel is the one conftest.py
builds from the working tree."""
import math
import random
import struct

import pytest

from controller_fmu import sliding_mode_law
from fmu_build import kernel_codegen
from plant_fmu import arm_model, native_kernel
from plant_fmu.arm_integration import ArmIntegrator
from plant_fmu.ode_solvers import StepFailure

BRANCHES = ("stop_low", "stop_high", "relief", "cavitation_hold", "volume_floor", "air_pressure_floor", "laminar",
            "spool_negative", "air_on", "air_off")


def bits(values):
    return [struct.pack("<d", v).hex() for v in values]


def kernel():
    return native_kernel.load()


def random_state(rng, p):
    """A state anywhere the model has a branch: past both stops (and deep enough for the volume
    floor), pressures at the floor, past the relief, near an orifice's laminar region."""
    theta = rng.uniform(-1.6, 2.2)
    Ps, Pr, p_lam = p["Ps"], p["Pr"], p["p_laminar"]

    def pressure():
        kind = rng.randrange(6)
        if kind == 0:
            return p["p_vapor"]
        if kind == 1:
            return rng.uniform(p["p_vapor"] - 5e4, p["p_vapor"] + 1e3)
        if kind == 2:
            return arm_model.relief_setting(p) + rng.uniform(0.0, 2e6)
        if kind == 3:
            return Ps + rng.uniform(-2 * p_lam, 2 * p_lam)
        if kind == 4:
            return Pr + rng.uniform(-2 * p_lam, 2 * p_lam)
        return rng.uniform(-1e5, 4e7)

    return (theta, rng.uniform(-4.0, 4.0), pressure(), pressure(), rng.uniform(-0.012, 0.012))


def branches_of(p, state, rates, details, air):
    theta, omega, p1, p2, xv = state
    dp = (p["Ps"] - p1, p2 - p["Pr"]) if xv >= 0.0 else (p1 - p["Pr"], p["Ps"] - p2)
    floor = arm_model.MIN_VOLUME_FRACTION * p["V0"]
    return {
        "stop_low": details["x_cyl"] < 0.0 and details["f_stop"] > 0.0,
        "stop_high": details["x_cyl"] > p["L0"] and details["f_stop"] < 0.0,
        "relief": details["q_relief"] > 0.0,
        "cavitation_hold": (p1 <= p["p_vapor"] and rates[2] == 0.0) or (p2 <= p["p_vapor"] and rates[3] == 0.0),
        "volume_floor": details["V1"] == floor or details["V2"] == floor,
        "air_pressure_floor": air and min(p1, p2) < p["p_vapor"],
        "laminar": any(-p["p_laminar"] < d < p["p_laminar"] for d in dp),
        "spool_negative": xv < 0.0,
        "air_on": air,
        "air_off": not air,
    }


def test_right_hand_side_bit_for_bit_on_every_branch():
    k = kernel()
    rng = random.Random(20261222)
    reached = dict.fromkeys(BRANCHES, 0)
    compared = 0
    # A 0.3 m stroke puts the upper stop within the arm's reach (with 1 m the piston never gets there).
    for air, stroke in ((0.0, 1.0), (0.02, 1.0), (0.0, 0.3), (0.02, 0.3)):
        p = arm_model.default_parameters()
        p.update(air_fraction=air, air_polytropic_index=1.4 if air else 1.0, L0=stroke)
        f = arm_model.make_derivatives(p)
        P = k.parameters(f)
        for _ in range(2000):
            state = random_state(rng, p)
            i_valve, tau = rng.uniform(-60.0, 60.0), rng.uniform(-300.0, 300.0)
            rates, details = f(state, i_valve, tau, details=True)
            assert bits(k.rates(P, state, i_valve, tau)) == bits(rates), state
            c_rates, c_details = k.details(P, state, i_valve, tau)
            assert bits(c_rates) == bits(rates)
            assert c_details.keys() == details.keys()
            assert bits(c_details.values()) == bits(details.values()), state
            compared += 1
            for name, hit in branches_of(p, state, rates, details, air > 0.0).items():
                reached[name] += hit
    assert compared == 8000
    assert all(count >= 50 for count in reached.values()), reached


def test_a_hand_worked_rate():
    """The spool's rate at rest, (K_I i - x_v) / tau_v = 5e-4 m/mA * 10 mA / 2.5e-3 s = 2 m/s, and
    theta's rate is omega: from the C, not the Python."""
    p = arm_model.default_parameters()
    rates = kernel().rates(kernel().parameters(arm_model.make_derivatives(p)), (0.3, 0.25, 2e7, 2.5e7, 0.0), 10.0, 0.0)
    assert rates[0] == 0.25
    assert rates[4] == pytest.approx(2.0, rel=1e-15)


def test_where_python_raises_the_kernel_hands_back():
    """cos(inf) raises ValueError in Python; the C would give NaN: it returns a status instead."""
    p = arm_model.default_parameters()
    f = arm_model.make_derivatives(p)
    P = kernel().parameters(f)
    with pytest.raises(ValueError):
        f((math.inf, 0.0, 1e7, 1e7, 0.0), 0.0, 0.0)
    assert kernel().rates(P, (math.inf, 0.0, 1e7, 1e7, 0.0), 0.0, 0.0) is None
    assert kernel().rates(P, (0.3, 0.0, 1e7, 1e7, 0.0), 0.0, 0.0) is not None


def test_published_quantities_from_the_kernel_are_the_pythons():
    p = arm_model.default_parameters()
    published = arm_model.make_published_quantities(p)
    native, python = ArmIntegrator(p), ArmIntegrator(p, kernel="python")
    assert native._native is not None and python._native is None
    for k in range(200):
        i = 40.0 * math.sin(0.05 * k)
        native.advance(0.005, i, 0.0)
        python.advance(0.005, i, 0.0)
        assert bits(native.published()) == bits(python.published())
        assert bits(native.published()[5:]) == bits(published(native.state))


@pytest.mark.parametrize("solver,substeps,seed", [("dopri5", 1, 20261224), ("rk4", 1, 20261225), ("rk4", 4, 20261226)])
def test_random_macro_steps_bit_for_bit(solver, substeps, seed):
    """Macro steps from random_state's states (past both stops on the 0.3 m stroke, deep enough for
    the volume floor, at the floor, past the relief, near the laminar band), air on and off:
    the native stepper's state, next step size and counts are the Python's, and the native one
    really ran every step (none handed back to Python)."""
    rng = random.Random(seed)  # fixed: hash() of a tuple of str changes with PYTHONHASHSEED
    reached = dict.fromkeys(("stop_low", "stop_high", "volume_floor", "air_on"), 0)
    steps = 0
    for air, stroke in ((0.0, 1.0), (0.02, 1.0), (0.0, 0.3), (0.02, 0.3)):
        p = arm_model.default_parameters()
        p.update(air_fraction=air, air_polytropic_index=1.4 if air else 1.0, L0=stroke)
        f = arm_model.make_derivatives(p)
        native = ArmIntegrator(p, solver=solver, rk4_substeps=substeps)
        python = ArmIntegrator(p, solver=solver, rk4_substeps=substeps, kernel="python")
        assert native._native is not None and python._native is None, native.kernel_note
        before = dict(native_kernel.STEP_COUNTS)
        for _ in range(100):
            state = random_state(rng, p)
            h_next = 10 ** rng.uniform(-6.0, -2.0)
            h = rng.choice((0.005, 0.001, 0.0123))
            i_valve, tau = rng.uniform(-80.0, 80.0), rng.uniform(-200.0, 200.0)
            details = f(state, i_valve, tau, details=True)[1]
            reached["stop_low"] += details["x_cyl"] < 0.0
            reached["stop_high"] += details["x_cyl"] > stroke
            reached["volume_floor"] += min(details["V1"], details["V2"]) == arm_model.MIN_VOLUME_FRACTION * p["V0"]
            reached["air_on"] += air > 0.0
            results = []
            for arm in (native, python):
                arm.state, arm.h_next = state, h_next
                try:
                    arm.advance(h, i_valve, tau)
                    results.append((bits(arm.state), arm.h_next.hex(), arm.internal_steps, arm.rejected_steps))
                except StepFailure as failure:
                    results.append(str(failure))
            assert results[0] == results[1], (state, h_next, h, i_valve, tau)
            steps += 1
        ran = native_kernel.STEP_COUNTS["steps"] - before["steps"]
        handed_back = native_kernel.STEP_COUNTS["handed_back"] - before["handed_back"]
        assert ran == 100 and handed_back == native.redone_steps
        assert native.redone_steps == 0, (air, stroke, native.redone_steps)  # measured: none of these 400 goes back
    assert steps == 400
    assert all(count >= 40 for count in reached.values()), reached  # measured: 51 to 200 with these seeds


def test_a_failed_or_non_finite_step_is_the_pythons():
    """A NaN state: the kernel hands the step back; rk4 makes the (NaN) state the Python always
    made, dopri5 fails with the Python's StepFailure, message and all."""
    p = arm_model.default_parameters()
    native, python = ArmIntegrator(p, solver="rk4"), ArmIntegrator(p, solver="rk4", kernel="python")
    for arm in (native, python):
        arm.state = (0.3, 0.0, math.nan, 2e7, 0.0)
        arm.advance(0.005, 1.0, 0.0)
    assert native.redone_steps == 1
    assert repr(native.state) == repr(python.state)
    failures = []
    for arm in (ArmIntegrator(p), ArmIntegrator(p, kernel="python")):
        arm.state = (0.3, 0.0, math.nan, 2e7, 0.0)
        with pytest.raises(StepFailure) as failure:
            arm.advance(0.005, 1.0, 0.0)
        failures.append(str(failure.value))
    assert failures[0] == failures[1] == "step size underflow (2.62e-17 s) at 0 s into the step"
    k = kernel()
    f = arm_model.make_derivatives(p)
    step = k.dopri5(f, 1e-6, (1.0, 1.0, 1e6, 1e6, 1e-3), max_steps=2)
    assert step(arm_model.initial_state(p), 0.005, 1e-5, 1.0, 0.0) is None
    assert k.dopri5(f, 1e-6, (1.0, 1.0, 1e6, 1e6, 1e-3))(arm_model.initial_state(p), 0.005, 1e-5, 1.0, 0.0) is not None


def test_cavitation_and_relief_seconds_over_accepted_steps():
    """The kernel's sums of the accepted internal steps that end at the floor / past the relief
    setting (for the plant's cavitation_time and relief_time), bit for bit the same sums taken in
    Python step by step (rk4: every substep is h / substeps = 1.25 ms long, added in order), and
    the Python integrator's own (dopri5 too)."""
    # A relief at a hundredth of its capacity: the full one takes p2 back under its setting
    # within microseconds, before the first substep ends.
    p = dict(arm_model.default_parameters(), relief_capacity=0.01)
    f = arm_model.make_derivatives(p)
    state = (0.3, 2.0, -1e5, 3.6e7, 0.0)  # p1 at the floor and expanding, p2 past the relief setting
    _, cavitation, relief, _ = kernel().rk4(f, 4, ())(state, 0.005, 0.0, 0.0)
    from plant_fmu.ode_solvers import rk4
    ends = []
    rk4(f, state, 0.005, 4, post_step=lambda y: ends.append(arm_model.clamp_to_floor(p, y)) or ends[-1], args=(0.0, 0.0))
    expected_cavitation = expected_relief = 0.0
    for y in ends:
        if y[2] <= p["p_vapor"] or y[3] <= p["p_vapor"]:
            expected_cavitation += 0.005 / 4
        if y[2] >= arm_model.relief_setting(p) or y[3] >= arm_model.relief_setting(p):
            expected_relief += 0.005 / 4
    assert 0.0 < expected_cavitation and 0.0 < expected_relief
    assert (cavitation.hex(), relief.hex()) == (expected_cavitation.hex(), expected_relief.hex())
    for solver in ("rk4", "dopri5"):
        native, python = ArmIntegrator(p, solver=solver, rk4_substeps=4), ArmIntegrator(p, solver=solver, rk4_substeps=4, kernel="python")
        for arm in (native, python):
            arm.state = state
            arm.advance(0.005, 0.0, 0.0)
        assert native._native is not None and native.redone_steps == 0
        assert 0.0 < native.last_cavitation_time and 0.0 < native.last_relief_time, solver
        assert (native.last_cavitation_time.hex(), native.last_relief_time.hex()) == \
            (python.last_cavitation_time.hex(), python.last_relief_time.hex()), solver


@pytest.mark.parametrize("substeps", [1, 4])
def test_smc_prediction_bit_for_bit(substeps):
    rng = random.Random(substeps)
    params = sliding_mode_law.default_parameters()
    params["predictor_substeps"] = substeps
    native = sliding_mode_law.make_predictor(params, 0.005)
    python = sliding_mode_law.make_predictor(dict(params, kernel="python"), 0.005)
    assert native.kernel_note is None and python.kernel_note is None
    for _ in range(500):
        meas = (rng.uniform(-0.3, 0.9), rng.uniform(-1.5, 1.5), rng.uniform(-1e5, 3.6e7), rng.uniform(-1e5, 3.6e7))
        args = (meas, rng.uniform(-0.01, 0.01), rng.uniform(-80.0, 80.0), rng.uniform(-200.0, 200.0))
        assert bits(native(*args)) == bits(python(*args))


def test_a_kernel_that_cannot_load_says_why_and_the_python_runs(tmp_path):
    native_kernel.use_library(tmp_path / "missing.so")
    try:
        arm = ArmIntegrator(arm_model.default_parameters())
        predict = sliding_mode_law.make_predictor(sliding_mode_law.default_parameters(), 0.005)
    finally:
        from fmu_build.kernel_build import build_kernel
        native_kernel.use_library(build_kernel())
    assert arm._native is None and "missing.so not found" in arm.kernel_note
    assert "missing.so not found" in predict.kernel_note
    assert arm.advance(0.005, 1.0, 0.0) == ArmIntegrator(arm_model.default_parameters(), kernel="python").advance(0.005, 1.0, 0.0)


def test_a_stale_kernel_is_refused_in_one_line_and_the_python_runs(tmp_path):
    """A library whose model digest is not the model's (here: the built one with its digest
    bytes changed, as a library left from an older arm_model.py would be) is not run."""
    from fmu_build.kernel_build import build_kernel
    built = build_kernel()
    digest = kernel().digest
    assert digest == kernel_codegen.model_digest()
    data = built.read_bytes()
    assert data.count(digest.encode()) == 1
    stale = tmp_path / "stale.so"
    stale.write_bytes(data.replace(digest.encode(), b"0" * len(digest)))
    native_kernel.use_library(stale)
    try:
        arm = ArmIntegrator(arm_model.default_parameters())
        predict = sliding_mode_law.make_predictor(sliding_mode_law.default_parameters(), 0.005)
    finally:
        native_kernel.use_library(built)
    reason = f"native kernel {stale} is stale: built from the model with digest {'0' * 16}, this one's is {digest}"
    assert arm._native is None and arm.kernel_note == reason
    assert predict.kernel_note == reason and "\n" not in reason
    assert arm.advance(0.005, 1.0, 0.0) == ArmIntegrator(arm_model.default_parameters(), kernel="python").advance(0.005, 1.0, 0.0)


def test_the_digest_leaves_out_import_lines_only():
    """An FMU build rewrites the imports (fmu_build/builder.py): its model is still the kernel's;
    any other change is another model."""
    model, solvers = kernel_codegen.MODEL_SOURCE.read_bytes(), kernel_codegen.SOLVER_SOURCE.read_bytes()
    vendored = model.replace(b"from slave_support.specs import", b"from _hydroarm_X_0123456789.slave_support.specs import")
    assert vendored != model
    assert native_kernel.source_digest(vendored, solvers) == native_kernel.source_digest(model, solvers) == kernel().digest
    assert native_kernel.source_digest(model.replace(b"MIN_VOLUME_FRACTION = 0.1", b"MIN_VOLUME_FRACTION = 0.2"), solvers) != kernel().digest
    assert native_kernel.source_digest(model, solvers + b"#") != kernel().digest


def _model_with(line_after: str, inserted: str) -> tuple:
    source = kernel_codegen.MODEL_SOURCE.read_text()
    anchor = source.index(line_after)
    end = source.index("\n", anchor) + 1
    indent = line_after[: len(line_after) - len(line_after.lstrip())]
    new = source[:end] + indent + inserted + "\n" + source[end:]
    return new, new[:end].count("\n") + 1


@pytest.mark.parametrize("inserted,what", [
    ("for _ in range(2): x = x", "the statement For"),
    ("x = x % L0", "the operator Mod"),
    ("x = math.exp(x)", "this call (plain calls of a name"),
    ("x = exp(x)", "a call of 'exp'"),
    ("x = state[0]", "the expression Subscript"),
    ("x = max(x, 0.0) if undefined_name > 0.0 else x", "the name 'undefined_name'"),
    ("x = volumes(x)", "volumes, which returns a tuple, used as a number"),
    ("a, b, c = volumes(x)", "unpacking volumes's 2 values into 3 names"),
    ("a, b = orifice(x)", "this assignment target"),
])
def test_code_outside_the_subset_is_refused_naming_the_line(inserted, what):
    source, line = _model_with("        y, lever, x = kinematics(theta)", inserted)
    with pytest.raises(kernel_codegen.TranslationError) as error:
        kernel_codegen.generate(source)
    assert f"plant_fmu/arm_model.py:{line}: {what}" in str(error.value)


def test_a_name_read_before_it_is_assigned_on_some_path_is_refused():
    source, line = _model_with("        y, lever, x = kinematics(theta)", "if x > 0.0:\n            early = 1.0\n        x = early")
    with pytest.raises(kernel_codegen.TranslationError, match=r"'early' may be read before it is assigned"):
        kernel_codegen.generate(source)


def test_the_generated_c_keeps_pythons_operations():
    """The operators Python evaluates, in its grouping: a left-to-right sum stays one, a power is
    hk_pow, a conditional expression a C conditional, a division hk_div (Python's raise)."""
    c = kernel_codegen.generate().source
    assert "out[0] = (((q1 - (P[" in c  # q1 - A1 * y_dot - leak - q_relief1, grouped from the left
    assert "hk_pow(hk_div(P[" in c  # eps * (P_ATM / p_abs) ** inv_n
    assert "f_stop = ((f_stop > 0x0.0p+0) ? f_stop : 0x0.0p+0);" in c
