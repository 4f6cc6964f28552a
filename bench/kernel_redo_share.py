"""The share of macro steps the native kernel hands back to Python (issue 25), over the whole
real-oil hypercube of bench/real_oil_envelope.py (its draw: 100 points, seed 20261218, and its 16
corners) on both paper scenarios, on the monolithic loop (the FMUs' plant integrator and SMC
prediction). It is to be 0 outside genuine errors: the kernel covers every branch of the model
itself.

    python -m bench.kernel_redo_share [--points N] [--seed S] [--no-corners] [--stop-time T]
"""
import argparse

from bench.real_oil_envelope import CORNERS, SEED, describe, latin_hypercube
from bench.tune_controllers import run
from fmu_build.kernel_build import build_kernel
from plant_fmu import native_kernel

DRAW_POINTS = 100  # bench.real_oil_envelope's draw (its --points default)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=DRAW_POINTS)
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--no-corners", action="store_true", help="the draw only, not the envelope's 16 corners")
    parser.add_argument("--stop-time", type=float, default=10.0, help="s, each run (both scenarios)")
    args = parser.parse_args(argv)
    native_kernel.use_library(build_kernel())
    native_kernel.load()
    sets = [(f"draw of {args.points}, seed {args.seed}", latin_hypercube(args.points, args.seed))]
    if not args.no_corners:
        sets.append((f"{len(CORNERS)} corners", list(CORNERS)))
    total = {"steps": 0, "handed_back": 0}
    for label, plants in sets:
        part = {"steps": 0, "handed_back": 0}
        for k, plant in enumerate(plants):
            for shape in ("sine", "step"):
                native_kernel.STEP_COUNTS.update(steps=0, handed_back=0)
                run(shape, plant=plant, stop=args.stop_time)
                counts = dict(native_kernel.STEP_COUNTS)
                for key in total:
                    part[key] += counts[key]
                    total[key] += counts[key]
                print(f"{label}, point {k} {shape}: {counts['handed_back']} of {counts['steps']} kernel steps handed back "
                      f"({describe(plant)})")
        print(f"{label}: {part['handed_back']} of {part['steps']}")
    print(f"all: {total['handed_back']} of {total['steps']} ({total['handed_back'] / max(1, total['steps']):.2%})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
