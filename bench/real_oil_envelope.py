"""The real-oil envelope of issue 18 (docs/controller.md section 9): the SMC and the PID at their
shipped defaults on plants drawn from a seeded Latin hypercube, on the monolithic loop (the FMUs'
equations, integrator and timing; tests/test_real_oil_envelope.py runs a subset through the FMUs
in Gauss-Seidel and Jacobi).

    python -m bench.real_oil_envelope [--points N] [--seed S]   # the draw (default 100, seed 20261218)
    python -m bench.real_oil_envelope matched                   # controller model = plant, no gain given
    python -m bench.real_oil_envelope disturbance               # 200 N.m at 5 s, the envelope's corners

The draw: plant beta_e log-uniform in [1e9, 30e9] Pa, M uniform in [11, 33] kg, b1 in [0, 6] N.m,
air_fraction in [0, 0.01]; each point runs both paper scenarios.

One choice was made on the default seed: in the first round, with the first form of the gain
rule's stiff term (w1 = 0.6 omega_h max(1, omega_h Tc)), point 17 of its 100-point draw (counted
from 0: beta_e 1.02e10 Pa, M 12.9 kg, b1 2.12 N.m, air 0.10 %) lost the band (0.053 deg, 1 bar),
and that decided the quarter-swing form shipped (commit cf3a857, docs/controller.md sections 7.1
and 9); the whole draw was run again on the shipped form. Nothing was chosen on the seeds of
tests/test_real_oil_envelope.py (1812 and 20261222).
"""
import argparse
import math
import sys
from multiprocessing import Pool

import numpy as np

from bench.tune_controllers import DEG, run

SEED = 20261218
ENVELOPE = (("beta_e", 1e9, 30e9, "log"), ("M", 11.0, 33.0, "linear"), ("b1", 0.0, 6.0, "linear"),
            ("air_fraction", 0.0, 0.01, "linear"))
BOUND_DEG = 0.02
CORNERS = tuple({"beta_e": beta, "M": M, "b1": b1, "air_fraction": air}
                for beta in (1e9, 30e9) for M in (11.0, 33.0) for b1 in (0.0, 6.0) for air in (0.0, 0.01))
MATCHED_BETAS = (1e9, 1.5e9, 3e9, 15e9, 30e9)


def latin_hypercube(n: int, seed: int) -> list:
    """n plant overrides from ENVELOPE: each parameter's range cut in n equal strata (log strata
    for a log-uniform one), one point per stratum, strata paired at random (seeded)."""
    rng = np.random.default_rng(seed)
    columns = {}
    for name, low, high, scale in ENVELOPE:
        u = (rng.permutation(n) + rng.uniform(size=n)) / n
        columns[name] = np.exp(np.log(low) + u * (np.log(high) - np.log(low))) if scale == "log" else low + u * (high - low)
    return [{name: float(columns[name][k]) for name, *_ in ENVELOPE} for k in range(n)]


def point_result(plant: dict, shape: str, controller=None) -> dict:
    """SMC and PID on one plant and scenario: max error after 0.5 s (deg), lowest chamber
    pressure (Pa) and whether it reached the vapour floor, the SMC's final bulk-modulus estimate."""
    smc = run(shape, plant=plant, controller=controller)
    pid = run(shape, law="pid", plant=plant)
    floor = -1e5
    out = {}
    for label, r in (("smc", smc), ("pid", pid)):
        late = r["time"] > 0.5
        out[label] = float(np.max(np.abs(r["theta"] - r["theta_ref"])[late]) / DEG)
        out[label + "_min_p"] = float(min(r["p1"].min(), r["p2"].min()))
        out[label + "_floor"] = bool(out[label + "_min_p"] <= floor + 1.0)
    out["beta_est"] = float(smc["beta_e_est"][-1])
    return out


def _job(args):
    plant, shape, controller = args
    return plant, shape, point_result(plant, shape, controller)


def run_points(plants, shapes=("sine", "step"), controller=None, processes=2):
    with Pool(processes) as pool:
        return pool.map(_job, [(p, s, controller) for p in plants for s in shapes], chunksize=2)


def describe(plant):
    return "beta_e %.3g, M %.1f, b1 %.2f, air %.2f %%" % (plant["beta_e"], plant["M"], plant["b1"], 100 * plant.get("air_fraction", 0.0))


def envelope_report(n, seed):
    rows = run_points(latin_hypercube(n, seed))
    print(f"Latin hypercube, {n} points, seed {seed}, both scenarios; SMC and PID at their defaults")
    print("| scenario | SMC within 0.02 deg | SMC better than PID | smallest PID / SMC | SMC at the vapour floor | SMC worst (deg) | SMC median | PID median, best | SMC lowest pressure (bar) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for shape in ("sine", "step"):
        rs = [r for _, s, r in rows if s == shape]
        smc = np.array([r["smc"] for r in rs])
        pid = np.array([r["pid"] for r in rs])
        print("| %s | %d / %d | %d / %d | %.2f | %d | %.4f | %.4f | %.4f, %.4f | %.1f |" % (
            shape, np.sum(smc <= BOUND_DEG), len(rs), np.sum(smc < pid), len(rs), np.min(pid / smc), sum(r["smc_floor"] for r in rs),
            smc.max(), np.median(smc), np.median(pid), pid.min(), min(r["smc_min_p"] for r in rs) / 1e5))
    print("\nWorst five points (SMC max error after 0.5 s):")
    print("| scenario | plant | SMC (deg) | PID (deg) | SMC lowest pressure (bar) | beta_e estimate at the end |")
    print("|---|---|---|---|---|---|")
    for plant, shape, r in sorted(rows, key=lambda row: -row[2]["smc"])[:5]:
        print("| %s | %s | %.4f | %.4f | %.1f | %.3g |" % (shape, describe(plant), r["smc"], r["pid"], r["smc_min_p"] / 1e5, r["beta_est"]))
    print("\nLowest five chamber pressures of the SMC:")
    for plant, shape, r in sorted(rows, key=lambda row: row[2]["smc_min_p"])[:5]:
        print("| %s | %s | %.1f bar | %.4f deg |" % (shape, describe(plant), r["smc_min_p"] / 1e5, r["smc"]))
    return rows


def matched_report():
    """The controller told the plant's beta_e (no gain given), nominal plant otherwise."""
    print("| plant = controller beta_e | SMC sine (deg) | SMC step (deg) |")
    print("|---|---|---|")
    rows = {}
    for plant, shape, r in run_points([{"beta_e": b} for b in MATCHED_BETAS], controller=None):
        rows[plant["beta_e"], shape] = r["smc"]
    for b in MATCHED_BETAS:
        print("| %.3g | %.4f | %.4f |" % (b, rows[b, "sine"], rows[b, "step"]))


def _disturbance_job(plant):
    r = run("sine", plant=plant, tau_ext=lambda t: 200.0 if t >= 5.0 else 0.0)
    e = np.abs(r["theta"] - r["theta_ref"]) / DEG
    return plant, float(np.max(e[r["time"] >= 5.5])), float(np.max(e[r["time"] >= 5.0]))


def disturbance_report():
    with Pool(2) as pool:
        rows = pool.map(_disturbance_job, CORNERS)
    print("| corner | max error from 5.5 s (deg) | peak after the step (deg) |")
    print("|---|---|---|")
    for plant, after, peak in rows:
        print("| %s | %.4f | %.4f |" % (describe(plant), after, peak))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("what", nargs="?", default="envelope", choices=("envelope", "matched", "disturbance"))
    parser.add_argument("--points", type=int, default=100)
    parser.add_argument("--seed", type=int, default=SEED)
    args = parser.parse_args(argv)
    if args.what == "matched":
        matched_report()
    elif args.what == "disturbance":
        disturbance_report()
    else:
        envelope_report(args.points, args.seed)


if __name__ == "__main__":
    sys.exit(main())
