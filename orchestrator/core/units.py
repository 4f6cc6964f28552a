"""Values with a unit: "40mA", "0.04 A", "22kg", "315bar", "1.5GPa", "20deg", "0.18A/rad".

A value given with a unit is converted to the unit the variable declares in its FMU's
modelDescription.xml (its Unit's BaseUnit: exponents of kg, m, s, A, K, mol, cd, rad and a
factor to them); a plain number is taken as already in that declared unit (a current in mA, a
PID gain in mA/rad: `hydroarm info FMU` lists the units). A unit whose dimension differs from
the declared one is refused, naming both.

A unit is a product of factors separated by '.' or '*', '/' dividing by what follows (a factor
or a parenthesised group), each factor an optional SI prefix, a unit symbol of UNITS and an
optional exponent: 'mA', 'N.m', 'm3/s', 'mA/(rad.s)', 'L/min'.
"""
import math
import re
from dataclasses import dataclass

BASE_DIMENSIONS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")  # FMI 2.0's BaseUnit attributes

SI_PREFIXES = {"T": 1e12, "G": 1e9, "M": 1e6, "k": 1e3, "h": 1e2, "c": 1e-2, "m": 1e-3, "u": 1e-6, "\u00b5": 1e-6,
               "n": 1e-9, "p": 1e-12}

# symbol -> ({base dimension: exponent}, value of one of it in the base units, prefixes allowed)
UNITS = {
    "g": ({"kg": 1}, 1e-3, True),
    "m": ({"m": 1}, 1.0, True),
    "s": ({"s": 1}, 1.0, True),
    "min": ({"s": 1}, 60.0, False),
    "h": ({"s": 1}, 3600.0, False),
    "Hz": ({"s": -1}, 1.0, True),
    "A": ({"A": 1}, 1.0, True),
    "K": ({"K": 1}, 1.0, True),
    "mol": ({"mol": 1}, 1.0, True),
    "cd": ({"cd": 1}, 1.0, False),
    "rad": ({"rad": 1}, 1.0, True),
    "deg": ({"rad": 1}, math.pi / 180.0, False),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0, True),
    "Pa": ({"kg": 1, "m": -1, "s": -2}, 1.0, True),
    "bar": ({"kg": 1, "m": -1, "s": -2}, 1e5, True),
    "J": ({"kg": 1, "m": 2, "s": -2}, 1.0, True),
    "W": ({"kg": 1, "m": 2, "s": -3}, 1.0, True),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1.0, True),
    "L": ({"m": 3}, 1e-3, True),
    "l": ({"m": 3}, 1e-3, True),
    "1": ({}, 1.0, False),
}

# Names of the dimensions an error message is likely to meet (else the base units are shown).
DIMENSION_NAMES = {
    (("kg", 1),): "mass", (("m", 1),): "length", (("s", 1),): "time", (("A", 1),): "current",
    (("rad", 1),): "angle", (("kg", 1), ("m", -1), ("s", -2)): "pressure", (("kg", 1), ("m", 1), ("s", -2)): "force",
    (("kg", 1), ("m", 2), ("s", -2)): "torque or energy", (("s", -1),): "frequency", (): "dimensionless",
    (("m", 3),): "volume", (("m", 3), ("s", -1)): "volume flow", (("rad", 1), ("s", -1)): "angular velocity",
    (("A", 1), ("rad", -1)): "current per angle",
}

_NUMBER_AND_UNIT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([^\s\d.+\-].*?)\s*$")
_FACTOR = re.compile(r"([A-Za-z\u00b5]+|1)(-?\d+(?:\.\d+)?)?")
# a symbol with its exponent ('m3', 'Pa0.5'), an operator or parenthesis, or any other character
_TOKEN = re.compile(r"[A-Za-z\u00b5]+-?\d+(?:\.\d+)?|[A-Za-z\u00b5]+|[()./*]|\S")


class UnitError(ValueError):
    """A unit that cannot be read or converted; the message says why."""


@dataclass(frozen=True)
class Dimension:
    """Exponents of the base dimensions and the value of one unit in the base units."""

    exponents: tuple  # ((base, exponent), ...) sorted, zero exponents left out
    scale: float
    offset: float = 0.0  # value in base units = scale * x + offset (FMI's BaseUnit offset)

    @classmethod
    def of(cls, exponents: dict, scale: float, offset: float = 0.0) -> "Dimension":
        return cls(tuple(sorted((k, v) for k, v in exponents.items() if v)), scale, offset)

    def describe(self) -> str:
        """'a mass (kg)', 'an angle (rad)', 'a kg.m2' for a dimension without a name here."""
        base = ".".join(f"{k}{'' if v == 1 else v}" for k, v in self.exponents) or "1"
        name = DIMENSION_NAMES.get(self.exponents)
        text = f"{name} ({base})" if name else base
        return f"{'an' if text[0] in 'aeiou' else 'a'} {text}"


def in_base_units(number: float, unit: Dimension) -> str:
    """The text '<value> <base units>' ('2.2e4 kg', '3.15e7 kg.m-1.s-2') of number in a unit
    given by its Dimension (a unit a file defines by its BaseUnit, as an SSP package's
    ssc:Unit): in_declared_unit reads it like any other value with a unit."""
    base = ".".join(f"{k}{'' if v == 1 else v}" for k, v in unit.exponents) or "1"
    return f"{number * unit.scale + unit.offset!r} {base}"


def split_number_and_unit(text: str):
    """'40mA' -> (40.0, 'mA'), '1e9' -> (1e9, ''); None for text that is neither a number nor a
    number followed by a unit."""
    try:
        return float(text), ""
    except ValueError:
        pass
    match = _NUMBER_AND_UNIT.match(text)
    if match is None:
        return None
    return float(match.group(1)), match.group(2)


def _symbol(atom: str):
    """(exponents, scale) of 'mA', 'kg', 'bar', 'deg', ...: a whole symbol first, else a prefix and a symbol."""
    if atom in UNITS:
        exponents, scale, _ = UNITS[atom]
        return exponents, scale
    for prefix, factor in SI_PREFIXES.items():
        rest = atom[len(prefix):]
        if atom.startswith(prefix) and rest in UNITS and UNITS[rest][2]:
            exponents, scale, _ = UNITS[rest]
            return exponents, factor * scale
    raise UnitError(f"unknown unit {atom!r} (known: an SI prefix {'/'.join(k for k in SI_PREFIXES if k != 'u')} "
                    f"and one of {', '.join(k for k in UNITS if k != '1')}, combined with '.', '/' and exponents, e.g. mA/rad, N.m, m3/s)")


def parse_unit(text: str) -> Dimension:
    """The Dimension of a unit text such as 'mA/(rad.s)'; UnitError if it cannot be read."""
    tokens = _TOKEN.findall(text)
    position = 0

    def product():
        nonlocal position
        exponents, scale, sign = {}, 1.0, 1
        expect_factor = True
        while position < len(tokens):
            token = tokens[position]
            if token == ")":
                break
            position += 1
            if token in ".*/":
                if expect_factor:
                    raise UnitError(f"{text!r}: a unit is missing before {token!r}")
                sign = -1 if token == "/" else 1
                expect_factor = True
                continue
            if not expect_factor:
                raise UnitError(f"{text!r}: {token!r} must be joined to what precedes with '.' or '/'")
            if token == "(":
                inner_exponents, inner_scale = product()
                if position >= len(tokens) or tokens[position] != ")":
                    raise UnitError(f"{text!r}: unbalanced parenthesis")
                position += 1
                power = 1.0
            else:
                match = _FACTOR.fullmatch(token)
                if match is None:
                    raise UnitError(f"{text!r}: {token!r} is not a unit")
                inner_exponents, inner_scale = _symbol(match.group(1))
                power = float(match.group(2)) if match.group(2) else 1.0
            for base, exponent in inner_exponents.items():
                exponents[base] = exponents.get(base, 0) + sign * power * exponent
            scale *= inner_scale ** (sign * power)
            expect_factor, sign = False, 1
        if expect_factor:
            raise UnitError(f"{text!r}: a unit is missing at the end")
        return exponents, scale

    exponents, scale = product()
    if position != len(tokens):
        raise UnitError(f"{text!r}: unbalanced parenthesis")
    return Dimension.of({k: int(v) if float(v).is_integer() else v for k, v in exponents.items()}, scale)


def declared_dimension(model_description, unit_name: str):
    """The Dimension of a unit the modelDescription declares (its BaseUnit); None if it declares
    none for that name (a unit by name only)."""
    for unit in model_description.unitDefinitions or ():
        if unit.name == unit_name and unit.baseUnit is not None:
            base = unit.baseUnit
            return Dimension.of({k: getattr(base, k) for k in BASE_DIMENSIONS}, base.factor, base.offset)
    return None


def variable_unit(variable) -> str:
    """The unit a variable declares (its own, else its declared type's), '' if none."""
    unit = getattr(variable, "unit", None)
    if not unit and getattr(variable, "declaredType", None) is not None:
        unit = getattr(variable.declaredType, "unit", None)
    return unit or ""


def in_declared_unit(key: str, text: str, variable, model_description) -> float:
    """The number of text ('<number><unit>') in the unit `variable` declares; UnitError naming
    key, the value and both units if they cannot be converted."""
    number, unit_text = _number_and_unit(key, text)
    declared = variable_unit(variable)
    if unit_text in ("", declared):
        return number
    given = _given_unit(key, text, unit_text)
    if not declared or declared == "1":
        if given.exponents:
            raise UnitError(f"{key} = {text!r}: {key} is dimensionless, {unit_text} is {given.describe()}")
        return number * given.scale
    target = declared_dimension(model_description, declared)
    if target is None:
        raise UnitError(f"{key} = {text!r}: {key} is in {declared}, which its FMU declares by name only: "
                        f"give the value in {declared} or as a plain number")
    return _converted(key, text, number, unit_text, given, declared, target)


def in_unit(key: str, value, unit: str) -> float:
    """value as a number in `unit` (a unit text, e.g. 's', 'N.m', 'Hz'): a plain number is in it
    already, a text '<number><unit>' ('2 min', '5ms') is converted; UnitError naming key, the
    value and both units if it cannot be (a quantity of the scenario's own, not an FMU's)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if not isinstance(value, str):
        raise UnitError(f"{key} = {value!r}: expected a number in {unit} or a number with a unit, e.g. '1.5 {unit}'")
    number, unit_text = _number_and_unit(key, value)
    if unit_text in ("", unit):
        return number
    return _converted(key, value, number, unit_text, _given_unit(key, value, unit_text), unit, parse_unit(unit))


def _number_and_unit(key: str, text: str):
    split = split_number_and_unit(text)
    if split is None:
        raise UnitError(f"{key} = {text!r}: not a number, nor a number with a unit")
    return split


def _given_unit(key: str, text: str, unit_text: str) -> Dimension:
    try:
        return parse_unit(unit_text)
    except UnitError as error:
        raise UnitError(f"{key} = {text!r}: {error}") from None


def _converted(key, text, number, unit_text, given: Dimension, declared: str, target: Dimension) -> float:
    if given.exponents != target.exponents:
        raise UnitError(f"{key} = {text!r}: {unit_text} is {given.describe()}, but {key} is declared in "
                        f"{declared}, {target.describe()}: the dimensions differ")
    return (number * given.scale - target.offset) / target.scale
