"""The cost of the rk4 option's stable-step check per communication step (ArmIntegrator._check_rk4_step),
against the same check in another revision of plant_fmu/arm_model.py (default 82dd44a: the modes'
bounds as a dict and min over them by name), on the start states of the paper's sine at rk4 x2.

    python -m bench.rk4_check_cost [--against REV] [--repeat N]

Both run in this process over the same states, interleaved; CPU time; the median of the ratios.
"""
import argparse
import statistics
import subprocess
import time
import types

from bench.monolithic import simulate_monolithic
from bench.provenance import REPO, load_average, source_commit
from plant_fmu import arm_model
from plant_fmu.arm_integration import ArmIntegrator

SUBSTEPS = 2  # the benchmark's overhead setting (bench.benchmark.OVERHEAD_PLANT)
STEP = 0.005  # s


def start_states(stop_time: float = 10.0) -> list:
    """The state at the start of every communication step of the sine at rk4 x SUBSTEPS."""
    states = []
    advance = ArmIntegrator.advance

    def recording(self, h, i_valve, tau_ext):
        states.append(self.state)
        return advance(self, h, i_valve, tau_ext)

    ArmIntegrator.advance = recording
    try:
        simulate_monolithic(stop_time, STEP, solver="rk4", rk4_substeps=SUBSTEPS)
    finally:
        ArmIntegrator.advance = advance
    return states


def model_at(revision: str):
    """plant_fmu/arm_model.py as it is in ``revision``, as a module."""
    source = subprocess.run(["git", "show", f"{revision}:plant_fmu/arm_model.py"], cwd=REPO, capture_output=True,
                            text=True, check=True).stdout
    module = types.ModuleType(f"arm_model_{revision}")
    exec(compile(source, f"{revision}:plant_fmu/arm_model.py", "exec"), module.__dict__)
    return module


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", default="82dd44a", help="the revision of arm_model.py to compare with")
    parser.add_argument("--repeat", type=int, default=15)
    args = parser.parse_args(argv)
    params = arm_model.default_parameters()
    states = start_states()
    substep = STEP / SUBSTEPS
    by_name = model_at(args.against).make_rk4_step_bounds(params)
    arm = ArmIntegrator(params, solver="rk4", rk4_substeps=SUBSTEPS)

    def old():
        for state in states:  # that revision's ArmIntegrator._check_rk4_step
            bounds = by_name(state)
            mode = min(bounds, key=bounds.get)
            if substep > bounds[mode]:
                raise AssertionError("the sine at rk4 x2 is inside the bound")

    def new():
        for state in states:
            arm.state = state
            arm._check_rk4_step(substep)
            if arm.rk4_step_exceeded is not None:
                raise AssertionError("the sine at rk4 x2 is inside the bound")

    times = {"old": [], "new": []}
    for _ in range(args.repeat):
        for name, fn in (("old", old), ("new", new)):
            start = time.process_time()
            fn()
            times[name].append((time.process_time() - start) / len(states))
    ratio = statistics.median(a / b for a, b in zip(times["old"], times["new"]))
    print(f"commit {source_commit()} against {args.against}, load average {load_average():.1f}; {len(states)} start states "
          f"of the 10 s sine at rk4 x{SUBSTEPS}, median of {args.repeat}: {args.against}'s check "
          f"{statistics.median(times['old']) * 1e6:.2f} us, this tree's {statistics.median(times['new']) * 1e6:.2f} us, "
          f"ratio {ratio:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
