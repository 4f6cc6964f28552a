"""Relief valves that hold their setting (issue 24, item 3; docs/model.md, "Pressure relief").

The default relief cracks at Pr + 1.1 (Ps - Pr) and passes, at 10 % override, the servo valve's
flow at 200 mA across Ps plus the piston's displacement at the valve's top speed: every chamber
stays within 1.1x the setting in the two hardest cases we have, the PID's step at its current
limit and +-200 mA current pulses driving the piston into its end stop. The chamber pressures are
checked at every accepted internal step of the plant's integrator, not only at the samples.
The relief time is summed over those steps; the controller's one-period prediction stays stable
with the stiffer relief. Hand figures: tests/test_plant_equations.py (P_RELIEF, Q_RELIEF, K_RELIEF).
"""
import math

import pytest

from controller_fmu import sliding_mode_law
from bench.monolithic import simulate_monolithic
from plant_fmu import arm_model
from plant_fmu.arm_integration import ArmIntegrator
from plant_fmu.ode_solvers import rk4

DEG = math.pi / 180.0
SETTING = 346.5e5  # Pa: Pr + 1.1 (Ps - Pr) with Ps = 315e5, Pr = 0
CEILING = 1.1 * SETTING  # Pa, 381.15 bar
# The gain before issue 24 (1.4e-10 m3/(s.Pa), sized for 10 mA) as a relief_capacity: 1.4e-10 / 7.468737e-9
OLD_CAPACITY = 1.4e-10 / 7.468737e-9


@pytest.fixture
def internal_peak(monkeypatch):
    """The highest chamber pressure (Pa) at the end of any accepted internal step of every
    ArmIntegrator in the test, with the time (s into its advance() call sequence) it occurred."""
    peak = {"p": -math.inf}
    count = ArmIntegrator._count_limits

    def recording(self, dt, state):
        peak["p"] = max(peak["p"], state[2], state[3])
        count(self, dt, state)

    monkeypatch.setattr(ArmIntegrator, "_count_limits", recording)
    # The Python integrators, where the hook sees every accepted step: the native kernel takes
    # the same steps bit for bit (tests/test_native_kernel.py) but reports only their sums.
    monkeypatch.setattr(ArmIntegrator, "_native_stepper", lambda self, kernel: None)
    return peak


def pid_step(capacity):
    """scenarios/step.toml (15 -> 30 deg at t = 0, beta_e = 15e9) with the PID at gain_rule =
    given, Kp = 1500 mA/rad, Ki = 0 and the master's 200 mA current limit."""
    return simulate_monolithic(
        5.0, law="pid", i_max=200.0,
        plant=dict(beta_e=15e9, theta0=15 * DEG, p1_0=200e5, p2_0=300e5, relief_capacity=capacity),
        controller=dict(gain_rule="given", Kp=1500.0, Ki=0.0),
        trajectory=dict(shape="step", theta_start=15 * DEG, theta_end=30 * DEG, t_start=0.0))


def test_pid_step_at_the_current_limit_keeps_every_chamber_within_1_1_times_the_setting(internal_peak):
    run = pid_step(1.0)
    assert max(abs(run["i_valve"])) == 200.0  # the PID does run into its limit
    assert internal_peak["p"] > SETTING  # the relief does open
    assert internal_peak["p"] <= CEILING, internal_peak  # measured: 349.4 bar (1.008x)
    internal_peak["p"] = -math.inf
    pid_step(OLD_CAPACITY)  # the check has teeth: the gain sized for 10 mA reached 486.3 bar between samples (451.3 at them)
    assert internal_peak["p"] > 440e5


def current_pulses(capacity, beta_e):
    """The plant alone, its valve current held at +200 mA for 0.4 s (the arm swings up past the
    vertical: the cylinder's longest length l + l0 = 1.83 m is short of its extended end stop,
    2.106 m, so no current drives the piston into that one), then at -200 mA for 0.35 s, which
    drives it into its retracted end stop (x < 0 from 0.645 s on)."""
    params = dict(arm_model.default_parameters(), beta_e=beta_e, relief_capacity=capacity)
    arm = ArmIntegrator(params)
    stopped, relief_time = False, 0.0
    for k in range(150):
        arm.advance(0.005, 200.0 if k < 80 else -200.0, 0.0)
        relief_time += arm.last_relief_time
        stopped = stopped or arm_model.piston_position(params, arm.state[0]) < 0.0
    return stopped, relief_time


@pytest.mark.parametrize("beta_e", [1.5e9, 15e9, 30e9])
def test_current_pulses_into_the_end_stop_keep_every_chamber_within_1_1_times_the_setting(beta_e, internal_peak):
    stopped, relief_time = current_pulses(1.0, beta_e)
    assert stopped and relief_time > 0.0
    assert internal_peak["p"] <= CEILING, internal_peak  # measured: 1.012x the setting on all three oils
    if beta_e > 1.5e9:  # the check has teeth: the old gain reached 1.33x (15e9) and 1.41x (30e9)
        internal_peak["p"] = -math.inf
        current_pulses(OLD_CAPACITY, beta_e)
        assert internal_peak["p"] > 1.3 * SETTING


def test_relief_time_is_summed_over_the_internal_steps():
    """p2_0 = 360 bar, valve closed: the rod side relieves from t = 0 until 55.44 us, reopens at
    6.4425 ms and closes again at 9.4426 ms (located by scipy's Radau at rtol 1e-10 with an event
    on p2 - setting, on the same right-hand side). Sampling at the 5 ms communication points
    would count 0 s, then 5 ms; the internal steps give each interval to within one step."""
    arm = ArmIntegrator(dict(arm_model.default_parameters(), p2_0=360e5))
    arm.advance(0.005, 0.0, 0.0)
    assert arm.state[3] < SETTING
    assert arm.last_relief_time == pytest.approx(55.44e-6, abs=5e-6)
    arm.advance(0.005, 0.0, 0.0)
    assert arm.state[3] < SETTING
    assert arm.last_relief_time == pytest.approx(9.4426e-3 - 6.4425e-3, abs=5e-5)
    arm.advance(0.005, 0.0, 0.0)
    assert arm.last_relief_time == 0.0
    # the head side alike (p2_0 = 100 bar, which stays below the setting): p1_0 = 400 bar relieves
    # for part of the first step only (measured: 74 us)
    arm = ArmIntegrator(dict(arm_model.default_parameters(), p1_0=400e5, p2_0=100e5))
    arm.advance(0.005, 0.0, 0.0)
    assert arm.state[2] < SETTING and arm.state[3] < SETTING and 0.0 < arm.last_relief_time < 0.001
    # rk4: each of the substeps whose end state relieves counts its h / substeps
    arm = ArmIntegrator(dict(arm_model.default_parameters(), p2_0=360e5, relief_capacity=0.01), solver="rk4", rk4_substeps=50)
    arm.advance(0.005, 0.0, 0.0)
    assert 0.0 < arm.last_relief_time < 0.005 and (arm.last_relief_time / 1e-4) == pytest.approx(round(arm.last_relief_time / 1e-4), abs=1e-9)


def test_cavitation_time_is_summed_over_the_internal_steps():
    """A held +200 mA swings the arm up and over: the rod side, open to tank, empties and fills
    again (measured: three of the first 70 steps hold p2 at the floor for only part of the step).
    The end samples alone would count each such step as 0 or 5 ms."""
    arm = ArmIntegrator(arm_model.default_parameters())
    partial = []
    for _ in range(70):
        arm.advance(0.005, 200.0, 0.0)
        if 0.0 < arm.last_cavitation_time < 0.005:
            partial.append(arm.last_cavitation_time)
    assert len(partial) >= 2, partial
    # The head side: valve shut, p1_0 = p2_0 = 10 bar, 3000 N.m lifting the arm: the head side
    # empties 3.06 ms into the first step and stays at the floor through the next two, which
    # count whole (every accepted step's dt, summed to 5 ms, not the last one's alone).
    arm = ArmIntegrator(dict(arm_model.default_parameters(), p1_0=10e5, p2_0=10e5))
    times = []
    for _ in range(3):
        arm.advance(0.005, 0.0, 3000.0)
        times.append(arm.last_cavitation_time)
        assert arm.state[2] == -1e5 < arm.state[3]
    assert times[0] == pytest.approx(0.005 - 3.06e-3, abs=5e-5)
    assert times[1:] == [pytest.approx(0.005, rel=1e-12)] * 2


@pytest.mark.parametrize("theta0", [-26.0 * DEG, 22.5 * DEG])
def test_the_controllers_prediction_stays_stable_above_the_relief_setting(theta0):
    """The SMC's one-period prediction (RK4, 4 substeps of 1.25 ms) from the head side at 400 and
    500 bar, near the retracted end (V1 ~ V0) and at mid-stroke. With the plant's full relief
    gain (7.47e-9 m3/(s.Pa): h / tau = 1.25e-3 * 15e9 * 7.47e-9 / 5e-4 = 280 in V0, RK4's limit
    is 2.79) RK4 diverges: both chambers end at the floor where the model, integrated closely
    (dopri5, rtol 1e-9), keeps the rod side above 140 bar. The prediction relieves with a gain
    whose time constant in V0 is one substep (5e-4 / (15e9 * 1.25e-3) = 2.667e-11) and stays
    within 0.06 deg and 70 bar of that close integration."""
    params = sliding_mode_law.default_parameters()
    predict = sliding_mode_law.make_predictor(params, 0.005)
    model = sliding_mode_law.model_parameters(params)
    assert arm_model.relief_gain(model) == pytest.approx(7.468737e-9, rel=1e-6)
    full = arm_model.make_derivatives(model)
    for p1 in (400e5, 500e5):
        close = ArmIntegrator(dict(model, theta0=theta0, p1_0=p1, p2_0=100e5), rtol=1e-9)
        close.advance(0.005, 0.0, 0.0)
        assert close.state[3] > 140e5
        state = predict((theta0, 0.0, p1, 100e5), 0.0, 0.0, 0.0)
        assert abs(state[0] - close.state[0]) < 1e-3 and abs(state[3] - close.state[3]) < 70e5, (state, close.state)
        diverged = rk4(full, (theta0, 0.0, p1, 100e5, 0.0), 0.005, 4,
                       post_step=lambda s: arm_model.clamp_to_floor(model, s), args=(0.0, 0.0))
        assert diverged[3] == -1e5 and abs(diverged[1] - close.state[1]) > 1.0, diverged
