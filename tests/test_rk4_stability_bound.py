"""The RK4 option's stable step, estimated from the state (arm_model.make_rk4_step_bounds;
docs/model.md, "Integration between communication points"), against figures worked out by hand,
and the one warning the plant logs when its rk4 substep exceeds it."""
import logging
import math

import numpy as np
import pytest

from orchestrator.core.system import Component
from plant_fmu import arm_model
from plant_fmu.arm_integration import ArmIntegrator

DEG = math.pi / 180.0
C1 = (22.0 + 20.0 / 3.0) * 4.0  # kg.m2, 114.667
CLM = 2e-12  # m3/(s.Pa)


def bounds(state, **changes):
    return arm_model.make_rk4_step_bounds(dict(arm_model.default_parameters(), **changes))(state)


def test_hydraulic_mode_at_mid_stroke_on_15e9_oil():
    """theta = 22.5 deg: phase 122.5 deg, y = sqrt(0.9604 + 0.7225 + 1.666 * 0.537300) = 1.605628 m,
    lever = 0.833 * 0.843391 / 1.605628 = 0.437549 m, x = 0.5 m, V1 = 1.5e-3, V2 = 1e-3 m3.
    K = 15e9 (0.002^2 / 1.5e-3 + 0.001^2 / 1e-3) = 5.5e7 N/m; omega_n^2 = K lever^2 / C1 =
    5.5e7 * 0.191449 / 114.667 = 91829, omega_n = 303.03 rad/s: h <= 2 sqrt(2) / 303.03 = 9.334 ms.
    The chambers, valve shut: only the leakage, beta / V Clm = 1e13 * 2e-12 = 20 and 30 1/s:
    h <= 2.785 / 20 = 139.25 ms and 92.83 ms. The spool: 2.785 * 2.5 ms = 6.9625 ms."""
    b = bounds((22.5 * DEG, 0.0, 150e5, 150e5, 0.0))
    assert b["hydraulic"] == pytest.approx(9.334e-3, rel=1e-3)
    assert b["chamber1"] == pytest.approx(0.13925, rel=1e-9) and b["chamber2"] == pytest.approx(0.092833, rel=1e-5)
    assert b["valve"] == pytest.approx(6.9625e-3, rel=1e-12)


def test_hydraulic_mode_near_the_retracted_end_on_30e9_oil():
    """theta = -10 deg: phase 90 deg, y = sqrt(1.6829) = 1.297266 m, lever = 0.833 / 1.297266 =
    0.642119 m, x = 1.297266 - 1.105628 = 0.191638 m, V1 = 8.83276e-4, V2 = 1.308362e-3 m3.
    K = 30e9 (4e-6 / 8.83276e-4 + 1e-6 / 1.308362e-3) = 1.587873e8 N/m, omega_n^2 = 1.587873e8 *
    0.412317 / 114.667 = 570965, omega_n = 755.62 rad/s: h <= 3.743 ms, below the paper's 5 ms."""
    b = bounds((-10.0 * DEG, 0.0, 150e5, 150e5, 0.0), beta_e=30e9)
    assert b["hydraulic"] == pytest.approx(3.743e-3, rel=1e-3)
    assert min(b.values()) < 0.005


def test_relief_mode_follows_the_capacity():
    """Mid-stroke, the rod side at 360 bar, over the 346.5 bar setting: its relief adds k_relief =
    7.468737e-9 to the leakage, beta / V2 (Clm + k) = 1.5e13 * 7.470737e-9 = 112061 1/s:
    h <= 2.785 / 112061 = 24.85 us. The gain before issue 24 (1.4e-10) gave 1.5e13 * 1.42e-10 =
    2130 1/s, h <= 1.307 ms; no relief (capacity 0), the leakage's 92.83 ms."""
    state = (22.5 * DEG, 0.0, 150e5, 360e5, 0.0)
    assert bounds(state)["chamber2"] == pytest.approx(24.85e-6, rel=1e-3)
    assert bounds(state, relief_capacity=1.4e-10 / 7.468737e-9)["chamber2"] == pytest.approx(1.3075e-3, rel=1e-3)
    assert bounds(state, relief_capacity=0.0)["chamber2"] == pytest.approx(0.092833, rel=1e-5)
    assert bounds((22.5 * DEG, 0.0, 150e5, 346.4e5, 0.0))["chamber2"] == pytest.approx(0.092833, rel=1e-5)  # below: shut


def test_orifice_mode_near_its_laminar_band():
    """x_v = 0.01 m (20 mA held), mid-stroke. p1 = Ps - 5e3 Pa: the supply orifice is in its laminar
    band (|dp| < 1e4), conductance kq x_v / sqrt(1e4) = 1.537e-9 m3/(s.Pa), plus Clm: 1e13 *
    1.539e-9 = 15390 1/s, h <= 0.18096 ms. At p1 = 150 bar (dp = 165e5): kq x_v / (2 sqrt(165e5))
    = 1.537e-7 * 1.23092e-4 = 1.89192e-11, plus Clm: 209.19 1/s, h <= 13.313 ms. The rod side to
    tank at p2 = 0 is laminar too: 1.5e13 * 1.539e-9 = 23085 1/s, h <= 0.12064 ms."""
    b = bounds((22.5 * DEG, 0.0, 315e5 - 5e3, 0.0, 0.01))
    assert b["chamber1"] == pytest.approx(0.18096e-3, rel=1e-4)
    assert b["chamber2"] == pytest.approx(0.12064e-3, rel=1e-4)
    assert bounds((22.5 * DEG, 0.0, 150e5, 150e5, 0.01))["chamber1"] == pytest.approx(13.313e-3, rel=1e-4)


def hand_beta_eff(eps, beta, p_abs):
    """docs/model.md, "Entrained air", isothermal: (1 - eps + r) / ((1 - eps) / beta + r / P), r = eps P_atm / P."""
    r = eps * 101325.0 / p_abs
    return (1.0 - eps + r) / ((1.0 - eps) / beta + r / p_abs)


def test_hydraulic_mode_with_air_sees_each_chambers_modulus():
    """1 % air, mid-stroke, p1 = 150 bar, p2 = 50 bar: beta1 = 1.40549e10, beta2 = 9.43622e9 Pa
    (each at its own absolute pressure), K = beta1 * 2.667e-3 + beta2 * 1e-3 = 4.69159e7 N/m,
    omega_n^2 = K * 0.191449 / 114.667, h <= 2 sqrt(2) / omega_n = 10.106 ms (9.334 without air)."""
    beta1, beta2 = hand_beta_eff(0.01, 15e9, 150e5 + 101325.0), hand_beta_eff(0.01, 15e9, 50e5 + 101325.0)
    assert (beta1, beta2) == (pytest.approx(1.40549e10, rel=1e-5), pytest.approx(9.43622e9, rel=1e-5))
    y = math.sqrt(0.98 ** 2 + 0.85 ** 2 - 2 * 0.833 * math.cos(122.5 * DEG))
    lever = 0.833 * math.sin(122.5 * DEG) / y
    K = beta1 * 0.002 ** 2 / 1.5e-3 + beta2 * 0.001 ** 2 / 1e-3
    b = bounds((22.5 * DEG, 0.0, 150e5, 50e5, 0.0), air_fraction=0.01)
    assert b["hydraulic"] == pytest.approx(2 * math.sqrt(2) / math.sqrt(K * lever ** 2 / C1), rel=1e-6) == pytest.approx(10.106e-3, rel=1e-3)
    assert b["chamber2"] == pytest.approx(2.785 / (beta2 / 1e-3 * CLM), rel=1e-6)


def test_hydraulic_mode_past_the_end_stop_adds_its_stiffness():
    """theta = -27 deg: phase 73 deg, y = sqrt(1.6829 - 1.666 * 0.292372) = 1.093530 m, x = -0.012098 m
    (past the retracted stop), V1 = 4.75804e-4, V2 = 1.512098e-3 m3, lever 0.728467 m: K = 15e9 *
    9.06816e-3 + k_stop 1e8 = 2.36022e8 N/m, omega_n = 1045.1 rad/s, h <= 2.706 ms."""
    assert bounds((-27.0 * DEG, 0.0, 150e5, 150e5, 0.0))["hydraulic"] == pytest.approx(2.706e-3, rel=1e-3)


def test_hydraulic_mode_past_the_extended_stop_adds_its_stiffness():
    """A 0.4 m stroke (L0 below the 0.85 m base-joint distance l0, so that the stop is read from
    L0: the nominal 1 m stroke's extended end lies past the geometry's reach, y <= l + l0 = 1.83 m).
    y_retracted = 1.605628 - 0.2 = 1.405628 m. theta = 65.6 deg: phase 165.6 deg, y = sqrt(1.6829 +
    1.666 * 0.968583) = 1.815643 m, x = 0.410015 m (past the stop at 0.4 m), lever = 0.833 *
    0.248690 / 1.815643 = 0.114097 m; V1 = 1.320030e-3, V2 = 5e-4 - 1.0015e-5 = 4.89985e-4 m3:
    K = 15e9 (4e-6 / V1 + 1e-6 / V2) + k_stop 1e8 = 7.60667e7 + 1e8 = 1.760667e8 N/m, omega_n^2 =
    1.760667e8 * 0.0130181 / 114.667 = 19988.9, h <= 2 sqrt(2) / 141.38 = 20.006 ms (30.44 ms
    without the stop's stiffness)."""
    assert bounds((65.6 * DEG, 0.0, 150e5, 150e5, 0.0), L0=0.4)["hydraulic"] == pytest.approx(20.006e-3, rel=1e-4)


def test_orifice_mode_with_the_spool_reversed_and_a_tank_pressure():
    """Pr = 5 bar. x_v = +0.01: the rod side drains to tank across p2 - Pr = 5e3 Pa (laminar):
    1.5e13 * (1.537e-5 * 0.01 / 100 + 2e-12) = 23085 1/s, h <= 0.12064 ms. x_v = -0.01: the head
    side drains across p1 - Pr = 5e3 Pa (laminar, 0.18096 ms) and the rod side fills across
    Ps - p2 = 165e5 Pa: 1.5e13 * (1.537e-7 / (2 sqrt(165e5)) + 2e-12) = 313.79 1/s, h <= 8.875 ms."""
    b = bounds((22.5 * DEG, 0.0, 150e5, 5e5 + 5e3, 0.01), Pr=5e5)
    assert b["chamber2"] == pytest.approx(0.12064e-3, rel=1e-4)
    b = bounds((22.5 * DEG, 0.0, 5e5 + 5e3, 150e5, -0.01), Pr=5e5)
    assert b["chamber1"] == pytest.approx(0.18096e-3, rel=1e-4)
    assert b["chamber2"] == pytest.approx(8.875e-3, rel=1e-4)


def test_a_chamber_with_nothing_to_drain_it_has_no_bound():
    """No leakage, valve shut, below the setting: the chamber's rate is 0 and its bound infinite;
    a tiny leakage Clm = 1e-17 gives 1e13 * 1e-17 = 1e-4 1/s, h <= 27850 s."""
    assert bounds((22.5 * DEG, 0.0, 150e5, 150e5, 0.0), Clm=0.0)["chamber1"] == math.inf
    assert bounds((22.5 * DEG, 0.0, 150e5, 150e5, 0.0), Clm=1e-17)["chamber1"] == pytest.approx(27850.0, rel=1e-9)


def test_the_integrator_flags_the_first_step_beyond_the_bound_and_goes_on():
    arm = ArmIntegrator(dict(arm_model.default_parameters(), p2_0=360e5), solver="rk4", rk4_substeps=1)
    arm.advance(0.005, 0.0, 0.0)
    substep, bound, mode = arm.rk4_step_exceeded  # the rod side relieving at 15 deg (V2 = 1.06e-3 m3)
    assert (substep, mode) == (0.005, "chamber2") and 20e-6 < bound < 30e-6
    first = arm.rk4_step_exceeded
    arm.advance(0.005, 0.0, 0.0)  # not refused
    assert arm.rk4_step_exceeded is first
    # within the bound (4 ms of the 6.96 ms spool limit, mid-stroke, nothing relieving): no flag
    arm = ArmIntegrator(dict(arm_model.default_parameters(), theta0=22.5 * DEG, p1_0=150e5, p2_0=150e5), solver="rk4", rk4_substeps=1)
    arm.advance(0.004, 0.0, 0.0)
    assert arm.rk4_step_exceeded is None
    assert ArmIntegrator(arm_model.default_parameters()).rk4_step_exceeded is None  # dopri5: not estimated
    # the substep is h / rk4_substeps: 8 ms in two substeps of 4 ms passes (the spool allows 6.96 ms)
    arm = ArmIntegrator(dict(arm_model.default_parameters(), theta0=22.5 * DEG, p1_0=150e5, p2_0=150e5), solver="rk4", rk4_substeps=2)
    arm.advance(0.008, 0.0, 0.0)
    assert arm.rk4_step_exceeded is None
    arm = ArmIntegrator(dict(arm_model.default_parameters(), p2_0=360e5), solver="rk4", rk4_substeps=4)
    arm.advance(0.005, 0.0, 0.0)
    assert arm.rk4_step_exceeded[0] == 0.00125


def test_the_plant_fmu_logs_one_warning_and_runs_on(fmu_dir, caplog):
    comp = Component.load("rk4bound", fmu_dir / "HydraulicArm.fmu")
    comp.instantiate("rk4bound")
    try:
        comp.slave.setupExperiment(startTime=0.0)
        comp.set_start_values({"solver": "rk4", "rk4_substeps": 1, "p2_0": 360e5})
        comp.slave.enterInitializationMode()
        comp.slave.exitInitializationMode()
        with caplog.at_level(logging.WARNING, logger="hydroarm.fmu.rk4bound"):
            for k in range(3):
                comp.slave.doStep(k * 0.005, 0.005)
        warnings = [r.getMessage() for r in caplog.records if r.getMessage().startswith("rk4:")]
        assert len(warnings) == 1, warnings
        assert "the substep 0.005 s exceeds the stable step" in warnings[0] and "s (its chamber2 mode" in warnings[0]
    finally:
        comp.free()


@pytest.mark.parametrize("plant, substeps", [({}, 1), ({}, 2), ({"beta_e": 30e9}, 2), ({"air_fraction": 0.01}, 1)])
def test_the_flag_comes_at_the_first_step_whose_substep_exceeds_the_smallest_bound(plant, substeps, monkeypatch):
    """The integrator's check (the modes as a tuple, ArmIntegrator._check_rk4_step) flags the step
    that the bounds by name say, with their smallest bound and its mode (the first of the smallest,
    as min over the dict gives it): on the sine, each advance's start state checked here by the
    dict of make_rk4_step_bounds."""
    from bench.monolithic import simulate_monolithic

    seen = []  # (start state, substep, the flag after the step)
    advance = ArmIntegrator.advance

    def recording(self, h, i_valve, tau_ext):
        state = self.state
        result = advance(self, h, i_valve, tau_ext)
        seen.append((state, h / self.rk4_substeps, self.rk4_step_exceeded, self.params))
        return result

    monkeypatch.setattr(ArmIntegrator, "advance", recording)
    with np.errstate(all="ignore"):
        simulate_monolithic(0.5, solver="rk4", rk4_substeps=substeps, plant=plant, kernel="native")  # rk4 x1 diverges at 0.6 s
    by_name = arm_model.make_rk4_step_bounds(seen[0][3])
    flagged_at = next((k for k, (_, _, flag, _) in enumerate(seen) if flag is not None), None)
    expected_at, expected = None, None
    for k, (state, substep, _, _) in enumerate(seen):
        b = by_name(state)
        mode = min(b, key=b.get)
        if substep > b[mode]:
            expected_at, expected = k, (substep, b[mode], mode)
            break
    assert flagged_at == expected_at
    if expected_at is not None:
        assert seen[flagged_at][2] == expected
