"""A faster torque observer (tau_obs) against the shipped one, on what the SMC's defaults were chosen on.

The campaign study's regression (bench/disturbance_slope_bisect.py) came with issue 18's gain rule;
a faster lumped-torque estimate is the candidate fix. This compares SMC variants (--set NAME=VALUE,
repeatable; the first variant is always the shipped defaults) on the monolithic loop over the
real-oil envelope of docs/controller.md section 9 (bench.real_oil_envelope: the 16 corners and
the seeded Latin hypercube, both paper scenarios, max |e| after 0.5 s) and the corners under its
200 N.m torque step at 5 s (max |e| from 5 s), and prints one table row per variant.

    python -m bench.observer_bandwidth_check --set tau_obs=0.015 [--points 100]
"""
import argparse

import numpy as np

from bench.real_oil_envelope import BOUND_DEG, CORNERS, SEED, latin_hypercube
from bench.tune_controllers import DEG, run


def max_error_deg(result, t_from: float) -> float:
    keep = result["time"] > t_from
    return float(np.max(np.abs(result["theta"] - result["theta_ref"])[keep]) / DEG)


def variant_row(label: str, controller: dict, plants: list, pid: dict) -> str:
    errors = {shape: [max_error_deg(run(shape, plant=p, controller=controller), 0.5) for p in plants]
              for shape in ("sine", "step")}
    step_peaks = [max_error_deg(run("sine", plant=p, controller=controller,
                                    tau_ext=lambda t: 200.0 if t >= 5.0 else 0.0), 5.0) for p in CORNERS]
    cells = []
    for shape in ("sine", "step"):
        smc = np.array(errors[shape])
        cells.append("%d/%d, worst %.4f, median %.4f, better than PID %d" % (
            np.sum(smc <= BOUND_DEG), len(smc), smc.max(), np.median(smc), np.sum(smc < pid[shape])))
    cells.append("worst %.4f, median %.4f" % (max(step_peaks), float(np.median(step_peaks))))
    return "| %s | %s |" % (label, " | ".join(cells))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    parser.add_argument("--points", type=int, default=100)
    args = parser.parse_args(argv)
    plants = list(CORNERS) + latin_hypercube(args.points, SEED)
    pid = {shape: np.array([max_error_deg(run(shape, law="pid", plant=p), 0.5) for p in plants])
           for shape in ("sine", "step")}
    print(f"{len(CORNERS)} corners + {args.points} points of seed {SEED}; max |e| after 0.5 s (deg); "
          "torque step: 200 N.m at 5 s on the sine, the corners, max |e| from 5 s")
    print("| SMC | sine: within 0.02 deg | step: within 0.02 deg | torque step at the corners |")
    print("|---|---|---|---|")
    print(variant_row("defaults", {}, plants, pid), flush=True)
    for item in args.set:
        name, value = item.split("=", 1)
        print(variant_row(item, {name: float(value)}, plants, pid), flush=True)


if __name__ == "__main__":
    main()
