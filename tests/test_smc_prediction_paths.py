"""The SMC's one-period prediction (controller_fmu/sliding_mode_law.make_predictor): its softened
relief against the gain worked out by hand, which path runs it (the plant's C kernel or the
Python RK4, by the `kernel` parameter), and a step the kernel hands back, redone in Python.

The kernel is the session's (tests/conftest.py builds it from the working tree's model);
tests/test_native_kernel.py checks it bit for bit against the Python on random states.

Relief by hand, nominal model (Ps 315 bar, Pr 0, kq 1.537e-5, K_I 5e-4 m/mA, A1/A2 = 2): the
valve's flow at 200 mA across Ps, 1.537e-5 5e-4 200 sqrt(315e5) = 1.537e-6 5612.49 = 8.62640e-3
m3/s, plus the piston's displacement, times (1 + 2): 2.58792e-2 m3/s at 10 % of the setting
(1.1 315 bar) over tank, 3.465e6 Pa: the plant's gain 7.46874e-9 m3/(s.Pa). The prediction's
substep is Tc / 4 = 1.25 ms; its stable gain, one substep of time constant in V0:
V0 / (beta_e h) = 5e-4 / (15e9 1.25e-3) = 2.66667e-11 m3/(s.Pa), 1/280 of the plant's.
"""
import math

import pytest

from controller_fmu import sliding_mode_law
from plant_fmu import arm_model, native_kernel
from plant_fmu.ode_solvers import rk4

TC = 0.005  # s
ABOVE_RELIEF = (22.5 * math.pi / 180.0, 0.0, 400e5, 100e5)  # the head side 53.5 bar above its setting


def _rk4_over(model, meas, x_spool, i_valve, tau):
    """The Python RK4 of the prediction over `model`, 4 substeps, each clamped to the floor."""
    return rk4(arm_model.make_derivatives(model), tuple(meas) + (x_spool,), TC, 4,
               post_step=lambda s: arm_model.clamp_to_floor(model, s), args=(i_valve, tau))


def _with_relief_gain(model, gain):
    """`model` with relief_capacity scaled so that its relief gain is `gain` (m3/(s.Pa))."""
    return dict(model, relief_capacity=model["relief_capacity"] * (gain / arm_model.relief_gain(model)))


@pytest.mark.parametrize("overrides, stable_gain", [
    ({}, 2.66667e-11),
    # V0 3e-4 m3, beta_e 5e9 Pa: 3e-4 / (5e9 1.25e-3) = 4.8e-11 m3/(s.Pa)
    ({"V0": 3e-4, "beta_e": 5e9}, 4.8e-11),
])
def test_the_prediction_relieves_with_the_gain_of_one_substep_in_v0(overrides, stable_gain):
    params = dict(sliding_mode_law.default_parameters(), **overrides)
    model = sliding_mode_law.model_parameters(params)
    assert arm_model.relief_gain(model) == pytest.approx(7.46874e-9, rel=1e-5)
    assert model["V0"] / (model["beta_e"] * TC / 4) == pytest.approx(stable_gain, rel=1e-5)
    softened = _with_relief_gain(model, model["V0"] / (model["beta_e"] * TC / 4))
    predicted = sliding_mode_law.make_predictor(params, TC)(ABOVE_RELIEF, 0.0, 0.0, 0.0)
    assert predicted == pytest.approx(_rk4_over(softened, ABOVE_RELIEF, 0.0, 0.0, 0.0), rel=1e-12, abs=1e-12)
    # The check has teeth: half that gain relieves visibly less (the head side ends 1 bar apart or more).
    half = _rk4_over(_with_relief_gain(model, 0.5 * stable_gain), ABOVE_RELIEF, 0.0, 0.0, 0.0)
    assert abs(half[2] - predicted[2]) > 1e5


def test_a_relief_already_stable_is_left_as_it_is():
    """A stroke end of 0.5 m3 dead volume: V0 / (beta_e h) = 0.5 / (15e9 1.25e-3) = 2.66667e-8
    m3/(s.Pa), above the plant's 7.46874e-9: the prediction relieves with the plant's gain."""
    params = dict(sliding_mode_law.default_parameters(), V0=0.5)
    model = sliding_mode_law.model_parameters(params)
    predicted = sliding_mode_law.make_predictor(params, TC)(ABOVE_RELIEF, 0.0, 0.0, 0.0)
    assert predicted == pytest.approx(_rk4_over(model, ABOVE_RELIEF, 0.0, 0.0, 0.0), rel=1e-12, abs=1e-12)


def _steps_taken(predict, *args):
    """How many steps the native kernel took while predict(*args) ran."""
    before = native_kernel.STEP_COUNTS["steps"]
    predict(*args)
    return native_kernel.STEP_COUNTS["steps"] - before


@pytest.mark.parametrize("kernel, steps", [("native", 1), ("python", 0), (None, 1)], ids=["native", "python", "unset"])
def test_the_kernel_parameter_chooses_the_path(kernel, steps):
    """native (also when the parameter is left out, its default): one kernel step per prediction;
    python: none. Either way the predictor says nothing went wrong (kernel_note None)."""
    params = sliding_mode_law.default_parameters()
    if kernel is None:
        del params["kernel"]
    else:
        params["kernel"] = kernel
    predict = sliding_mode_law.make_predictor(params, TC)
    assert predict.kernel_note is None
    assert _steps_taken(predict, (0.3, 0.1, 1e7, 2e7), 1e-3, 5.0, 10.0) == steps


def test_a_step_the_kernel_hands_back_is_the_pythons():
    """A NaN pressure: the kernel hands the step back and the Python RK4 makes it, NaN where the
    Python makes NaN and the spool's lag, which does not see the pressures, as it is: from 1 mm
    towards 5 mA * 5e-4 m/mA = 2.5 mm over 5 ms = 2 tau_v."""
    params = sliding_mode_law.default_parameters()
    before = native_kernel.STEP_COUNTS["handed_back"]
    native = sliding_mode_law.make_predictor(params, TC)((0.3, 0.0, math.nan, 2e7), 1e-3, 5.0, 10.0)
    assert native_kernel.STEP_COUNTS["handed_back"] == before + 1
    python = sliding_mode_law.make_predictor(dict(params, kernel="python"), TC)((0.3, 0.0, math.nan, 2e7), 1e-3, 5.0, 10.0)
    assert repr(native) == repr(python)
    assert math.isnan(native[2]) and native[4] == pytest.approx(2.5e-3 - 1.5e-3 * math.exp(-2.0), rel=1e-3)
