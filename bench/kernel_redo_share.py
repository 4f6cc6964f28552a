"""The share of macro steps the native kernel hands back to Python (issue 25), over points of
the real-oil hypercube (bench/real_oil_envelope.py) on both paper scenarios, on the monolithic
loop (the FMUs' plant integrator and SMC prediction). It is to be 0 outside genuine errors:
the kernel covers every branch of the model itself.

    python -m bench.kernel_redo_share [--points N] [--seed S] [--stop-time T]
"""
import argparse

from bench.real_oil_envelope import SEED, latin_hypercube
from fmu_build.kernel_build import build_kernel
from bench.tune_controllers import run
from plant_fmu import native_kernel


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=4)
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--stop-time", type=float, default=10.0)
    args = parser.parse_args(argv)
    native_kernel.use_library(build_kernel())
    native_kernel.load()
    total = {"steps": 0, "handed_back": 0}
    for k, plant in enumerate(latin_hypercube(args.points, args.seed)):
        for shape in ("sine", "step"):
            native_kernel.STEP_COUNTS.update(steps=0, handed_back=0)
            run(shape, plant=plant, stop=args.stop_time)
            counts = dict(native_kernel.STEP_COUNTS)
            for key in total:
                total[key] += counts[key]
            print(f"point {k} {shape}: {counts['handed_back']} of {counts['steps']} kernel steps handed back "
                  f"({', '.join(f'{n} {v:.4g}' for n, v in plant.items())})")
    print(f"all: {total['handed_back']} of {total['steps']} ({total['handed_back'] / max(1, total['steps']):.2%})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
