"""Instructions per macro step of the co-simulation beyond the monolithic loop, counted by
valgrind's callgrind: a figure that other jobs on a shared machine do not move, unlike times
(docs/performance.md, "Instruction counts").

    python -m bench.step_instructions        # four valgrind runs, about 1.5 minutes on 2 CPUs

Each run is the sine scenario with the plant at the benchmark's overhead setting (OVERHEAD_PLANT:
the cheapest that runs stably, rk4 with two substeps; one goes non-finite within 1 s), in co-simulation or in the monolithic loop, for 1 s and for 3 s of
simulated time. Only the measured call is counted (callgrind collects inside functools.reduce,
which wraps it; imports and a warm-up run are left out). Per step = (3 s count - 1 s count) /
400 steps; the fixed cost of a run = the 1 s count - 200 steps.
"""
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from bench.benchmark import OVERHEAD_PLANT

REPO = Path(__file__).resolve().parent.parent
CHEAP = dict(OVERHEAD_PLANT)

# Run in the child, under valgrind: kind ("cosim" or "mono") and stop time from argv.
CHILD = f"""
import sys
from functools import reduce
kind, stop = sys.argv[1], float(sys.argv[2])
if kind == "cosim":
    from orchestrator.core.simulation import simulate
    def run():
        outcome = simulate("scenarios/sine.toml", stop_time=stop, overrides={{"plant": {CHEAP!r}}})
        assert outcome.complete, outcome.message
else:
    from bench.monolithic import simulate_monolithic
    def run():
        simulate_monolithic(stop, Tc=0.005, **{CHEAP!r})
run()  # warm-up: FMU extraction, imports, caches
reduce(lambda a, b: run(), [0, 1])  # the one counted call
"""


def count(kind: str, stop: float) -> int:
    """Instructions callgrind counted inside the measured call."""
    proc = subprocess.run(["valgrind", "--tool=callgrind", "--toggle-collect=functools_reduce",
                           "--callgrind-out-file=/dev/null", sys.executable, "-c", CHILD, kind, repr(stop)],
                          capture_output=True, text=True, cwd=REPO, timeout=1800)
    for line in proc.stderr.splitlines():
        if "Collected :" in line:
            return int(line.split(":")[1].strip())
    raise RuntimeError(f"valgrind gave no count (exit {proc.returncode}): {proc.stderr.strip()[-300:]}")


def main() -> int:
    runs = [("cosim", 1.0), ("cosim", 3.0), ("mono", 1.0), ("mono", 3.0)]
    with ThreadPoolExecutor(max_workers=4) as pool:
        counts = dict(zip(runs, pool.map(lambda r: count(*r), runs)))
    steps = 400  # 3 s - 1 s at 5 ms
    cosim = (counts["cosim", 3.0] - counts["cosim", 1.0]) / steps
    mono = (counts["mono", 3.0] - counts["mono", 1.0]) / steps
    print(f"co-simulation: {cosim:,.0f} instructions per step; monolithic loop: {mono:,.0f}")
    print(f"overhead per step: {cosim - mono:,.0f} instructions")
    print(f"fixed cost of a co-simulation run: {(counts['cosim', 1.0] - 200 * cosim) / 1e6:.1f} M instructions")
    return 0


if __name__ == "__main__":
    sys.exit(main())
