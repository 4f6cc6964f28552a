"""The reference signals the trajectory sends and every controller receives (docs/controller-interface.md):
one definition, so names, units and descriptions cannot drift apart. Declared as the controllers'
inputs; the trajectory turns them into its outputs."""
from slave_support.specs import VariableSpec

REFERENCE_INPUTS = (
    VariableSpec("theta_ref", "input", "rad", 0.0, "Reference arm angle", display_unit="deg"),
    VariableSpec("omega_ref", "input", "rad/s", 0.0, "Reference angular velocity"),
    VariableSpec("alpha_ref", "input", "rad/s2", 0.0, "Reference angular acceleration"),
    VariableSpec("jerk_ref", "input", "rad/s3", 0.0, "Reference angular jerk"),
)
