"""Closed-loop results of a set of scenarios, recorded before a refactor and compared exactly after
it (issue 26 section 4: moving the SMC's pieces must leave every number bit for bit).

    python -m bench.same_results record DIR [--fmu-dir fmus]
    python -m bench.same_results compare DIR_BEFORE DIR_AFTER

record runs `hydroarm simulate` on each case of CASES into DIR/<case>/; compare reads each case's
results.csv from both folders and reports, per column, the first row where the two differ. The
CSV holds each float as its shortest repr, so equal text is equal bits. Exit 1 on any difference.
"""
import argparse
import csv
import subprocess
import sys
from pathlib import Path

# (case, scenario, --set overrides, controller FMU in the FMU folder or None for the SMC): the
# paper's two scenarios, the Python prediction, a torque disturbance (the torque observer at work),
# soft oil (the bulk-modulus estimate rebuilds the law) and the paper's law; the PID on the same
# scenarios, for a change to what the two laws share (the bulk-modulus estimate, the spool's lag).
CASES = (
    ("sine", "scenarios/sine.toml", (), None),
    ("step", "scenarios/step.toml", (), None),
    ("sine_kernel_python", "scenarios/sine.toml", ("controller.kernel=python",), None),
    ("sine_disturbance", "scenarios/sine_disturbance.toml", (), None),
    ("step_beta_1p5e9", "scenarios/step_beta_1p5e9.toml", (), None),
    ("step_paper_law", "scenarios/step_paper_law.toml", (), None),
    ("pid_sine", "scenarios/sine.toml", (), "PIDController.fmu"),
    ("pid_step", "scenarios/step.toml", (), "PIDController.fmu"),
    ("pid_sine_disturbance", "scenarios/sine_disturbance.toml", (), "PIDController.fmu"),
    ("pid_step_beta_1p5e9", "scenarios/step_beta_1p5e9.toml", (), "PIDController.fmu"),
)


def record(folder: Path, fmu_dir: str) -> None:
    for case, scenario, overrides, controller in CASES:
        command = [sys.executable, "-m", "orchestrator.cli", "simulate", scenario, "--fmu-dir", fmu_dir,
                   "--out", str(folder / case)]
        if controller is not None:
            command += ["--controller", str(Path(fmu_dir) / controller)]
        for override in overrides:
            command += ["--set", override]
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL)


def _columns(path: Path) -> dict:
    with path.open(newline="") as rows:
        reader = csv.reader(rows)
        names = next(reader)
        return dict(zip(names, zip(*reader)))


def differences(before: Path, after: Path) -> list:
    """One line per column of a case that differs (or is missing), naming its first differing row."""
    found = []
    for case, _, _, _ in CASES:
        old, new = _columns(before / case / "results.csv"), _columns(after / case / "results.csv")
        if old.keys() != new.keys():
            found.append(f"{case}: columns {sorted(old.keys() ^ new.keys())} in one run only")
        for name in old.keys() & new.keys():
            a, b = old[name], new[name]
            if a != b:
                row = next((k for k, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
                found.append(f"{case}: {name} differs from row {row} on ({len(a)} rows before, {len(b)} after)")
    return found


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record")
    rec.add_argument("folder", type=Path)
    rec.add_argument("--fmu-dir", default="fmus")
    cmp = sub.add_parser("compare")
    cmp.add_argument("before", type=Path)
    cmp.add_argument("after", type=Path)
    args = parser.parse_args(argv)
    if args.command == "record":
        record(args.folder, args.fmu_dir)
        return 0
    found = differences(args.before, args.after)
    for line in found:
        print(line)
    cases = len(CASES)
    print(f"{cases} cases compared: " + ("identical, every column, bit for bit" if not found else f"{len(found)} differences"))
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
