"""The sliding-mode controller's lumped-torque observer (docs/controller.md section 7), pure Python.

The one-period prediction of the controller's model holds the torque estimate tau_est (N.m)
over the period; what the arm did differently shows in the residual r = omega - omega_pred
(rad/s) of the predicted angular velocity. A constant torque error dtau (N.m: payload, friction,
an external torque) makes r = dtau Tc / C1 (less the hydraulic stiffness' share within the
period), C1 (kg.m2) the arm's inertia about its pivot, so the update

    tau_est += g C1 r / Tc,  g = 1 - exp(-Tc / tau_obs),

is a first-order low pass of the torque error with a time constant of about tau_obs (s), and
tau_est converges to dtau. It is clipped to +-tau_max (N.m): the reaching condition of the law
needs the true lumped torque within that bound.
"""
import math


def residual_to_torque(C1: float, Tc: float, tau_obs: float) -> float:
    """g C1 / Tc (N.m per rad/s of omega residual), g = 1 - exp(-Tc / tau_obs); 0 for tau_obs = 0,
    which switches the estimate off (the paper's law). C1 in kg.m2, Tc and tau_obs in s."""
    gain = 0.0 if tau_obs == 0.0 else 1.0 - math.exp(-Tc / tau_obs)
    return gain * C1 / Tc


def updated_torque_estimate(tau_est: float, omega: float, omega_pred: float, per_residual: float,
                            tau_max: float) -> float:
    """tau_est (N.m) after a sample whose measured omega (rad/s) the prediction put at omega_pred
    (rad/s): moved by per_residual (residual_to_torque, N.m per rad/s) times the residual and
    clipped to [-tau_max, tau_max] (N.m)."""
    tau_est += per_residual * (omega - omega_pred)
    return max(-tau_max, min(tau_max, tau_est))
