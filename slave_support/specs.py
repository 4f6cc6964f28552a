"""Declarations of FMU variables and parameter checks, shared by the pure models and the FMU adapters.

Standard library only: this module is packed into every FMU's resources.
"""
import math
from typing import NamedTuple, Optional, Sequence


class VariableSpec(NamedTuple):
    """One scalar variable as the FMU shows it (all values SI unless `unit` says otherwise)."""

    name: str
    causality: str  # "parameter", "input", "output", "local"
    unit: str  # unit name, must be defined in UNIT_DEFINITIONS ("" for dimensionless, shown as "1")
    start: object  # float, int or str
    description: str
    check: str = "finite"  # "finite", "positive", "nonnegative", "choice", "any"
    choices: Sequence[str] = ()
    variability: str = ""  # "" lets the adapter pick: parameters fixed/tunable, others continuous/discrete
    display_unit: str = ""


# Unit name -> (FMI BaseUnit exponents or None, factor to the base unit).
UNIT_DEFINITIONS = {
    "1": ({}, 1.0),
    "m": ({"m": 1}, 1.0),
    "m2": ({"m": 2}, 1.0),
    "m3": ({"m": 3}, 1.0),
    "m/s": ({"m": 1, "s": -1}, 1.0),
    "m3/s": ({"m": 3, "s": -1}, 1.0),
    "kg": ({"kg": 1}, 1.0),
    "s": ({"s": 1}, 1.0),
    "1/s": ({"s": -1}, 1.0),
    "1/s2": ({"s": -2}, 1.0),
    "rad": ({"rad": 1}, 1.0),
    "rad/s": ({"rad": 1, "s": -1}, 1.0),
    "rad/s2": ({"rad": 1, "s": -2}, 1.0),
    "rad/s3": ({"rad": 1, "s": -3}, 1.0),
    "deg": ({"rad": 1}, math.pi / 180.0),
    "m/s2": ({"m": 1, "s": -2}, 1.0),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0),
    "N/m": ({"kg": 1, "s": -2}, 1.0),
    "N.s/m": ({"kg": 1, "s": -1}, 1.0),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "N.m.s/rad": ({"kg": 1, "m": 2, "s": -1, "rad": -1}, 1.0),
    "Pa": ({"kg": 1, "m": -1, "s": -2}, 1.0),
    "m3/(s.Pa)": ({"kg": -1, "m": 4, "s": 1}, 1.0),
    # Flow gain of Q = kq * sqrt(dp) * x_spool: m3/s per (m * sqrt(Pa)); half-integer exponents
    # have no FMI BaseUnit, so this unit is declared by name only.
    "m2/(s.Pa0.5)": (None, 1.0),
    "mA": ({"A": 1}, 1e-3),
    "m/mA": ({"m": 1, "A": -1}, 1e3),
    "mA2.s": ({"A": 2, "s": 1}, 1e-6),
    "mA/s": ({"A": 1, "s": -1}, 1e-3),
    "mA/rad": ({"A": 1, "rad": -1}, 1e-3),
    "mA/(rad.s)": ({"A": 1, "rad": -1, "s": -1}, 1e-3),
    "mA.s/rad": ({"A": 1, "rad": -1, "s": 1}, 1e-3),
    "mA/Pa": ({"A": 1, "kg": -1, "m": 1, "s": 2}, 1e-3),
    "1/Pa": ({"kg": -1, "m": 1, "s": 2}, 1.0),
    "rad/(Pa.s2)": ({"rad": 1, "kg": -1, "m": 1}, 1.0),
    "s/Pa": ({"kg": -1, "m": 1, "s": 3}, 1.0),
    "rad.s": ({"rad": 1, "s": 1}, 1.0),
    "Pa.s": ({"kg": 1, "m": -1, "s": -1}, 1.0),
    "Pa/s": ({"kg": 1, "m": -1, "s": -3}, 1.0),
}


class ParameterError(ValueError):
    """A parameter or input value that the model cannot accept; names the variable and the value."""

    def __init__(self, name: str, value: object, reason: str):
        self.name = name
        self.value = value
        super().__init__(f"{name} = {value!r}: {reason}")


def check_value(spec: VariableSpec, value: object) -> Optional[str]:
    """Return why `value` is not acceptable for `spec`, or None when it is."""
    if spec.check == "any":
        return None
    if spec.check == "choice":
        if value not in spec.choices:
            return f"must be one of {', '.join(spec.choices)}"
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return "must be a number"
    if not math.isfinite(value):
        return "must be finite"
    if spec.check == "positive" and not value > 0:
        return "must be positive"
    if spec.check == "nonnegative" and not value >= 0:
        return "must not be negative"
    return None


def validate_values(specs: Sequence[VariableSpec], values: dict) -> None:
    """Raise ParameterError for the first value in `values` that its spec rejects."""
    for spec in specs:
        if spec.name in values:
            reason = check_value(spec, values[spec.name])
            if reason:
                raise ParameterError(spec.name, values[spec.name], reason)
