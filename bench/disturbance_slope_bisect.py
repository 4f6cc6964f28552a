"""The SMC's error under a torque step, per commit: the measurement behind a git bisect.

The campaign study's SMC error grew with the torque step's magnitude (docs/campaigns.md,
"Study"); this script measures, on the tree it is imported from, the nominal plant of
scenarios/sine_disturbance.toml in the monolithic loop (no FMUs, the same equations, integrator
and timing) with the step at 5 s of each magnitude given, and prints one line:

    <label> <max|e| over 5-10 s (deg) at each magnitude> <over 0.5-10 s> <slope deg per 100 N.m>

The slope is the least-squares line of the 5-10 s maxima against the magnitude (N.m).
Run it against another commit's tree by putting that tree first on the path, e.g.

    git archive C | tar -x -C /tmp/tree_C
    PYTHONPATH=/tmp/tree_C python /path/to/disturbance_slope_bisect.py --label C

It finds the loop where the commit keeps it (bench/monolithic.py, before 4cbe246
orchestrator/core/monolithic.py). Every first-parent commit of main, one line each:

    for c in $(git log --first-parent --reverse --format=%h 28993c1^..88c121d); do
      mkdir -p /tmp/hb/$c && git archive $c | tar -x -C /tmp/hb/$c
      PYTHONPATH=/tmp/hb/$c python bench/disturbance_slope_bisect.py --label $c; done

With --scenarios it prints instead the paper scenarios'
max |e| after 0.5 s (sine 10 s, step 5 s) of the SMC.
"""
import argparse
import importlib
import math

DEG = math.pi / 180.0
STEP_TIME = 5.0  # s, the scenario's disturbance start
SETTLE_TIME = 0.5  # s


def monolithic():
    for name in ("bench.monolithic", "orchestrator.core.monolithic"):
        try:
            return importlib.import_module(name)
        except ModuleNotFoundError:
            continue
    raise SystemExit("no monolithic loop on this tree")


def max_error_deg(result, t_from: float) -> float:
    keep = result["time"] > t_from
    return float(abs(result["theta_ref"][keep] - result["theta"][keep]).max()) / DEG


def disturbance_run(loop, magnitude: float, controller: dict):
    def tau_ext(t):
        return magnitude if t >= STEP_TIME else 0.0
    return loop.simulate_monolithic(stop_time=10.0, law="smc", tau_ext=tau_ext, controller=controller)


def slope_per_100(magnitudes, values) -> float:
    n = len(magnitudes)
    mx = sum(magnitudes) / n
    my = sum(values) / n
    sxx = sum((x - mx) ** 2 for x in magnitudes)
    return 100.0 * sum((x - mx) * (y - my) for x, y in zip(magnitudes, values)) / sxx


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--label", default="tree")
    parser.add_argument("--magnitudes", default="100,300,500", help="torque steps, N.m")
    parser.add_argument("--scenarios", action="store_true", help="the paper scenarios instead")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="an SMC parameter (a number), e.g. torque_bandwidth=40")
    args = parser.parse_args()
    controller = {}
    for item in args.set:
        name, value = item.split("=", 1)
        controller[name] = float(value)
    loop = monolithic()
    if args.scenarios:
        sine = loop.simulate_monolithic(stop_time=10.0, law="smc", controller=controller)
        step = loop.simulate_monolithic(stop_time=5.0, law="smc", controller=controller,
                                        trajectory={"shape": "step"})
        print(f"{args.label} sine {max_error_deg(sine, SETTLE_TIME):.5f} step {max_error_deg(step, SETTLE_TIME):.5f}")
        return
    magnitudes = [float(v) for v in args.magnitudes.split(",")]
    after_step, after_settle = [], []
    for magnitude in magnitudes:
        result = disturbance_run(loop, magnitude, controller)
        after_step.append(max_error_deg(result, STEP_TIME))
        after_settle.append(max_error_deg(result, SETTLE_TIME))
    print(args.label, " ".join(f"{v:.5f}" for v in after_step), "|",
          " ".join(f"{v:.5f}" for v in after_settle), "| slope", f"{slope_per_100(magnitudes, after_step):.5f}",
          flush=True)


if __name__ == "__main__":
    main()
