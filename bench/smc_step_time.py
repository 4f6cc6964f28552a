"""The SMC's doStep (SampledController.advance then command, as controller_slave.step runs them)
timed for the law of this tree against the law of another commit, in one run (issue 26 section 4:
the named state must not make the law slower).

    python -m bench.smc_step_time RUN_FOLDER [--against REV] [--rounds N]

RUN_FOLDER is a `hydroarm simulate` folder of the SMC (its results.csv gives the inputs of every
sample, replayed open loop into both laws). The two are timed in alternating rounds; each prints
its best round's mean CPU time per sample (best of --rounds: the
fastest is the one least disturbed by the machine's other load) and the ratio of this tree's to REV's.
"""
import argparse
import csv
import importlib.util
import subprocess
import sys
import time
from pathlib import Path

from controller_fmu import sliding_mode_law
from controller_fmu.controller_interface import SampledController
from fmu_build.kernel_build import build_kernel
from plant_fmu import native_kernel

REPO = Path(__file__).resolve().parent.parent
INPUT_COLUMNS = ("theta_ref", "omega_ref", "alpha_ref", "jerk_ref", "theta", "omega", "p1", "p2")


def law_module_at(rev: str):
    """controller_fmu/sliding_mode_law.py as it is at rev, imported under its own name."""
    source = subprocess.run(["git", "show", f"{rev}:controller_fmu/sliding_mode_law.py"], cwd=REPO, check=True,
                            capture_output=True, text=True).stdout
    spec = importlib.util.spec_from_loader(f"sliding_mode_law_at_{rev}", loader=None)
    module = importlib.util.module_from_spec(spec)
    exec(compile(source, f"{rev}:controller_fmu/sliding_mode_law.py", "exec"), module.__dict__)
    return module


def samples_of(run_folder: Path) -> list:
    """(ref, theta, omega, p1, p2) of every sample: the controller's inputs as the run recorded them."""
    with (run_folder / "results.csv").open(newline="") as rows:
        reader = csv.reader(rows)
        names = next(reader)
        index = [next(k for k, name in enumerate(names) if name.split(".")[-1] == wanted) for wanted in INPUT_COLUMNS]
        out = []
        for row in reader:
            v = [float(row[k]) for k in index]
            out.append((tuple(v[:4]), *v[4:]))
    return out


def seconds_per_sample(module, samples) -> float:
    params = module.default_parameters()
    controller = SampledController(module.SlidingModeController(params, 0.005), 200.0, "measured")
    # CPU time of this process, not wall time: on a machine the other sessions load, the wall
    # clock counts the time the scheduler gave them.
    start = time.process_time()
    for ref, theta, omega, p1, p2 in samples:
        controller.advance(ref, theta, omega, p1, p2)
        controller.command(ref, theta, omega, p1, p2)
    return (time.process_time() - start) / len(samples)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_folder", type=Path)
    parser.add_argument("--against", default="main")
    parser.add_argument("--rounds", type=int, default=15)
    args = parser.parse_args(argv)
    native_kernel.use_library(build_kernel())  # the prediction in the C kernel, as in the FMU
    samples = samples_of(args.run_folder)
    laws = {"this tree": sliding_mode_law, args.against: law_module_at(args.against)}
    best = dict.fromkeys(laws, float("inf"))
    for round_ in range(args.rounds):
        # each round in the other order, so that neither always runs second (a warmer cache, or
        # the other helpers' load at the same phase)
        for name, module in sorted(laws.items(), reverse=round_ % 2 == 1):
            best[name] = min(best[name], seconds_per_sample(module, samples))
    for name, seconds in best.items():
        print(f"{name}: {seconds * 1e6:.2f} us per doStep (best of {args.rounds} rounds of {len(samples)} samples)")
    print(f"ratio this tree / {args.against}: {best['this tree'] / best[args.against]:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
