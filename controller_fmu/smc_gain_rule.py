"""The sliding-mode controller's gains from its own model of the plant (docs/controller.md section 7).

Pure Python, standard library only. The rule places the error dynamics relative to the two
rates that limit this loop: the hydraulic natural frequency omega_h (the arm on its oil column,
computed from the controller's bulk-modulus estimate, payload and geometry at mid-stroke) and
the sample rate 1/Tc. Surface, with w3 = 1/k (k = C1 / (A1 J) at mid-stroke, so that w3 e3 is
the arm acceleration the load-pressure error makes):

    s = de_c/dt + lambda e_c,  e_c = w1 e1 + w2 int e1 + w3 int e3
    on s = 0:  e1'' + w1 e1' + w2 e1 = 0 (with e3 = k e1'')

- w1 = FAST_FRACTION * omega_h * max(1, omega_h Tc / (pi/2)): the surface asks a pressure
  error to be removed no faster than the oil column can move the arm (with the model's payload
  its fast pole sits near 0.6 omega_h less the slow one, which leaves room for a payload half as
  heavy, whose omega_h is 1.27 times higher). Where the column swings more than a quarter of its
  period within one sample (omega_h Tc > pi/2) the load pressure follows the valve's flow almost at
  once, and w1 grows as omega_h^2 Tc instead: the pressure error is then weighted less against
  the angle.
- w2 = omega_s * w1 with omega_s = SLOW_RATE_PER_SAMPLE / Tc: the slow pole of the angle error.
- lambda = LAMBDA_PER_SAMPLE / Tc: the decay of e_c on s = 0, 0.7 per sample.
- K / phi = REACHING_PER_SAMPLE / Tc: inside the boundary layer sat is the linear feedback
  ds/dt = -(K/phi) s, a third of s removed per sample (the sampled loop allows up to about 0.5).
- phi = LAYER_SCALE * omega_h (same units as s: rad/s2), K = phi * K/phi.
"""
import math

from plant_fmu import arm_model

FAST_FRACTION = 0.6
QUARTER_SWING = 0.5 * math.pi  # rad: the oil column's phase over one sample period beyond which w1 grows faster
SLOW_RATE_PER_SAMPLE = 0.1
LAMBDA_PER_SAMPLE = 0.7
REACHING_PER_SAMPLE = 1.0 / 3.0
LAYER_SCALE = 1.5  # s per (rad/s): phi = 1.5 omega_h
GAIN_NAMES = ("w1", "w2", "w3", "lam", "K", "phi")


def model_gains(params: dict, beta_e: float, Tc: float) -> dict:
    """The gains w1 (1/s), w2 (1/s2), w3 (rad/(Pa.s2)), lam (1/s), K (rad/s3), phi (rad/s2) for
    the controller's model params with bulk modulus beta_e (Pa) and sample period Tc (s)."""
    J, _, _ = arm_model.mid_stroke_lever_and_volumes(params)
    C1, _ = arm_model.inertia_and_gravity(params)
    omega_h = arm_model.hydraulic_natural_frequency(params, beta_e)
    w1 = FAST_FRACTION * omega_h * max(1.0, omega_h * Tc / QUARTER_SWING)
    phi = LAYER_SCALE * omega_h
    return {"w1": w1, "w2": SLOW_RATE_PER_SAMPLE / Tc * w1, "w3": params["A1"] * J / C1,
            "lam": LAMBDA_PER_SAMPLE / Tc, "K": REACHING_PER_SAMPLE / Tc * phi, "phi": phi}


def resolve_gains(params: dict, beta_e: float, Tc: float) -> dict:
    """params with every gain left at 0 (the default: 'from the model') replaced by model_gains;
    a gain the user gave stays as given."""
    rule = model_gains(params, beta_e, Tc)
    resolved = dict(params)
    for name in GAIN_NAMES:
        if params[name] == 0.0:
            resolved[name] = rule[name]
    return resolved
