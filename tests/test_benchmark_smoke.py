"""The benchmark's quick mode runs to the end and prints its table (no timing is asserted)."""
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def test_quick_benchmark_prints_the_table(fmu_dir):
    env = dict(os.environ, HYDROARM_FMU_DIR=str(fmu_dir))  # the session's freshly built FMUs
    proc = subprocess.run([sys.executable, "-m", "bench.benchmark", "--quick"], cwd=REPO,
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    lines = proc.stdout.splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("| measurement"))
    rows = [line for line in lines[header + 2:] if line.startswith("|")]
    for what in ("via simulate()", "co-simulation / monolithic", "overhead per FMI call", "libcosimpy",
                 "simulated", "theta error vs scipy", "peak RSS"):
        assert any(what in row for row in rows), f"no row with {what!r} in:\n{proc.stdout}"
