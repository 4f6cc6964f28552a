"""The cost of one fmi2GetDerivatives / fmi2GetEventIndicators call of HydraulicArmME.fmu, with the
derivatives from the C kernel called by our FMI layer (kernel = native) and from the Python model
(kernel = python, one crossing into the slave per call), measured in one run, with the cost of an
empty ctypes call (fmi2GetVersion) beside them: what a host's solver pays per right-hand side.

    .venv/bin/python bench/me_derivatives_cost.py [FMU] [--calls N]

The FMU is called through ctypes from this process (fmpy loads the library): the numbers include
ctypes' own cost of a call, which a C host (Simulink, OMSimulator, our C host) does not pay;
the line "empty ctypes call" is that cost. Prints microseconds per call and the ratios.
"""
import argparse
import ctypes
import sys
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model

REPO = Path(__file__).resolve().parent.parent


def instance(fmu, kernel):
    md = read_model_description(fmu)
    model = FMU2Model(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.modelExchange.modelIdentifier,
                      instanceName=f"bench-{kernel}")
    model.instantiate()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    model.setString([vr["kernel"]], [kernel])
    model.setReal([vr["i_valve"]], [2.0])
    model.exitInitializationMode()
    model.newDiscreteStates()
    model.enterContinuousTimeMode()
    return model, md.numberOfEventIndicators


def per_call(function, arguments, calls):
    """Microseconds per call, the best of five rounds of `calls` calls."""
    best = float("inf")
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(calls):
            function(*arguments)
        best = min(best, time.perf_counter() - start)
    return best / calls * 1e6


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("fmu", nargs="?", default=str(REPO / "fmus" / "HydraulicArmME.fmu"))
    parser.add_argument("--calls", type=int, default=20000)
    args = parser.parse_args(argv)
    native, nz = instance(args.fmu, "native")
    python, _ = instance(args.fmu, "python")
    dx = (ctypes.c_double * 7)()
    z = (ctypes.c_double * nz)()
    # The library's functions as bare ctypes calls (fmpy's wrappers add a Python frame and a
    # status check to each, several microseconds).
    version = native.dll.fmi2GetVersion
    array_call = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_double), ctypes.c_size_t]
    derivatives, indicators = native.dll.fmi2GetDerivatives, native.dll.fmi2GetEventIndicators
    derivatives.argtypes = indicators.argtypes = array_call
    derivatives.restype = indicators.restype = ctypes.c_int
    rows = {
        "empty ctypes call (fmi2GetVersion)": per_call(version, (), args.calls),
        "fmi2GetDerivatives, kernel = native": per_call(derivatives, (native.component, dx, 7), args.calls),
        "fmi2GetDerivatives, kernel = python": per_call(derivatives, (python.component, dx, 7), args.calls),
        "fmi2GetEventIndicators (the kernel)": per_call(indicators, (native.component, z, nz), args.calls),
    }
    for name, us in rows.items():
        print(f"{name:40s} {us:8.3f} us/call")
    empty = rows["empty ctypes call (fmi2GetVersion)"]
    nat, py = rows["fmi2GetDerivatives, kernel = native"], rows["fmi2GetDerivatives, kernel = python"]
    print(f"python / native per call: {py / nat:.2f}; less the empty call: {(py - empty) / (nat - empty):.2f}")
    for model in (native, python):
        model.terminate()
        model.freeInstance()
    return 0


if __name__ == "__main__":
    sys.exit(main())
