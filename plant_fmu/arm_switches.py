"""The switches of the arm's right-hand side: every comparison arm_model.make_derivatives's
``derivatives`` makes (and those of the entrained air's ``effective_bulk_modulus``, once per call
site), in the order the right-hand side evaluates them. A Model Exchange host gets one event
indicator per switch (plant_fmu/hydraulic_arm_me_slave.py, docs/model.md "Switches and events").

Standard library only (this module runs inside the FMU): the list is read from arm_model.py's
own syntax tree, the source the C kernel is generated from. fmu_build/kernel_codegen.py writes
the kernel's indicator of each comparison in its own translation order and stops the build
unless that order and these labels agree, so the FMU's declared indicators and the kernel's are
one list.
"""
import ast
from typing import NamedTuple

from plant_fmu import arm_model

# The factory whose inner def is the right-hand side, and the factories of the functions it
# calls (by the closure name it binds them to): as kernel_codegen.RIGHT_HAND_SIDE.
RIGHT_HAND_SIDE_FACTORY = "make_derivatives"


class Switch(NamedTuple):
    label: str  # the comparison as written ("x < 0.0"), after "call: " for a called function's
    key: str    # its left operand's name: the quantity arm_model.switch_scales scales it by


def _inner_def(factory: ast.FunctionDef) -> ast.FunctionDef:
    return next(node for node in factory.body if isinstance(node, ast.FunctionDef))


def _nested_factories(factory: ast.FunctionDef, factories: dict) -> dict:
    """Closure name -> the factory whose inner def it is bound to (bulk_modulus -> make_effective_bulk_modulus)."""
    found = {}
    for stmt in factory.body:
        if (isinstance(stmt, ast.Assign) and len(stmt.targets) == 1 and isinstance(stmt.targets[0], ast.Name)
                and isinstance(stmt.value, ast.Call) and isinstance(stmt.value.func, ast.Name)
                and stmt.value.func.id in factories
                and any(isinstance(n, ast.FunctionDef) for n in factories[stmt.value.func.id].body)):
            found[stmt.targets[0].id] = factories[stmt.value.func.id]
    return found


def _comparisons(node, nested: dict, factories: dict, prefix: str, out: list) -> None:
    """Append the Switch of every comparison under node, in evaluation order (fields in the order
    Python evaluates them: a test before its branches, a call's arguments before its body)."""
    if isinstance(node, ast.Compare):
        if len(node.ops) == 1 and isinstance(node.ops[0], (ast.Is, ast.IsNot)):
            return  # `bulk_modulus is None`: a constant of the model, not a switch
        for child in [node.left] + list(node.comparators):
            _comparisons(child, nested, factories, prefix, out)
        terms = [node.left] + list(node.comparators)
        for k, op in enumerate(node.ops):
            single = ast.Compare(left=terms[k], ops=[op], comparators=[terms[k + 1]])
            out.append(Switch(prefix + ast.unparse(single), terms[k].id))
        return
    if isinstance(node, ast.If):
        _comparisons(node.test, nested, factories, prefix, out)
        for stmt in node.body + node.orelse:
            _comparisons(stmt, nested, factories, prefix, out)
        return
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in nested:
        for arg in node.args:
            _comparisons(arg, nested, factories, prefix, out)
        factory = nested[node.func.id]
        inner = _inner_def(factory)
        for stmt in inner.body:
            _comparisons(stmt, _nested_factories(factory, factories), factories, f"{ast.unparse(node)}: ", out)
        return
    for child in ast.iter_child_nodes(node):
        _comparisons(child, nested, factories, prefix, out)


# The model's source, read once at import: a copy of this package imported from an FMU's
# extracted resources stays in sys.modules after that folder is removed, and must still answer.
with open(arm_model.__file__, encoding="utf-8") as _model_file:
    _MODEL_SOURCE = _model_file.read()


def switches(source: str = None) -> tuple:
    """Every Switch of the right-hand side (arm_model.py's, or the model ``source``), in order."""
    if source is None:
        source = _MODEL_SOURCE
    tree = ast.parse(source)
    factories = {node.name: node for node in tree.body if isinstance(node, ast.FunctionDef)}
    factory = factories[RIGHT_HAND_SIDE_FACTORY]
    out = []
    for stmt in _inner_def(factory).body:
        if isinstance(stmt, ast.If) and isinstance(stmt.test, ast.UnaryOp) and isinstance(stmt.test.operand, ast.Name) \
                and stmt.test.operand.id == "details":
            break  # the `if not details: return rates` that ends the rates (the details follow it)
        _comparisons(stmt, _nested_factories(factory, factories), factories, "", out)
    return tuple(out)


def switch_scales(params: dict) -> dict:
    """Switch key -> the size of that quantity (in its unit), by which its event indicator is
    divided so that it is about one away from the switch (the standard's advice):
    x (m) the stroke L0; f_stop (N) the cylinder's largest force (Ps - Pr) A1; V1, V2 (m3) the
    dead volume V0; xv (m) the spool's travel at the controllers' current limit
    K_I RELIEF_SIZING_CURRENT_MA; the pressures and pressure drops (Pa) the supply's Ps - Pr;
    p1_dot, p2_dot, rate (Pa/s) that pressure over the valve's time constant tau_v."""
    pressure = params["Ps"] - params["Pr"]
    return {
        "x": params["L0"], "f_stop": pressure * params["A1"], "V1": params["V0"], "V2": params["V0"],
        "xv": params["K_I"] * arm_model.RELIEF_SIZING_CURRENT_MA, "dp1": pressure, "dp2": pressure,
        "p1": pressure, "p2": pressure, "p": pressure,
        "p1_dot": pressure / params["tau_v"], "p2_dot": pressure / params["tau_v"],
        # The names inside the model's shared helpers (arm_model: orifice, pressure_rate), whose
        # comparisons are switches at each call site.
        "dp": pressure, "rate": pressure / params["tau_v"],
    }
