"""Option values shared by the command line and the modules it drives (below cli.py, so that
nothing imports the command line)."""
from orchestrator.core.scenario import parse_assignment, parse_text_value


class CliError(Exception):
    """A user-facing error: printed without traceback."""


def parse_sets(items) -> dict:
    """--set component.name=value ... -> {component: {name: value}}: a plain number is in the
    variable's declared unit, '<number><unit>' (40mA, 20deg) is converted to it (core/units.py)."""
    overrides = {}
    for item in items or []:
        comp, name, text = parse_assignment("--set", item, "component.name=value, e.g. plant.M=33")
        overrides.setdefault(comp, {})[name] = parse_text_value(f"{comp}.{name}", text)
    return overrides
