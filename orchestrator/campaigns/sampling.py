"""Campaign definitions: random parameters (uniform, normal, loguniform) drawn by a design
(plain Monte Carlo, Latin hypercube or Sobol), full-factorial grid axes, fixed overrides, and the
samples they give (drawn on the client from the seed, so the same seed gives the same samples;
see docs/campaigns.md)."""
import math
import re
from dataclasses import dataclass, field
from itertools import product
from statistics import NormalDist

import numpy as np


from orchestrator.core.scenario import Disturbance, parse_assignment, parse_text_value
from orchestrator.core.units import split_number_and_unit

DISTRIBUTIONS = ("uniform", "normal", "loguniform")
_DIST_USAGE = "uniform(low,high), normal(mean,std) or loguniform(low,high)"
# How the --samples points are placed: "mc" draws each --vary column independently (numpy PCG64);
# "lhs" and "sobol" draw points of the unit cube (scipy.stats.qmc: one stratum per sample in
# every dimension; a scrambled Sobol net) mapped through each law's inverse distribution function.
DESIGNS = ("mc", "lhs", "sobol")
# A quasi-random coordinate of exactly 0 or 1 maps to an infinite normal draw: kept strictly inside.
_UNIT_OPEN = (2.0 ** -53, 1.0 - 2.0 ** -53)
# The scenario's external torque (plant.tau_ext, driven by the master) can be varied too, as
# disturbance.<field>: it is not an FMU variable but a field of the scenario's [disturbance].
DISTURBANCE = "disturbance"
DISTURBANCE_FIELDS = ("magnitude", "start", "duration", "frequency")
_DIST = re.compile(r"^\s*([a-z_]+)\s*\((.*)\)\s*$")


class CampaignError(ValueError):
    """A campaign definition that cannot be run; the message names the option and the value."""


# ----------------------------------------------------------------------------- definition

@dataclass
class Vary:
    """A random parameter: uniform(a = low, b = high), normal(a = mean, b = std), or
    loguniform(a = low, b = high): log(value) uniform on [log low, log high), low > 0.
    units: the units a and b were given in ('' = the parameter's declared unit); a definition
    is sampled once in_declared_units has converted them."""

    component: str
    name: str
    dist: str
    a: float
    b: float
    units: tuple = ("", "")

    @property
    def key(self):
        return f"{self.component}.{self.name}"

    def spec(self):
        return f"{self.key}={self.dist}({self.a!r},{self.b!r})"

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """n independent draws (the Monte Carlo design)."""
        if self.dist == "uniform":
            return rng.uniform(self.a, self.b, n)
        if self.dist == "loguniform":
            return np.exp(rng.uniform(math.log(self.a), math.log(self.b), n))
        return rng.normal(self.a, self.b, n)

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """The values whose distribution function is u (points of [0, 1)): how a Latin hypercube
        or Sobol point of the unit cube becomes this parameter's value."""
        if self.dist == "uniform":
            return self.a + (self.b - self.a) * u
        if self.dist == "loguniform":
            return np.exp(math.log(self.a) + (math.log(self.b) - math.log(self.a)) * u)
        inverse = NormalDist(self.a, self.b).inv_cdf
        return np.array([inverse(float(x)) for x in np.clip(u, *_UNIT_OPEN)])

    def law(self) -> dict:
        """The distribution as campaign.json and the manifest record it."""
        bounds = {"mean": self.a, "std": self.b} if self.dist == "normal" else {"low": self.a, "high": self.b}
        return {"parameter": self.key, "distribution": self.dist, **bounds}


@dataclass
class GridAxis:
    component: str
    name: str
    values: list

    @property
    def key(self):
        return f"{self.component}.{self.name}"


@dataclass
class CampaignDefinition:
    samples: int = 0  # Monte Carlo samples
    vary: list = field(default_factory=list)  # [Vary]
    grid: list = field(default_factory=list)  # [GridAxis]
    seed: int = 0
    design: str = "mc"  # DESIGNS: how the `samples` points of the --vary parameters are placed

    @property
    def keys(self):
        return [v.key for v in self.vary] + [g.key for g in self.grid]

    def grid_points(self):
        return list(product(*[axis.values for axis in self.grid])) if self.grid else [()]

    def size(self) -> int:
        if not (self.vary or self.grid):
            return 0
        return (self.samples if self.vary else 1) * len(self.grid_points())

    def to_dict(self) -> dict:
        return {"monte_carlo_samples": self.samples, "design": self.design,
                "vary": [v.law() for v in self.vary],
                "grid": [{"parameter": g.key, "values": g.values} for g in self.grid],
                "combination": "each Monte Carlo sample with each grid point (full factorial); "
                               "sample id = mc_index * grid_points + grid_index",
                "grid_points": len(self.grid_points()), "total_samples": self.size(),
                "seed": self.seed, "rng": _RNG_NOTE[self.design]}


_RNG_NOTE = {
    "mc": "numpy.random.default_rng(seed) (PCG64); one column per --vary, in order",
    "lhs": "scipy.stats.qmc.LatinHypercube(d = number of --vary, seed = numpy.random.default_rng(seed)); "
           "one dimension per --vary, in order, through its inverse distribution function",
    "sobol": "scipy.stats.qmc.Sobol(d = number of --vary, scramble = True, seed = numpy.random.default_rng(seed)); "
             "one dimension per --vary, in order, through its inverse distribution function",
}


def _split(option: str, item: str, usage: str):
    """(component, name, text) of a --vary/--grid item; component 'disturbance' names a field of
    the scenario's [disturbance] (N.m, s, Hz), every other one an FMU variable."""
    key, eq, text = item.partition("=")
    comp, _, name = key.strip().partition(".")
    if eq and comp == DISTURBANCE:
        if name.strip() not in DISTURBANCE_FIELDS:
            raise CampaignError(f"{option} {item!r}: the disturbance has the fields {', '.join(DISTURBANCE_FIELDS)}, "
                                f"not {name.strip()!r}")
        return comp, name.strip(), text
    return parse_assignment(option, item, usage, CampaignError)


def _bounds(item: str, law: str, text: str) -> list:
    """The two texts of a law's parentheses, split at the comma outside any inner parentheses
    (a unit may hold some: 'uniform(1mA/(rad.s),2mA/(rad.s))')."""
    depth, parts, start = 0, [], 0
    for i, char in enumerate(text):
        depth += {"(": 1, ")": -1}.get(char, 0)
        if char == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    if len(parts) != 2 or not all(part.strip() for part in parts):
        raise CampaignError(f"--vary {item!r}: {law.strip()!r} is not {_DIST_USAGE} with two numbers")
    return [part.strip() for part in parts]


def parse_vary(items) -> list:
    """['plant.M=uniform(22,33)', 'plant.beta_e=loguniform(1GPa,30GPa)'] -> [Vary]. A bound may
    carry a unit; it is converted to the parameter's declared unit (in_declared_units) once its
    FMU is known, and the law's bounds are checked then."""
    out = []
    for item in items or []:
        comp, name, text = _split("--vary", item, f"component.name={_DIST_USAGE}")
        match = _DIST.match(text)
        if not match:
            raise CampaignError(f"--vary {item!r}: {text.strip()!r} is not {_DIST_USAGE} with two numbers")
        dist, bounds = match.group(1), _bounds(item, text, match.group(2))
        if dist not in DISTRIBUTIONS:
            raise CampaignError(f"--vary {item!r}: unknown distribution {dist!r}; expected {_DIST_USAGE}")
        split = [split_number_and_unit(bound) for bound in bounds]
        if None in split:
            raise CampaignError(f"--vary {item!r}: {bounds[split.index(None)]!r} is not a number, nor a number with a unit")
        vary = Vary(comp, name, dist, split[0][0], split[1][0], (split[0][1], split[1][1]))
        if vary.units == ("", ""):
            check_law(vary, item)
        out.append(vary)
    return out


def check_law(vary: Vary, item: str) -> None:
    """CampaignError unless the law's bounds (in its parameter's unit) make a distribution."""
    dist, a, b = vary.dist, vary.a, vary.b
    if not (math.isfinite(a) and math.isfinite(b)):
        raise CampaignError(f"--vary {item!r}: bounds must be finite")
    if dist in ("uniform", "loguniform") and not a < b:
        raise CampaignError(f"--vary {item!r}: {dist}(low,high) needs low < high, got {a!r} >= {b!r}")
    if dist == "loguniform" and not a > 0:
        raise CampaignError(f"--vary {item!r}: loguniform(low,high) needs 0 < low (it is uniform in log(value)), "
                            f"got low = {a!r}")
    if dist == "normal" and not b > 0:
        raise CampaignError(f"--vary {item!r}: normal(mean,std) needs std > 0, got {b!r}")


def in_declared_units(definition: "CampaignDefinition", convert) -> "CampaignDefinition":
    """The definition with every --vary bound and --grid value given with a unit ('1GPa',
    '22000g') as a number in its parameter's declared unit: convert(key, text) -> value (the
    FMU's unit for an FMU variable, the disturbance's own for disturbance.*; a plain or String
    value comes back as it is). A normal law's std is converted as a difference (std - 0 in
    the same unit). Then each law's bounds are checked, and a grid axis whose values coincide
    once converted (plant.M=22kg,22000g: two runs of one point) is refused."""
    vary = []
    for v in definition.vary:
        if v.units == ("", ""):
            vary.append(v)
            continue
        given = f"{v.key}={v.dist}({v.a!r}{v.units[0]},{v.b!r}{v.units[1]})"
        a = convert(v.key, f"{v.a!r}{v.units[0]}") if v.units[0] else v.a
        if v.dist == "normal" and v.units[1]:
            b = convert(v.key, f"{v.b!r}{v.units[1]}") - convert(v.key, f"0{v.units[1]}")
        else:
            b = convert(v.key, f"{v.b!r}{v.units[1]}") if v.units[1] else v.b
        converted = Vary(v.component, v.name, v.dist, float(a), float(b))
        check_law(converted, given)
        vary.append(converted)
    grid = []
    for axis in definition.grid:
        values = [convert(axis.key, value) if isinstance(value, str) else value for value in axis.values]
        seen = {}
        for given, value in zip(axis.values, values):
            if repr(value) in seen:
                raise CampaignError(f"--grid {axis.key}: {seen[repr(value)]!r} and {given!r} are the same value, "
                                    f"{value!r} in its declared unit: give each value once")
            seen[repr(value)] = given
        grid.append(GridAxis(axis.component, axis.name, values))
    return CampaignDefinition(definition.samples, vary, grid, definition.seed, definition.design)


def _grid_value(item: str, key: str, text: str):
    if not text.strip():
        raise CampaignError(f"--grid {item!r}: empty value")
    value = parse_text_value(key, text)
    if isinstance(value, float) and not math.isfinite(value):
        raise CampaignError(f"--grid {item!r}: {text.strip()!r} is not finite")
    return value  # a string stays a String parameter (e.g. plant.solver); the FMU checks it


def parse_grid(items) -> list:
    """['plant.b1=0,2,4'] -> [GridAxis('plant', 'b1', [0, 2, 4])] (numbers, true/false, '<x>deg', strings);
    a value with a unit is converted once its FMU is known (in_declared_units)."""
    out = []
    for item in items or []:
        comp, name, text = _split("--grid", item, "component.name=v1,v2,..., e.g. plant.b1=0,2,4")
        values = [_grid_value(item, f"{comp}.{name}", v) for v in text.split(",")]
        if comp == DISTURBANCE and not all(isinstance(v, (int, float)) and not isinstance(v, bool) or
                                           isinstance(v, str) and split_number_and_unit(v) for v in values):
            raise CampaignError(f"--grid {item!r}: disturbance.{name} takes numbers (or numbers with a unit)")
        if len(set(map(repr, values))) != len(values):
            raise CampaignError(f"--grid {item!r}: repeated value")
        out.append(GridAxis(comp, name, values))
    return out


def make_definition(samples=0, vary=(), grid=(), seed=0, fixed=None, design="mc") -> CampaignDefinition:
    """Check a campaign definition (vary/grid as parsed lists or as CLI strings)."""
    vary = parse_vary(vary) if vary and isinstance(vary[0], str) else list(vary or [])
    grid = parse_grid(grid) if grid and isinstance(grid[0], str) else list(grid or [])
    if samples < 0:
        raise CampaignError(f"--samples {samples}: must not be negative")
    if vary and samples == 0:
        raise CampaignError("--vary needs --samples N with N > 0 (the number of Monte Carlo samples)")
    if samples and not vary:
        raise CampaignError(f"--samples {samples} without --vary: nothing to sample (give --vary component.name=uniform(lo,hi))")
    if not vary and not grid:
        raise CampaignError("nothing to vary: give --samples N with --vary ..., and/or --grid ...")
    keys = [v.key for v in vary] + [g.key for g in grid]
    for key in keys:
        if keys.count(key) > 1:
            raise CampaignError(f"{key} is varied more than once (--vary/--grid)")
        comp, _, name = key.partition(".")
        if fixed and name in fixed.get(comp, {}):
            raise CampaignError(f"{key} is both varied and fixed with --set")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise CampaignError(f"--seed {seed!r}: must be a non-negative integer")
    check_design(design, samples, vary)
    return CampaignDefinition(int(samples), vary, grid, int(seed), design)


def check_design(design: str, samples: int, vary: list) -> None:
    """A design needs --vary parameters to place; Sobol's balance holds for 2^m points only."""
    if design not in DESIGNS:
        raise CampaignError(f"--design {design!r}: must be one of {', '.join(DESIGNS)} "
                            "(mc: Monte Carlo, lhs: Latin hypercube, sobol: scrambled Sobol)")
    if design != "mc" and not vary:
        raise CampaignError(f"--design {design} places the --samples points of the --vary parameters: give --vary ...")
    if design == "sobol" and samples & (samples - 1):
        low = 1 << (samples.bit_length() - 1)
        raise CampaignError(f"--design sobol needs --samples a power of 2 (a Sobol sequence is balanced over 2^m "
                            f"points only): {samples} is not; take {low} or {2 * low}")


def apply_disturbance(scenario, overrides: dict) -> dict:
    """Set the sample's disturbance.* values on `scenario` (a copy the caller owns); returns the
    FMU overrides left. The scenario must have a disturbance to vary (checked before the run)."""
    fields = overrides.get(DISTURBANCE)
    if not fields:
        return overrides
    for name, value in fields.items():
        setattr(scenario.disturbance, name, float(value))
    return {comp: values for comp, values in overrides.items() if comp != DISTURBANCE}


def check_disturbance_keys(keys, scenario) -> None:
    """disturbance.* may be varied only on a scenario that has a disturbance (its type stays)."""
    varied = [k for k in keys if k.startswith(DISTURBANCE + ".")]
    if varied and scenario.disturbance.kind == Disturbance().kind:
        raise CampaignError(f"{', '.join(varied)} varied, but the scenario has no disturbance: give it a "
                            "[disturbance] table with a type (step, pulse or sine)")


def unit_cube_points(design: str, dimensions: int, n: int, seed: int) -> np.ndarray:
    """n points (rows) of [0, 1)^dimensions of the design "lhs" or "sobol", from the seed."""
    from scipy.stats import qmc  # imported by these designs only: scipy.stats takes a while to import

    rng = np.random.default_rng(seed)
    if design == "lhs":
        engine = qmc.LatinHypercube(d=dimensions, seed=rng)
    else:
        engine = qmc.Sobol(d=dimensions, scramble=True, seed=rng)
    return engine.random(n)


def _vary_columns(definition: CampaignDefinition, n: int) -> list:
    """One array of n values per --vary parameter, in order."""
    if not definition.vary:
        return []
    unconverted = [v.key for v in definition.vary if v.units != ("", "")]
    if unconverted:
        raise CampaignError(f"--vary {', '.join(unconverted)}: bounds with a unit are sampled in the declared unit, "
                            "once in_declared_units has converted them (run_campaign does)")
    if definition.design == "mc":
        rng = np.random.default_rng(definition.seed)
        return [v.draw(rng, n) for v in definition.vary]
    points = unit_cube_points(definition.design, len(definition.vary), n, definition.seed)
    return [v.from_unit(points[:, k]) for k, v in enumerate(definition.vary)]


def generate_samples(definition: CampaignDefinition) -> list:
    """[(sample id, {component: {name: value}}, {'comp.name': value})], on the client, seeded."""
    n_mc = definition.samples if definition.vary else 1
    columns = _vary_columns(definition, n_mc)
    points = definition.grid_points()
    out = []
    for i in range(n_mc):
        for j, point in enumerate(points):
            flat = {v.key: float(col[i]) for v, col in zip(definition.vary, columns)}
            flat.update({g.key: value for g, value in zip(definition.grid, point)})
            overrides = {}
            for key, value in flat.items():
                comp, _, name = key.partition(".")
                overrides.setdefault(comp, {})[name] = value
            out.append((i * len(points) + j, overrides, flat))
    return out
