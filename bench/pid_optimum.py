"""The PID's rule against the best gains an optimiser finds (issue 26 section 1, docs/controller.md 7.4).

    python -m bench.pid_optimum optimum [--evaluations N] [--no-speed-up-limit]   # Nelder-Mead per nominal scenario (sine, step)
    python -m bench.pid_optimum envelope [--points N]       # the PID at its defaults on the real-oil hypercube

optimum: scipy.optimize Nelder-Mead over (Kp, Ki, Kpf, tau_hp) in logarithms (the rule's feed-forward,
braking curve and rate limit kept), on the monolithic loop, for each of the nominal sine and step
(scenarios/sine.toml, step.toml: plant beta_e 15e9) on its own, minimising the IAE with the
constraints no cavitation and no relief as a penalty (a run that breaks one counts 100 deg.s more).
It starts from the rule told the scenario's oil (controller beta_e 15e9, the estimate off) and
prints, beside the optimum, the rule at its defaults (scheduled on its bulk-modulus estimate from
1e9, the soft end) and the rule told the oil (fixed at 15e9). The search's gains are fixed too
(beta_adaptation 0): the optimum is the best fixed PID for the one plant of the scenario.
--no-speed-up-limit: the search's runs (not the rule's) without the rate limit on speeding up
(accel_up = accel_down = 1e6 rad/s2), so the optimum may also drop that part of the rule.

envelope: bench.real_oil_envelope.latin_hypercube (seed 20261218), the PID at its defaults on both
scenarios: stable (max |e| over the last second <= 1.2 x the max over [2, 3] s; for the sine,
whose error is periodic, also at the same phase, the last second against the second one period
(4 s) before it, and over whole periods, the last 4 s against [2, 6] s), cavitation and relief
time (orchestrator.core.metrics), IAE. Nothing of the rule was chosen on these points.
"""
import argparse
import math
import sys
from multiprocessing import Pool

import numpy as np
from scipy.optimize import minimize

from bench.real_oil_envelope import SEED, describe, latin_hypercube
from bench.tune_controllers import DEG, run
from controller_fmu import pid_law
from orchestrator.core.metrics import compute_metrics
from plant_fmu import arm_model

NOMINAL_PLANT = {"beta_e": 15e9}  # scenarios/sine.toml and step.toml
OPTIMISED = ("Kp", "Ki", "Kpf", "tau_hp")
PENALTY = 100.0  # deg.s added to the IAE of a run that cavitates or relieves
STABILITY_RATIO = 1.2
SINE_PERIOD = 4.0  # s, scenarios/sine.toml's 0.25 Hz


def evaluate(shape, plant=None, controller=None):
    """Metrics of one monolithic run (orchestrator.core.metrics.compute_metrics, the plant's own
    limits), plus 'late' (max |e| over the last second, deg) and 'early' (over [2, 3] s)."""
    r = run(shape, law="pid", plant=plant, controller=controller)
    limits = dict(arm_model.default_parameters(), **(plant or {}))
    # The relief setting: p_relief, or on a plant whose setting follows Ps (relief_ratio), its setting.
    p_relief = limits["p_relief"] if "p_relief" in limits else arm_model.relief_setting(limits)
    m = compute_metrics(r, theta="theta", theta_ref="theta_ref", current="i_valve", pressures=("p1", "p2"),
                        p_vapor_pa=limits["p_vapor"], p_relief_pa=p_relief)
    t, e = r["time"], np.abs(r["theta"] - r["theta_ref"]) / DEG
    m["late"] = float(e[t >= t[-1] - 1.0 - 1e-9].max())
    m["early"] = float(e[(t >= 2.0) & (t <= 3.0)].max())
    # The sine's error is periodic (4 s): the two windows above see different phases of it. The
    # same test over whole periods: the last period against the one from 2 s.
    period = SINE_PERIOD if shape == "sine" else 1.0
    m["late_period"] = float(e[t >= t[-1] - period - 1e-9].max())
    m["early_period"] = float(e[(t >= 2.0) & (t <= 2.0 + period)].max())
    # The same phase: the last second against the second one period before it (the step: the
    # second before it, the check's own windows moved together).
    m["same_phase_early"] = float(e[(t >= t[-1] - 1.0 - period - 1e-9) & (t <= t[-1] - period + 1e-9)].max())
    return m


def kept_limits(m):
    return m["cavitation_time_s"] <= 0.0 and m["relief_time_s"] <= 0.0


NO_SPEED_UP_LIMIT = {"accel_up": 1e6, "accel_down": 1e6}


# The rule told the scenario's oil, and the search's gains: fixed (no bulk-modulus estimate).
TOLD = {"beta_e": NOMINAL_PLANT["beta_e"], "beta_adaptation": 0.0}


def _objective(x, shape, extra):
    gains = dict(zip(OPTIMISED, np.exp(x)))
    m = evaluate(shape, NOMINAL_PLANT, dict(gains, **TOLD, **extra))
    return m["iae_deg_s"] + (0.0 if kept_limits(m) else PENALTY)


def optimise(shape, evaluations, extra=None):
    start = pid_law.pid_gains({"M": 22.0, "beta_e": NOMINAL_PLANT["beta_e"], "beta_e_max": 30e9}, 0.005)
    # The rule has no integral (Ki 0, docs/controller.md 7.4); the search starts it at a corner of
    # 1 rad/s (Ki = Kp 1/s), from where the log scale can take it as low as it pays.
    start["Ki"] = start["Kp"] * 1.0
    x0 = np.log([start[name] for name in OPTIMISED])
    extra = extra or {}
    result = minimize(_objective, x0, args=(shape, extra), method="Nelder-Mead",
                      options={"maxfev": evaluations, "xatol": 0.02, "fatol": 1e-3, "initial_simplex": _simplex(x0)})
    gains = dict(zip(OPTIMISED, np.exp(result.x)))
    return shape, gains, evaluate(shape, NOMINAL_PLANT, dict(gains, **TOLD, **extra)), result.nfev


def _simplex(x0):
    """A starting simplex a factor 2 wide in each gain (log scale)."""
    return np.vstack([x0] + [x0 + math.log(2.0) * np.eye(len(x0))[k] for k in range(len(x0))])


def _row(label, gains, m):
    return "| %s | %.1f | %.1f | %.3g | %.3f | %.3f | %.4f | %.2f | %.1f | %s |" % (
        label, gains["Kp"], gains["Ki"], gains["Kpf"], gains["tau_hp"], m["iae_deg_s"], m["max_abs_error_after_settle_deg"],
        m["ise_deg2_s"], m["min_pressure_pa"] / 1e5, "ok" if kept_limits(m) else "broken")


def optimum_report(evaluations, no_speed_up_limit=False):
    extra = NO_SPEED_UP_LIMIT if no_speed_up_limit else {}
    with Pool(2) as pool:
        optima = pool.starmap(optimise, [(shape, evaluations, extra) for shape in ("sine", "step")])
    if no_speed_up_limit:
        print("The search without the rate limit on speeding up (accel_up = accel_down = 1e6 rad/s2); the rule's rows with it")
    defaults = pid_law.PIDController({}, 0.005).params
    told = pid_law.PIDController(TOLD, 0.005).params
    print("Nominal plant (beta_e 15e9), monolithic loop; IAE deg.s, max error after 0.5 s deg, ISE deg2.s, lowest chamber pressure bar")
    print("| scenario, gains | Kp (mA/rad) | Ki (mA/(rad s)) | Kpf (mA/Pa) | tau_hp (s) | IAE | max err after 0.5 s | ISE | min p | cavitation, relief |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for shape, gains, m, nfev in optima:
        rule_default = evaluate(shape, NOMINAL_PLANT, {})
        rule_told = evaluate(shape, NOMINAL_PLANT, TOLD)
        print(_row(f"{shape}, rule at its defaults (scheduled on its estimate from 1e9; gains at t = 0)", defaults, rule_default))
        print(_row(f"{shape}, rule told the oil (fixed at beta_e 15e9)", told, rule_told))
        print(_row(f"{shape}, Nelder-Mead optimum ({nfev} runs)", gains, m))
        print("| %s: rule told the oil / optimum IAE = %.3f; rule at its defaults / optimum = %.3f | | | | | | | | | |" % (
            shape, rule_told["iae_deg_s"] / m["iae_deg_s"], rule_default["iae_deg_s"] / m["iae_deg_s"]))


def _envelope_job(args):
    plant, shape = args
    return plant, shape, evaluate(shape, plant)


def envelope_report(n, seed):
    with Pool(2) as pool:
        rows = pool.map(_envelope_job, [(p, s) for p in latin_hypercube(n, seed) for s in ("sine", "step")], chunksize=2)
    print(f"PID at its defaults, Latin hypercube of {n} points (seed {seed}), both scenarios, monolithic loop")
    print("| scenario | stable: last 1 s <= 1.2 x [2, 3] s | the same phase: last 1 s <= 1.2 x the 1 s a period before | over whole periods | no cavitation | no relief | worst ratio (1 s / same phase / periods) | max err after 0.5 s: median, best, worst (deg) | median IAE (deg s) | lowest pressure (bar) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for shape in ("sine", "step"):
        ms = [m for _, s, m in rows if s == shape]
        ratios = [m["late"] / m["early"] if m["early"] > 0 else math.inf for m in ms]
        period_ratios = [m["late_period"] / m["early_period"] if m["early_period"] > 0 else math.inf for m in ms]
        phase_ratios = [m["late"] / m["same_phase_early"] if m["same_phase_early"] > 0 else math.inf for m in ms]
        errors = [m["max_abs_error_after_settle_deg"] for m in ms]
        print("| %s | %d / %d | %d / %d | %d / %d | %d / %d | %d / %d | %.3f / %.3f / %.3f | %.4f, %.4f, %.4f | %.3f | %.1f |" % (
            shape, sum(r <= STABILITY_RATIO for r in ratios), len(ms), sum(r <= STABILITY_RATIO for r in phase_ratios), len(ms),
            sum(r <= STABILITY_RATIO for r in period_ratios), len(ms),
            sum(m["cavitation_time_s"] <= 0 for m in ms), len(ms), sum(m["relief_time_s"] <= 0 for m in ms), len(ms),
            max(ratios), max(phase_ratios), max(period_ratios), float(np.median(errors)), min(errors), max(errors),
            float(np.median([m["iae_deg_s"] for m in ms])), min(m["min_pressure_pa"] for m in ms) / 1e5))
    print("\nLargest late/early ratios:")
    for plant, shape, m in sorted(rows, key=lambda row: -row[2]["late"] / max(row[2]["early"], 1e-12))[:5]:
        print("| %s | %s | late %.4f deg | early %.4f deg | min p %.1f bar |" % (shape, describe(plant), m["late"], m["early"], m["min_pressure_pa"] / 1e5))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("what", choices=("optimum", "envelope"))
    parser.add_argument("--evaluations", type=int, default=80)
    parser.add_argument("--no-speed-up-limit", action="store_true")
    parser.add_argument("--points", type=int, default=100)
    parser.add_argument("--seed", type=int, default=SEED)
    args = parser.parse_args(argv)
    if args.what == "optimum":
        optimum_report(args.evaluations, args.no_speed_up_limit)
    else:
        envelope_report(args.points, args.seed)


if __name__ == "__main__":
    sys.exit(main())
