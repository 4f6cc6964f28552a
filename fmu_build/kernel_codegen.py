"""The C right-hand side of the arm, generated from plant_fmu/arm_model.py's own syntax tree.

arm_model.py stays the one model a person reads (docs/STYLE: one source, two languages); this
module translates the function a factory returns (``derivatives`` inside ``make_derivatives``,
and ``effective_bulk_modulus`` inside ``make_effective_bulk_modulus``, which it calls) into C over
a declared subset of Python, at build time (fmu_build/kernel_build.py). Code outside the subset
is refused with a :class:`TranslationError` naming the file and line.

The subset (all values are floats; tests are booleans):
- statements: assignment to a name or a tuple of names (the right-hand side evaluated first, as
  Python does), ``+= -= *= /=``, if/elif/else, return (of a name, a tuple, or a tuple and a dict
  with string keys: the ``details`` return), a docstring;
- expressions: float and int literals, names, ``+ - * /`` and ``**``, unary ``-``/``+``/``not``,
  comparisons (chained too), ``and``/``or`` in tests, conditional expressions, calls of the
  closure's math functions (sqrt, cos, sin, tanh of the math module), of ``abs``, ``min`` and
  ``max`` (Python's argument order: the first of equal or unordered values wins), and of a
  function another factory made (``bulk_modulus``), ``name is None`` for such a function;
- names that are neither arguments nor locals are the closure's constants (computed in Python,
  passed in one array of doubles: PARAMETER NAMES below) or the module's globals.

Python semantics that decide bits, kept: the operations in the order written (each Python
operator one C operator, fully parenthesised, compiled with -ffp-contract=off and never
fast-math), ``a if t else b`` as a C conditional, ``**`` through pow, comparisons with NaN false
(as in C). Where Python raises (a division by zero, sqrt of a negative, cos/sin of an infinity,
``**`` out of its domain or overflowing) the C sets a status bit and goes on; the caller then
redoes the whole macro step in Python, which raises as it always did.
An argument with a boolean default (``details=False``) is a variant switch: one C function is
generated per value, with the tests on it folded.
"""
from __future__ import annotations

import ast
import hashlib
import math
from pathlib import Path
from typing import NamedTuple

from plant_fmu import arm_switches, native_kernel

REPO = Path(__file__).resolve().parent.parent
MODEL_SOURCE = REPO / "plant_fmu" / "arm_model.py"
SOLVER_SOURCE = REPO / "plant_fmu" / "ode_solvers.py"

# Names of the math module the translated code may call, with the C kernel's function for each
# (native/arm_kernel.c: the C runtime's, or on Windows the ones the Python side hands over).
MATH_FUNCTIONS = {"sqrt": "hk_sqrt", "cos": "hk_cos", "sin": "hk_sin", "tanh": "hk_tanh"}
# The C helpers (native/arm_kernel.c) that evaluate a comparison of the event-indicator variant:
# each stores left - right in z[slot] and returns the comparison's outcome.
INDICATOR_OPERATORS = {ast.Lt: "hk_z_lt", ast.Gt: "hk_z_gt", ast.LtE: "hk_z_le", ast.GtE: "hk_z_ge", ast.Eq: "hk_z_eq",
                       ast.NotEq: "hk_z_ne"}
# The Dormand-Prince tableau of ode_solvers.py, passed to the C integrators as its exact doubles.
DOPRI5_CONSTANTS = ("_A21", "_A31", "_A32", "_A41", "_A42", "_A43", "_A51", "_A52", "_A53", "_A54", "_A61", "_A62",
                    "_A63", "_A64", "_A65", "_B1", "_B3", "_B4", "_B5", "_B6", "_E1", "_E3", "_E4", "_E5", "_E6", "_E7")


class TranslationError(ValueError):
    """The model uses Python outside the kernel's subset: the message names the file and line."""


class KernelFunction(NamedTuple):
    """Where one translated function is: its factory in the module, the inner def it returns."""
    factory: str
    inner: str


# What the kernel translates: the right-hand side, and the function it calls for each chamber.
RIGHT_HAND_SIDE = KernelFunction("make_derivatives", "derivatives")


class GeneratedKernel(NamedTuple):
    source: str            # the C (a header included by native/arm_kernel.c)
    parameter_names: tuple  # the order of the constants array P
    detail_names: tuple    # the order of the values after the five rates in the details variant
    indicator_names: tuple  # (label, scale key) of each event indicator of k_indicators, in order
    digest: str            # native_kernel.source_digest of the model and the solvers, in the C as a string


def _literal(value: float) -> str:
    """The exact double as a C99 hexadecimal literal."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"non-finite literal {value!r}")
    return f"({value.hex()})" if value < 0 else value.hex()


class _Function:
    """One inner def being translated (its arguments, locals and the closure names it reads)."""

    def __init__(self, translator, factory: ast.FunctionDef, inner: ast.FunctionDef, c_name: str, prefix: str):
        self.t = translator
        self.factory = factory
        self.inner = inner
        self.c_name = c_name
        self.prefix = prefix  # of this function's closure constants in the parameter names
        self.bindings = self._factory_bindings()
        args = inner.args
        if args.vararg or args.kwarg or args.kwonlyargs or args.posonlyargs:
            self.fail(inner, "only plain positional arguments")
        defaults = dict(zip([a.arg for a in args.args][len(args.args) - len(args.defaults):], args.defaults))
        self.switches = {}
        for name, default in defaults.items():
            if not (isinstance(default, ast.Constant) and isinstance(default.value, bool)):
                self.fail(default, "an argument default other than True/False")
            self.switches[name] = default.value
        self.arrays = {node.value.id for node in ast.walk(inner) if isinstance(node, ast.Assign)
                       and isinstance(node.value, ast.Name) and isinstance(node.targets[0], ast.Tuple)}
        self.args = [a.arg for a in args.args if a.arg not in self.switches]
        self.locals = {}  # name -> number of tuple elements (0: a float)
        # The event-indicator variant (translate(..., indicators=True)): one (label, scale key)
        # per comparison the body makes, in the order the C evaluates them; None otherwise.
        self.indicators = None

    def fail(self, node, what: str):
        self.t.fail(node, what)

    def _factory_bindings(self) -> dict:
        """name -> the expression the factory assigns to it (the closure's constants and functions)."""
        bindings = {}
        for stmt in self.factory.body:
            if isinstance(stmt, ast.Assign) and len(stmt.targets) == 1:
                target, value = stmt.targets[0], stmt.value
                if isinstance(target, ast.Name):
                    bindings[target.id] = value
                elif isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple) and len(value.elts) == len(target.elts):
                    bindings.update((t.id, v) for t, v in zip(target.elts, value.elts) if isinstance(t, ast.Name))
                elif isinstance(target, ast.Tuple):
                    bindings.update((t.id, None) for t in target.elts if isinstance(t, ast.Name))
        return bindings

    def kind_of(self, name: str):
        """('math', c name) | ('kernel', _Function) | ('constant', parameter slot)."""
        value = self.bindings.get(name)
        if isinstance(value, ast.Attribute) and isinstance(value.value, ast.Name) and value.value.id == "math":
            if value.attr not in MATH_FUNCTIONS:
                self.fail(value, f"math.{value.attr} (the kernel has {', '.join(MATH_FUNCTIONS)})")
            return "math", MATH_FUNCTIONS[value.attr]
        if isinstance(value, ast.Call) and isinstance(value.func, ast.Name) and self.t.is_factory(value.func.id):
            return "kernel", self.t.nested(value.func.id, name)
        if name in self.bindings or name in self.t.module_globals:
            return "constant", self.t.slot(self.prefix + name)
        return None, None

    # --- statements ------------------------------------------------------------------------
    def translate(self, switches: dict, indicators: bool = False) -> list:
        """The C body for these switch values; with indicators, each comparison also writes its
        event indicator (left - right) to z[k] (INDICATOR_OPERATORS) and self.indicators lists them."""
        self.active = switches
        self.locals = {}
        self.indicators = [] if indicators else None
        assigned = set(self.args)
        lines = self.block(self.inner.body, assigned, 1)
        return lines

    def block(self, body, assigned: set, depth: int) -> list:
        lines = []
        for i, stmt in enumerate(body):
            if i == 0 and isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant) and isinstance(stmt.value.value, str):
                continue  # docstring
            lines += self.statement(stmt, assigned, depth)
            if self._terminates(stmt):
                break  # what follows a return is not reached (as after a folded `if not details: return`)
        return lines

    def _terminates(self, stmt) -> bool:
        if isinstance(stmt, ast.Return):
            return True
        if isinstance(stmt, ast.If):
            folded = self.constant_test(stmt.test)
            taken = [stmt.body, stmt.orelse] if folded is None else [stmt.body if folded else stmt.orelse]
            return all(branch and self._terminates(branch[-1]) for branch in taken)
        return False

    def statement(self, stmt, assigned: set, depth: int) -> list:
        pad = "    " * depth
        if isinstance(stmt, ast.Assign):
            if len(stmt.targets) != 1:
                self.fail(stmt, "chained assignment")
            target = stmt.targets[0]
            if isinstance(target, ast.Name):
                if isinstance(stmt.value, ast.Tuple):
                    values = [self.expr(e, assigned) for e in stmt.value.elts]
                    self._declare(target.id, len(values), stmt)
                    assigned.add(target.id)
                    return [f"{pad}{target.id}__{k} = {v};" for k, v in enumerate(values)]
                value = self.expr(stmt.value, assigned)
                self._declare(target.id, 0, stmt)
                assigned.add(target.id)
                return [f"{pad}{target.id} = {value};"]
            if isinstance(target, ast.Tuple) and all(isinstance(e, ast.Name) for e in target.elts):
                names = [e.id for e in target.elts]
                if isinstance(stmt.value, ast.Call) and isinstance(stmt.value.func, ast.Name):
                    kind, nested = self.kind_of(stmt.value.func.id)
                    if kind == "kernel" and nested.inner_kind == "tuple":
                        if nested.width != len(names):
                            self.fail(stmt, f"unpacking {stmt.value.func.id}'s {nested.width} values into {len(names)} names")
                        call = self.call(stmt.value, assigned, out="ret")
                        for name in names:
                            self._declare(name, 0, stmt)
                        assigned.update(names)
                        return [f"{pad}{{", f"{pad}    double ret[{len(names)}];", f"{pad}    {call};",
                                *[f"{pad}    {name} = ret[{k}];" for k, name in enumerate(names)], f"{pad}}}"]
                if isinstance(stmt.value, ast.Name) and stmt.value.id in self.args and stmt.value.id in self.arrays:
                    for name in names:
                        self._declare(name, 0, stmt)
                    assigned.update(names)
                    return [f"{pad}{name} = {stmt.value.id}[{k}];" for k, name in enumerate(names)]
                if isinstance(stmt.value, ast.Tuple) and len(stmt.value.elts) == len(names):
                    values = [self.expr(e, assigned) for e in stmt.value.elts]  # all evaluated first
                    for name in names:
                        self._declare(name, 0, stmt)
                    assigned.update(names)
                    temps = [f"{pad}{{", *[f"{pad}    double tmp_{k} = {v};" for k, v in enumerate(values)],
                             *[f"{pad}    {name} = tmp_{k};" for k, name in enumerate(names)], f"{pad}}}"]
                    return temps
            self.fail(stmt, "this assignment target (names and tuples of names only; a tuple unpacks an argument or a tuple of the same length)")
        if isinstance(stmt, ast.AugAssign):
            ops = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*"}
            if not isinstance(stmt.target, ast.Name) or type(stmt.op) not in ops and not isinstance(stmt.op, ast.Div):
                self.fail(stmt, "this augmented assignment")
            name = stmt.target.id
            self._read(name, stmt, assigned)
            value = self.expr(stmt.value, assigned)
            if isinstance(stmt.op, ast.Div):
                return [f"{pad}{name} = hk_div({name}, {value}, st);"]
            return [f"{pad}{name} = ({name} {ops[type(stmt.op)]} {value});"]
        if isinstance(stmt, ast.If):
            folded = self.constant_test(stmt.test)
            if folded is not None:
                return self.block(stmt.body if folded else stmt.orelse, assigned, depth) if (stmt.body if folded else stmt.orelse) else []
            test = self.test(stmt.test, assigned)
            body_assigned, else_assigned = set(assigned), set(assigned)
            lines = [f"{pad}if ({test}) {{", *self.block(stmt.body, body_assigned, depth + 1)]
            body_returns = self._returns(stmt.body)
            else_returns = bool(stmt.orelse) and self._returns(stmt.orelse)
            if stmt.orelse:
                lines += [f"{pad}}} else {{", *self.block(stmt.orelse, else_assigned, depth + 1)]
            lines.append(f"{pad}}}")
            # A name is assigned after the if when every branch that falls through assigns it.
            falls = [s for s, r in ((body_assigned, body_returns), (else_assigned, else_returns)) if not r]
            if falls:
                assigned.update(set.intersection(*falls))
            return lines
        if isinstance(stmt, ast.Return):
            return self.ret(stmt, assigned, pad)
        self.fail(stmt, f"the statement {type(stmt).__name__}")

    def _returns(self, body) -> bool:
        return bool(body) and self._terminates(body[-1])

    def _declare(self, name: str, width: int, node):
        if name in self.args or name in self.switches:
            self.fail(node, f"assigning to the argument {name!r}")
        if self.locals.setdefault(name, width) != width:
            self.fail(node, f"{name!r} is both a float and a tuple")

    def ret(self, stmt, assigned, pad) -> list:
        value = stmt.value
        if self.inner_kind == "scalar":
            return [f"{pad}return {self.expr(value, assigned)};"]
        parts = value.elts if isinstance(value, ast.Tuple) and len(value.elts) == 2 and isinstance(value.elts[1], ast.Dict) else [value]
        outs = []
        rates = parts[0]
        if isinstance(rates, ast.Name) and self.locals.get(rates.id):
            self._read(rates.id, rates, assigned)
            outs += [f"{rates.id}__{k}" for k in range(self.locals[rates.id])]
        elif isinstance(rates, ast.Tuple):
            outs += [self.expr(e, assigned) for e in rates.elts]
        else:
            self.fail(stmt, "this return (a tuple, a tuple-valued name, or one of those and a dict of details)")
        if len(parts) == 2:
            detail = parts[1]
            keys = []
            for key, item in zip(detail.keys, detail.values):
                if not (isinstance(key, ast.Constant) and isinstance(key.value, str)):
                    self.fail(detail, "a details dict with keys other than string literals")
                keys.append(key.value)
                outs.append(self.expr(item, assigned))
            self.t.record_details(tuple(keys), detail)
        return [*[f"{pad}out[{k}] = {v};" for k, v in enumerate(outs)], f"{pad}return;"]

    # --- expressions -----------------------------------------------------------------------
    def _read(self, name: str, node, assigned):
        if name in self.locals or name in self.args:
            if name not in assigned:
                self.fail(node, f"{name!r} may be read before it is assigned")
            return name
        return None

    def constant_test(self, node):
        """The value of a test on a variant switch (``details``, ``not details``), else None."""
        if isinstance(node, ast.Name) and node.id in self.switches:
            return self.active[node.id]
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            inner = self.constant_test(node.operand)
            return None if inner is None else not inner
        return None

    def test(self, node, assigned) -> str:
        if isinstance(node, ast.BoolOp):
            op = " && " if isinstance(node.op, ast.And) else " || "
            return "(" + op.join(self.test(v, assigned) for v in node.values) + ")"
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            return f"(!{self.test(node.operand, assigned)})"
        if isinstance(node, ast.Compare):
            return self.compare(node, assigned)
        folded = self.constant_test(node)
        if folded is not None:
            return "1" if folded else "0"
        return f"({self.expr(node, assigned)} != 0.0)"  # a float's truth, NaN true as in Python

    def compare(self, node, assigned) -> str:
        ops = {ast.Lt: "<", ast.Gt: ">", ast.LtE: "<=", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}
        if len(node.ops) == 1 and isinstance(node.ops[0], (ast.Is, ast.IsNot)):
            right = node.comparators[0]
            if not (isinstance(node.left, ast.Name) and isinstance(right, ast.Constant) and right.value is None):
                self.fail(node, "'is' other than 'function is None'")
            kind, nested = self.kind_of(node.left.id)
            if kind != "kernel":
                self.fail(node, f"'{node.left.id} is None' on a name that is no factory-made function")
            flag = f"P[{nested.flag_slot}]"
            return f"({flag} == 0.0)" if isinstance(node.ops[0], ast.Is) else f"({flag} != 0.0)"
        nodes = [node.left] + list(node.comparators)
        terms = [self.expr(n, assigned) for n in nodes]
        parts = []
        for k, op in enumerate(node.ops):
            if type(op) not in ops:
                self.fail(node, f"the comparison {type(op).__name__}")
            if self.indicators is None:
                parts.append(f"({terms[k]} {ops[type(op)]} {terms[k + 1]})")
                continue
            # The switch's event indicator: left - right, whose sign is the test's outcome.
            if not isinstance(nodes[k], ast.Name):
                self.fail(node, "a comparison whose left side is not a name (an event indicator is scaled by its name)")
            label = ast.unparse(ast.Compare(left=nodes[k], ops=[op], comparators=[nodes[k + 1]]))
            slot = len(self.indicators)
            self.indicators.append((label, nodes[k].id))
            parts.append(f"{INDICATOR_OPERATORS[type(op)]}(z, {slot}, {terms[k]}, {terms[k + 1]})")
        return parts[0] if len(parts) == 1 else "(" + " && ".join(parts) + ")"

    def expr(self, node, assigned) -> str:
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                self.fail(node, f"the literal {node.value!r} in arithmetic")
            return _literal(node.value)
        if isinstance(node, ast.Name):
            if self._read(node.id, node, assigned):
                if self.locals.get(node.id):
                    self.fail(node, f"the tuple {node.id!r} used as a number")
                return node.id
            if node.id in self.switches:
                self.fail(node, f"the switch {node.id!r} used as a number")
            kind, slot = self.kind_of(node.id)
            if kind != "constant":
                self.fail(node, f"the name {node.id!r} as a value (not a local, an argument or a closure constant)")
            return f"P[{slot}]"
        if isinstance(node, ast.BinOp):
            left, right = self.expr(node.left, assigned), self.expr(node.right, assigned)
            ops = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*"}
            if type(node.op) in ops:
                return f"({left} {ops[type(node.op)]} {right})"
            if isinstance(node.op, ast.Div):
                return f"hk_div({left}, {right}, st)"
            if isinstance(node.op, ast.Pow):
                return f"hk_pow({left}, {right}, st)"
            self.fail(node, f"the operator {type(node.op).__name__}")
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.USub):
                return f"(-{self.expr(node.operand, assigned)})"
            if isinstance(node.op, ast.UAdd):
                return self.expr(node.operand, assigned)
            self.fail(node, f"the unary operator {type(node.op).__name__} in arithmetic")
        if isinstance(node, ast.IfExp):
            return f"({self.test(node.test, assigned)} ? {self.expr(node.body, assigned)} : {self.expr(node.orelse, assigned)})"
        if isinstance(node, ast.Call):
            return self.call(node, assigned)
        self.fail(node, f"the expression {type(node).__name__}")

    def call(self, node, assigned, out=None) -> str:
        """A call's C expression; ``out``: the array a tuple-valued function writes its values to
        (only as the right-hand side of a tuple assignment)."""
        if node.keywords or not isinstance(node.func, ast.Name):
            self.fail(node, "this call (plain calls of a name with positional arguments only)")
        args = [self.expr(a, assigned) for a in node.args]
        name = node.func.id
        if name in ("min", "max") and name not in self.bindings and len(args) >= 2:
            # Python keeps the first argument unless a later one compares strictly beyond it.
            c = "hk_min2" if name == "min" else "hk_max2"
            result = args[0]
            for a in args[1:]:
                result = f"{c}({result}, {a})"
            return result
        if name == "abs" and name not in self.bindings and len(args) == 1:
            return f"fabs({args[0]})"
        kind, target = self.kind_of(name)
        if kind == "math":
            if len(args) != 1:
                self.fail(node, f"{name} with {len(args)} arguments")
            return f"{target}({args[0]}, st)"
        if kind == "kernel":
            if len(args) != len(target.args):
                self.fail(node, f"{name} with {len(args)} arguments")
            if (target.inner_kind == "tuple") != (out is not None):
                self.fail(node, f"{name}, which returns {'a tuple' if out is None else 'a number'}, used as "
                                f"{'a number' if out is None else 'a tuple'}")
            args = args + ([out] if out else [])
            if self.indicators is not None:
                # Each call site has its own indicators of the called function's comparisons.
                base = len(self.indicators)
                self.indicators += [(f"{ast.unparse(node)}: {label}", key) for label, key in target.nested_indicators]
                return f"{target.c_name}__z(P, st, {', '.join(args)}, z + {base})"
            return f"{target.c_name}(P, st, {', '.join(args)})"
        self.fail(node, f"a call of {name!r} (not a math function of the closure, abs, min, max or a factory-made function)")


class _Translator:
    def __init__(self, source: str, filename: str):
        self.filename = filename
        self.tree = ast.parse(source, filename)
        self.factories = {node.name: node for node in self.tree.body if isinstance(node, ast.FunctionDef)}
        self.module_globals = set()
        for node in self.tree.body:
            if isinstance(node, ast.Assign):
                self.module_globals.update(t.id for t in node.targets if isinstance(t, ast.Name))
        self.slots = []
        self.functions = {}
        self.details = None

    def fail(self, node, what: str):
        raise TranslationError(f"{self.filename}:{getattr(node, 'lineno', '?')}: {what} is outside the kernel's subset of Python "
                               "(fmu_build/kernel_codegen.py)")

    def slot(self, name: str) -> int:
        if name not in self.slots:
            self.slots.append(name)
        return self.slots.index(name)

    def is_factory(self, name: str) -> bool:
        """A module function that returns an inner def (make_effective_bulk_modulus), not a value."""
        node = self.factories.get(name)
        return node is not None and any(isinstance(n, ast.FunctionDef) for n in node.body)

    def inner_def(self, factory_name: str):
        factory = self.factories.get(factory_name)
        if factory is None:
            raise TranslationError(f"{self.filename}: no function {factory_name!r}")
        inner = [n for n in factory.body if isinstance(n, ast.FunctionDef)]
        if len(inner) != 1:
            self.fail(factory, f"{factory_name} with {len(inner)} inner functions (one is translated)")
        return factory, inner[0]

    def nested(self, factory_name: str, bound_as: str) -> _Function:
        """The translated function another factory returns (or None): e.g. bulk_modulus."""
        if bound_as not in self.functions:
            factory, inner = self.inner_def(factory_name)
            fn = _Function(self, factory, inner, f"k_{inner.name}", bound_as + ".")
            # A function that returns a tuple writes it to an array its caller hands it (and may
            # only be unpacked into names); one that returns a number returns a double.
            widths = {len(node.value.elts) if isinstance(node.value, ast.Tuple) else 0
                      for node in ast.walk(inner) if isinstance(node, ast.Return)}
            if len(widths) != 1:
                self.fail(inner, f"{inner.name} returning values of different widths")
            fn.width = widths.pop()
            fn.inner_kind = "tuple" if fn.width else "scalar"
            fn.flag_slot = self.slot(bound_as + " is not None")
            self.functions[bound_as] = fn
            fn.z_body = fn.translate({}, indicators=True)
            fn.nested_indicators = fn.indicators
            fn.body = fn.translate({})
        return self.functions[bound_as]

    def record_details(self, keys: tuple, node):
        if self.details not in (None, keys):
            self.fail(node, "two details dicts with different keys")
        self.details = keys


def _c_function(fn: _Function, body: list, signature: str) -> str:
    decls = []
    for name, width in fn.locals.items():
        decls += [f"{name}__{k}" for k in range(width)] if width else [name]
    lines = [f"static {signature}", "{"]
    if decls:
        lines.append("    double " + ", ".join(decls) + ";")
    lines += body
    lines.append("}")
    return "\n".join(lines)


def model_digest() -> str:
    """The digest the loader checks the library against (native_kernel.source_digest)."""
    return native_kernel.source_digest(MODEL_SOURCE.read_bytes(), SOLVER_SOURCE.read_bytes())


def generate(model_source: str | None = None, filename: str = "plant_fmu/arm_model.py") -> GeneratedKernel:
    """Translate the model (arm_model.py's text, or ``model_source``) into the kernel's C header."""
    source = MODEL_SOURCE.read_text() if model_source is None else model_source
    t = _Translator(source, filename)
    factory, inner = t.inner_def(RIGHT_HAND_SIDE.factory)
    rhs = _Function(t, factory, inner, "k_rates", "")
    rhs.inner_kind = "tuple"
    if len(rhs.args) != 3 or rhs.args[0] not in rhs.arrays:
        t.fail(inner, f"{inner.name}'s signature (state, input, input[, switch=False])")
    state, u1, u2 = rhs.args
    variants = []
    if rhs.switches and len(rhs.switches) != 1:
        t.fail(inner, "more than one switch argument")
    switch = next(iter(rhs.switches), None)
    for value, c_name in ((False, "k_rates"), (True, "k_details")):
        if switch is None and value:
            break
        body = rhs.translate({switch: value} if switch else {})
        variants.append(_c_function(rhs, body, f"void {c_name}(const double *P, int *st, const double *{state}, double {u1}, "
                                               f"double {u2}, double *out)"))
    if switch is not None and t.details is None:
        t.fail(inner, "a switch without a details dict")
    # The event-indicator variant: the rates of k_rates, and every comparison's indicator in z.
    body = rhs.translate({switch: False} if switch else {}, indicators=True)
    indicator_names = tuple(rhs.indicators)
    declared = tuple(tuple(item) for item in arm_switches.switches(source))
    if indicator_names != declared:
        raise TranslationError(f"{filename}: the kernel's event indicators {indicator_names} are not the switches "
                               f"plant_fmu/arm_switches.py reads from the model {declared}: the two walks disagree")
    variants.append(_c_function(rhs, body, f"void k_indicators(const double *P, int *st, const double *{state}, "
                                           f"double {u1}, double {u2}, double *out, double *z)"))
    nested = []
    for fn in t.functions.values():
        # A tuple-valued function writes its values to the array its caller hands it (out).
        returns = "void" if fn.width else "double"
        arguments = ", ".join([f"double {a}" for a in fn.args] + (["double *out"] if fn.width else []))
        nested.append(_c_function(fn, fn.body, f"{returns} {fn.c_name}(const double *P, int *st, {arguments})"))
        nested.append(_c_function(fn, fn.z_body, f"{returns} {fn.c_name}__z(const double *P, int *st, {arguments}, double *z)"))
    solver = ast.parse(SOLVER_SOURCE.read_text(), "plant_fmu/ode_solvers.py")
    namespace = {}
    for node in solver.body:
        if isinstance(node, ast.Assign) and any(isinstance(tg, (ast.Name, ast.Tuple)) for tg in node.targets):
            exec(compile(ast.Module([node], type_ignores=[]), "plant_fmu/ode_solvers.py", "exec"), {}, namespace)  # the tableau's arithmetic, as Python does it
    tableau = "\n".join(f"#define DP{name} {_literal(namespace[name])}" for name in DOPRI5_CONSTANTS)
    digest = model_digest() if model_source is None else hashlib.sha256(source.encode()).hexdigest()[:16]
    details = t.details or ()
    header = "\n".join([
        "/* GENERATED by fmu_build/kernel_codegen.py from plant_fmu/arm_model.py and plant_fmu/ode_solvers.py:",
        "   do not edit; the build writes it anew (fmu_build/kernel_build.py). */",
        f'#define HK_MODEL_DIGEST "{digest}"',
        f'#define HK_PARAMETER_NAMES "{",".join(t.slots)}"',
        f"#define HK_PARAMETER_COUNT {len(t.slots)}",
        f'#define HK_DETAIL_NAMES "{",".join(details)}"',
        f"#define HK_DETAIL_COUNT {len(details)}",
        f'#define HK_INDICATOR_NAMES "{";".join(f"{label}|{key}" for label, key in indicator_names)}"',
        f"#define HK_INDICATOR_COUNT {len(indicator_names)}",
        tableau,
        *nested,
        *variants,
        "",
    ])
    return GeneratedKernel(header, tuple(t.slots), tuple(details), indicator_names, digest)
