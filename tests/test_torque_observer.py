"""The lumped-torque observer (controller_fmu/torque_observer.py) against values worked out by
hand from its update tau_est += g C1 (omega - omega_pred) / Tc, g = 1 - exp(-Tc / tau_obs)."""
import math

import pytest

from controller_fmu import torque_observer

C1 = (22.0 + 20.0 / 3.0) * 2.0 ** 2  # kg.m2: (M + m/3) L^2 of the paper's arm, 114.667
TC = 0.005  # s


def test_residual_gain_by_hand():
    """tau_obs = 0.05 s, Tc = 5 ms: g = 1 - e^-0.1 = 0.0951626, C1 / Tc = 22933.3 N.m.s/rad,
    so 2182.395 N.m per rad/s; tau_obs = Tc: g = 1 - 1/e = 0.632121, 14496.63 N.m per rad/s."""
    assert torque_observer.residual_to_torque(C1, TC, 0.05) == pytest.approx(2182.395, rel=1e-6)
    assert torque_observer.residual_to_torque(C1, TC, TC) == pytest.approx(14496.63, rel=1e-6)
    # a slower observer takes less of each residual
    assert torque_observer.residual_to_torque(C1, TC, 0.5) < torque_observer.residual_to_torque(C1, TC, 0.05)


def test_tau_obs_zero_switches_the_observer_off():
    per_residual = torque_observer.residual_to_torque(C1, TC, 0.0)
    assert per_residual == 0.0
    assert torque_observer.updated_torque_estimate(40.0, 0.5, -0.5, per_residual, 1000.0) == 40.0


def test_one_update_by_hand():
    """From 40 N.m, a residual of 0.002 rad/s at 2182.39 N.m per rad/s: 40 + 4.36479 = 44.36479 N.m;
    the opposite residual takes as much away."""
    per_residual = torque_observer.residual_to_torque(C1, TC, 0.05)
    assert torque_observer.updated_torque_estimate(40.0, 0.050, 0.048, per_residual, 1000.0) == pytest.approx(44.36479, rel=1e-6)
    assert torque_observer.updated_torque_estimate(40.0, 0.048, 0.050, per_residual, 1000.0) == pytest.approx(35.63521, rel=1e-6)
    assert torque_observer.updated_torque_estimate(40.0, 0.048, 0.048, per_residual, 1000.0) == 40.0


@pytest.mark.parametrize("omega, bound", [(10.0, 25.0), (-10.0, -25.0)])
def test_the_estimate_is_clipped_to_its_bound(omega, bound):
    """A residual of 10 rad/s would move it by 21824 N.m: it stops at +-tau_max; within the bound
    (the residual 0.01 rad/s: 21.82 N.m) it is not touched."""
    per_residual = torque_observer.residual_to_torque(C1, TC, 0.05)
    assert torque_observer.updated_torque_estimate(0.0, omega, 0.0, per_residual, 25.0) == bound
    assert torque_observer.updated_torque_estimate(0.0, omega / 1000.0, 0.0, per_residual, 25.0) == pytest.approx(
        bound / 25.0 * 21.8239, rel=1e-5)


def test_a_constant_torque_error_is_found_with_the_time_constant_tau_obs():
    """On a rigid arm (no hydraulic stiffness within the period) a torque error dtau the
    prediction lacks makes the residual (dtau - tau_est) Tc / C1: each sample takes the share g of
    what is left, so after n samples tau_est = dtau (1 - (1 - g)^n) = dtau (1 - e^(-n Tc / tau_obs)):
    63.2 % of 200 N.m after tau_obs / Tc = 10 samples, 95.0 % after 30."""
    tau_obs, dtau, tau_est = 0.05, 200.0, 0.0
    per_residual = torque_observer.residual_to_torque(C1, TC, tau_obs)
    found = []
    for _ in range(30):
        residual = (dtau - tau_est) * TC / C1
        tau_est = torque_observer.updated_torque_estimate(tau_est, residual, 0.0, per_residual, 1000.0)
        found.append(tau_est)
    assert found[9] == pytest.approx(200.0 * (1.0 - math.exp(-1.0)), rel=1e-12)  # 126.42 N.m
    assert found[29] == pytest.approx(190.043, rel=1e-5)
