"""The arm's native kernel from Python: one ctypes call per macro step (standard library only).

The kernel (fmu_build/native/arm_kernel.c over the right-hand side fmu_build/kernel_codegen.py
generates from arm_model.py) integrates one macro step with dopri5 or RK4 and the cavitation
clamp in C, bit for bit the Python's (plant_fmu/ode_solvers.py). Its constants are the closure's
of arm_model.make_derivatives, read from the Python function itself by the names the library
lists, so the C and the Python always run on the same numbers.

A step the kernel cannot vouch for (Python would raise there, dopri5 fails, the end state is not
finite) comes back as None: the caller redoes it in Python, so every error and status is the
Python's. In an FMU the libraries sit beside this module (KERNEL_DIR/<target>/); the repository's
own runs (tests, benchmark) name the one they built (use_library).
"""
import ctypes
import hashlib
import operator
import os
import platform
import re
import struct
import sys

KERNELS = ("native", "python")
KERNEL_NAME = "hydroarm_kernel"
KERNEL_DIR = "kernel"
_ABI = 1
# The state's length: the kernel's integrators are written for five states.
_N = 5
# Where the rates and the details at the end state start in a stepper's io array (HK_IO_DETAILS).
_IO_DETAILS = 10


class KernelUnavailable(RuntimeError):
    """The native kernel cannot be used here (the message says why); the Python model runs."""


# Import lines are left out of the digest: an FMU build points them at its vendor package
# (fmu_build/builder.py rewrite_imports), and they hold no arithmetic the kernel translates.
_IMPORT_LINE = re.compile(rb"^[ \t]*(?:from|import)[ \t].*$", re.MULTILINE)


def source_digest(model_source: bytes, solver_source: bytes) -> str:
    """The kernel's model digest (HK_MODEL_DIGEST): sha256 of arm_model.py's and ode_solvers.py's
    text without their import lines, 16 hex digits. The build writes it into the library and the
    loader compares it with the model it is handed, so a stale library is never run."""
    digest = hashlib.sha256(_IMPORT_LINE.sub(b"", model_source) + b"\0" + _IMPORT_LINE.sub(b"", solver_source))
    return digest.hexdigest()[:16]


_model_digests = {}  # arm_model.py's path -> source_digest of it and the ode_solvers.py beside it


def _model_digest(derivatives):
    """source_digest of the arm_model.py that made ``derivatives`` and the ode_solvers.py beside it."""
    model_path = derivatives.__globals__.get("__file__")
    if model_path not in _model_digests:
        try:
            with open(model_path, "rb") as model, open(os.path.join(os.path.dirname(model_path), "ode_solvers.py"), "rb") as solvers:
                _model_digests[model_path] = source_digest(model.read(), solvers.read())
        except (OSError, TypeError) as exc:
            raise KernelUnavailable(f"the model's source is not to be read to check the kernel against it: {exc}") from exc
    return _model_digests[model_path]


def target_name():
    """This machine's platform as the FMI 3.0 tuple the libraries are filed under, or None."""
    machine = platform.machine().lower()
    if sys.platform.startswith("linux") and machine in ("x86_64", "amd64"):
        return "x86_64-linux"
    if sys.platform.startswith("linux") and machine in ("aarch64", "arm64"):
        return "aarch64-linux"
    if sys.platform.startswith("win") and machine in ("amd64", "x86_64"):
        return "x86_64-windows"
    return None


def packed_library():
    """The library of this platform beside this module (where the FMU build packs it), or None."""
    target = target_name()
    if target is None:
        return None
    suffix = ".dll" if target.endswith("windows") else ".so"
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), KERNEL_DIR, target, KERNEL_NAME + suffix)


# Macro steps the steppers of this process were asked for, and those they handed back to Python
# (bench/kernel_redo_share.py reports the share).
STEP_COUNTS = {"steps": 0, "handed_back": 0}
_chosen = None  # the library use_library named (the repository's runs), else the packed one
_loaded = {}    # path -> Kernel or the KernelUnavailable met loading it


def use_library(path):
    """Load the kernel from ``path`` from now on in this process (None: the packed one again)."""
    global _chosen
    _chosen = None if path is None else str(path)


def load():
    """The Kernel of this process (loaded once), or raise KernelUnavailable."""
    path = _chosen or packed_library()
    if path is None:
        raise KernelUnavailable(f"no native kernel for this platform ({sys.platform}, {platform.machine()})")
    found = _loaded.get(path)
    if found is None:
        try:
            found = Kernel(path)
        except KernelUnavailable as why:
            found = why
        _loaded[path] = found
    if isinstance(found, KernelUnavailable):
        raise found
    return found


def _windows_math():
    """ucrtbase's cos, sin, tanh, sqrt and pow: the C runtime CPython itself calls on Windows
    (docs/performance.md, "Windows"), as addresses for hk_set_math."""
    ucrt = ctypes.CDLL("ucrtbase")
    return [ctypes.cast(getattr(ucrt, name), ctypes.c_void_p) for name in ("cos", "sin", "tanh", "sqrt", "pow")]


class Kernel:
    """One loaded library: its parameter and detail names, and steppers bound to a model."""

    def __init__(self, path):
        if not os.path.isfile(path):
            raise KernelUnavailable(f"native kernel {path} not found")
        try:
            lib = ctypes.CDLL(path)
            abi = lib.hk_abi()
        except (OSError, AttributeError) as exc:
            raise KernelUnavailable(f"native kernel {path} does not load: {exc}") from exc
        if abi != _ABI:
            raise KernelUnavailable(f"native kernel {path} has ABI {abi}, this module speaks {_ABI}")
        for name in ("hk_parameter_names", "hk_detail_names", "hk_model_digest", "hk_indicator_names"):
            getattr(lib, name).restype = ctypes.c_char_p
        lib.hk_set_math.argtypes = [ctypes.c_void_p] * 5
        if target_name() == "x86_64-windows":
            try:
                functions = _windows_math()
            except (OSError, AttributeError) as exc:
                raise KernelUnavailable(f"the UCRT's math functions (ucrtbase.dll) are not to be had: {exc}") from exc
            if lib.hk_set_math(*functions) != 1:
                raise KernelUnavailable(f"native kernel {path} does not take the UCRT's math functions")
        self.path = path
        self.digest = lib.hk_model_digest().decode()
        self.parameter_names = tuple(lib.hk_parameter_names().decode().split(","))
        self.detail_names = tuple(lib.hk_detail_names().decode().split(","))
        # (label, scale key) of each event indicator, as plant_fmu/arm_switches.py lists them
        self.indicator_names = tuple(tuple(item.split("|")) for item in lib.hk_indicator_names().decode().split(";"))
        self._lib = lib

    def function_address(self, name):
        """The address of the library's C function ``name`` (hk_rates, hk_indicators), for a C
        caller that calls it directly (the FMI layer's Model Exchange, slave_model_exchange.c)."""
        return ctypes.cast(getattr(self._lib, name), ctypes.c_void_p).value

    def indicators(self, P, state, i_valve, tau_ext):
        """(rates, raw event indicators: left - right of each comparison, NaN where not reached),
        or None where the kernel sets a status."""
        rates = (ctypes.c_double * _N)()
        z = (ctypes.c_double * len(self.indicator_names))()
        status = self._lib.hk_indicators(P, (ctypes.c_double * _N)(*state), ctypes.c_double(i_valve),
                                         ctypes.c_double(tau_ext), rates, z)
        return None if status else (tuple(rates), tuple(z))

    def parameters(self, derivatives):
        """The constants array of the right-hand side ``derivatives`` (an arm_model.make_derivatives
        function): each name the kernel lists, from its closure or its module's globals. A library
        built from another model than the one that made ``derivatives`` raises KernelUnavailable."""
        model_digest = _model_digest(derivatives)
        if model_digest != self.digest:
            raise KernelUnavailable(f"native kernel {self.path} is stale: built from the model with digest {self.digest}, "
                                    f"this one's is {model_digest}")
        values = []
        for name in self.parameter_names:
            if name.endswith(" is not None"):
                values.append(0.0 if _lookup(derivatives, name[:-len(" is not None")]) is None else 1.0)
            elif "." in name:
                owner, inner = name.split(".", 1)
                function = _lookup(derivatives, owner)
                values.append(0.0 if function is None else _lookup(function, inner))
            else:
                values.append(_lookup(derivatives, name))
        try:
            return (ctypes.c_double * len(values))(*values)
        except TypeError as exc:
            raise KernelUnavailable(f"a constant of the model is not a number: {exc}") from exc

    def rates(self, P, state, i_valve, tau_ext):
        """One right-hand side, or None where the kernel sets a status."""
        out = (ctypes.c_double * _N)()
        status = self._lib.hk_rates(P, (ctypes.c_double * _N)(*state), ctypes.c_double(i_valve), ctypes.c_double(tau_ext), out)
        return None if status else tuple(out)

    def details(self, P, state, i_valve, tau_ext):
        """(rates, details by name) at a state, or None where the kernel sets a status."""
        out = (ctypes.c_double * (_N + len(self.detail_names)))()
        status = self._lib.hk_details(P, (ctypes.c_double * _N)(*state), ctypes.c_double(i_valve), ctypes.c_double(tau_ext), out)
        return None if status else (tuple(out[:_N]), dict(zip(self.detail_names, out[_N:])))

    def _published_indices(self, names):
        missing = [name for name in names if name not in self.detail_names]
        if missing:
            raise KernelUnavailable(f"the kernel's details lack {', '.join(missing)}: built from another model")
        return [_IO_DETAILS + _N + self.detail_names.index(name) for name in names]

    def _limits(self, derivatives):
        """(P, p_vapor Pa, relief setting Pa) of the right-hand side ``derivatives``: the clamp's
        floor (arm_model.clamp_to_floor's p_vapor) and the relief's setting are its own (those of
        the pressure rate and the chamber inflows it calls)."""
        P = self.parameters(derivatives)
        return P, float(_lookup(_lookup(derivatives, "pressure_rate"), "p_vapor")), float(_lookup(_lookup(derivatives, "inflows"), "p_relief"))

    def dopri5(self, derivatives, rtol, floors, published=(), max_steps=100000):
        """step(state, h, h_try, i_valve, tau_ext) -> (state, h_next, accepted, rejected,
        cavitation s, relief s, published values) of one macro step of ode_solvers.dopri5 over
        the right-hand side ``derivatives`` (arm_model.make_derivatives), with the cavitation
        clamp at its p_vapor and the error floors ``floors``, or None: redo it in Python. The
        cavitation and relief seconds sum the accepted steps whose end state has a chamber at or
        below p_vapor, and at or above the relief setting. ``published`` names the details
        (arm_model.PUBLISHED_QUANTITIES) wanted at the end state."""
        P, p_floor, p_relief = self._limits(derivatives)
        cfg = (ctypes.c_double * 10)(rtol, *floors, p_floor, float(max_steps), 1.0 if published else 0.0, p_relief)
        io = (ctypes.c_double * (_IO_DETAILS + _N + len(self.detail_names)))()
        pick = operator.itemgetter(*self._published_indices(published)) if published else None
        call = self._lib.hk_dopri5
        # struct's pack_into/unpack_from: half the cost of ctypes' slice get/set (measured).
        pack, unpack = struct.Struct("9d").pack_into, struct.Struct(f"{len(io)}d").unpack_from

        counts = STEP_COUNTS

        def step(state, h, h_try, i_valve, tau_ext):
            pack(io, 0, *state, h, h_try, i_valve, tau_ext)
            counts["steps"] += 1
            if call(P, cfg, io):
                counts["handed_back"] += 1
                return None
            out = unpack(io)
            return out[:5], out[5], int(out[6]), int(out[7]), out[8], out[9], (pick(out) if pick else ())

        return step

    def rk4(self, derivatives, substeps, published=()):
        """step(state, h, i_valve, tau_ext) -> (state, cavitation s, relief s, published values)
        of one macro step of ode_solvers.rk4 with `substeps` steps and the clamp, over
        ``derivatives`` as dopri5's, or None: redo it in Python."""
        P, p_floor, p_relief = self._limits(derivatives)
        cfg = (ctypes.c_double * 4)(float(substeps), p_floor, 1.0 if published else 0.0, p_relief)
        io = (ctypes.c_double * (_IO_DETAILS + _N + len(self.detail_names)))()
        pick = operator.itemgetter(*self._published_indices(published)) if published else None
        call = self._lib.hk_rk4
        pack, unpack = struct.Struct("8d").pack_into, struct.Struct(f"{len(io)}d").unpack_from

        counts = STEP_COUNTS

        def step(state, h, i_valve, tau_ext):
            pack(io, 0, *state, h, i_valve, tau_ext)
            counts["steps"] += 1
            if call(P, cfg, io):
                counts["handed_back"] += 1
                return None
            out = unpack(io)
            return out[:5], out[8], out[9], (pick(out) if pick else ())

        return step


def _lookup(function, name):
    """The value ``name`` has for ``function``: its closure's cell, else its module's global."""
    code = function.__code__
    if name in code.co_freevars:
        return function.__closure__[code.co_freevars.index(name)].cell_contents
    if name in function.__globals__:
        return function.__globals__[name]
    raise KernelUnavailable(f"the kernel needs {name!r}, which {function.__qualname__} does not have: built from another model")
