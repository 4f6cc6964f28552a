"""Tuning and comparison of the SMC and PID laws on the monolithic loop (docs/controller.md).

Regenerates the numbers of docs/controller.md:  python -m bench.tune_controllers table
Other sub-commands: smc-explore, pid-search [beta], robustness, reference-tv.
"""
import math
import sys
import time

import numpy as np

from orchestrator.monolithic import simulate_monolithic

DEG = math.pi / 180.0
TOL = 0.02 * DEG  # the paper's error band
SCENARIOS = {"sine": (10.0, {"shape": "sine"}), "step": (5.0, {"shape": "step"})}


def metrics(r, t_skip=0.5):
    """Metrics of one run: errors in degrees, currents in mA."""
    t = r["time"]
    e = r["theta"] - r["theta_ref"]
    after = t > t_skip
    Tc = t[1] - t[0]
    outside = np.nonzero(np.abs(e) > TOL)[0]
    if len(outside) == 0:
        settle = 0.0
    elif outside[-1] == len(t) - 1:
        settle = math.inf
    else:
        settle = t[outside[-1] + 1]
    i = r["i_valve"]
    return {
        "max_err_after": float(np.max(np.abs(e[after])) / DEG),
        "max_err_2s": float(np.max(np.abs(e[t > 2.0])) / DEG) if t[-1] > 2.0 else math.nan,
        "iae": float(np.sum(np.abs(e)) * Tc / DEG),  # deg.s
        "settle": float(settle),
        "tv_per_s": float(np.sum(np.abs(np.diff(i))) / (t[-1] - t[0])),
        "max_i": float(np.max(np.abs(i))),
        "finite": bool(np.all(np.isfinite(e))),
    }


def run(shape, law="smc", controller=None, plant=None, Tc=0.005, stop=None, **kw):
    stop_default, traj = SCENARIOS[shape]
    return simulate_monolithic(stop or stop_default, Tc, law=law, plant=plant, controller=controller,
                               trajectory=traj, **kw)


if __name__ == "__main__":
    t0 = time.time()
    r = run("sine", stop=2.0)
    print(metrics(r), time.time() - t0)
