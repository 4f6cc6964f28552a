"""Mutation testing of the physics, the metrics, the master and the control laws (issue 14).

    .venv/bin/pip install -e '.[test,mutation]'
    nice .venv/bin/python -m bench.mutation                 # every target
    nice .venv/bin/python -m bench.mutation plant metrics   # some of them

Each target is run by mutmut in its own scratch copy of the tracked files (build/mutation/<target>/),
so the work tree is never touched and each target has its own test selection: the fast tests
that pin that module, not the whole suite. mutmut records which of those tests reach each
mutated function and runs only those per mutant. Conftest is off (--noconftest): the selected
tests need no FMU; the targets in WITH_CONFTEST keep it for the native kernel its session builds.

The output is the table and the surviving mutants' diffs. The tool also writes them, with the
commit and the command, into bench/mutation_survivors.json (the targets run replace their
entries, the others are kept as they were); docs/testing.md explains each survivor listed
there, and tests/test_mutation_survivors.py fails once a listed survivor's line is gone from
its function, moved to another, or copied anywhere in its file (line_context: the code changed,
run the target again). Not part of CI: a full run takes minutes.
"""
import argparse
import ast
import datetime
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

from bench.provenance import load_average, source_commit

REPO = Path(__file__).resolve().parent.parent
SCRATCH = REPO / "build" / "mutation"
SURVIVORS = REPO / "bench" / "mutation_survivors.json"
PACKAGES = ["plant_fmu", "controller_fmu", "trajectory_fmu", "orchestrator", "slave_support", "fmu_build", "bench"]

# target -> (files to mutate, pytest arguments selecting the tests that pin them)
TARGETS = {
    "plant": (["plant_fmu/arm_model.py", "plant_fmu/ode_solvers.py", "plant_fmu/arm_integration.py"],
              ["tests/test_plant_equations.py", "tests/test_plant_properties.py", "tests/test_plant_model.py",
               "tests/test_ode_solvers.py", "tests/test_rk4_stability_bound.py",
               # the relief and cavitation times over the internal steps (the closed-loop relief checks
               # of that file take seconds each: they run in the suite, not per mutant)
               "tests/test_relief_sizing.py::test_relief_time_is_summed_over_the_internal_steps",
               "tests/test_relief_sizing.py::test_cavitation_time_is_summed_over_the_internal_steps",
               # the plant facts the controllers' rules use (issue 26 moved them into arm_model.py), by hand
               "tests/test_plant_facts_values.py",
               "tests/test_gain_rules.py::test_hydraulic_natural_frequency_by_hand_and_its_square_root_law",
               "tests/test_gain_rules.py::test_the_rule_uses_the_stroke_and_the_areas_of_the_controllers_model",
               "tests/test_gain_rules.py::test_the_spool_after_a_held_current_by_hand",
               "tests/test_startup_profiles.py::test_accelerations_by_hand",
               "tests/test_startup_profiles.py::test_the_bounds_are_the_valves_steady_metering_on_another_cylinder",
               "tests/test_pid_and_interface_values.py::test_flow_feed_forward_by_hand",
               "--deselect", "tests/test_rk4_stability_bound.py::test_the_plant_fmu_logs_one_warning_and_runs_on",  # needs the FMUs
               # stiff resting on an end stop (5.8 s in the full pass on f516e76); tests/test_plant_equations.py pins the stop.
               "--deselect", "tests/test_plant_model.py::test_end_stop_keeps_volumes_positive"]),
    "metrics": (["orchestrator/core/metrics.py"],
                ["tests/orchestrator/test_metrics.py"]),
    "master": (["orchestrator/core/algorithm.py"],
               ["tests/orchestrator/test_master_algorithm.py"]),
    "laws": (["controller_fmu/sliding_mode_law.py", "controller_fmu/pid_law.py", "controller_fmu/controller_interface.py"],
             # the hand-worked values and the laws' behaviour tests
             ["tests/test_smc_law_values.py", "tests/test_pid_and_interface_values.py", "tests/test_smc_startup_values.py",
              "tests/test_control_laws.py",
              # the law's wiring of the bulk-modulus estimate and the gain rebuild (issue 18)
              "tests/test_gain_rules.py",
              # the PID's schedule on the estimate: one update from the continuity equations, the
              # schedule's step, the first sample, beta_adaptation's check, by hand
              "tests/test_pid_schedule_values.py",
              # the prediction's paths: its softened relief by hand, the kernel parameter, a step the kernel
              # hands back, the native kernel bit for bit against the Python, a kernel that cannot load
              "tests/test_smc_prediction_paths.py",
              "tests/test_native_kernel.py::test_smc_prediction_bit_for_bit",
              "tests/test_native_kernel.py::test_a_kernel_that_cannot_load_says_why_and_the_python_runs",
              "tests/test_relief_sizing.py::test_the_controllers_prediction_stays_stable_above_the_relief_setting",
              # the interface's refusal of a current that is not finite, its message
              "tests/test_user_controller.py::test_the_interface_refuses_a_current_that_is_not_finite"]),
}
# The targets whose tests run with tests/conftest.py: its session fixture builds the native kernel from
# plant_fmu/arm_model.py, which these targets leave unmutated (the translator refuses mutmut's
# trampolined copy, so the plant target runs without it, and without the kernel).
WITH_CONFTEST = {"laws"}

# issue 18's modules: the gain rules, the bulk-modulus estimate, the start-up profiles, and the
# torque observer (issue 26): their hand values
TARGETS["rules"] = (["controller_fmu/smc_gain_rule.py", "controller_fmu/bulk_modulus_estimate.py", "controller_fmu/startup_profiles.py",
                     "controller_fmu/torque_observer.py"],
                    ["tests/test_gain_rules.py", "tests/test_startup_profiles.py", "tests/test_smc_startup_values.py",
                     "tests/test_torque_observer.py",
                     # the controller with startup = none (StartupMove.shaped's first branch)
                     "tests/test_smc_law_values.py",
                     "tests/test_control_laws.py::test_startup_offset_starts_at_the_initial_errors_and_joins_the_reference"])

STATUS_RE = re.compile(r"^\s+(\S+): (.+)$")
DETECTED = ("killed", "timeout", "segfault", "caught by type check")


def scratch_copy(target: str, files, tests) -> Path:
    """A fresh copy of the tracked files with a [tool.mutmut] section for this target."""
    root = SCRATCH / target
    if root.exists():
        shutil.rmtree(root)
    tracked = subprocess.run(["git", "ls-files"], cwd=REPO, check=True, capture_output=True, text=True).stdout.split()
    for name in tracked:
        source = REPO / name
        if source.is_file():
            (root / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, root / name)
    for name in tests:  # a new test file not yet committed is still wanted
        if name.endswith(".py") and (REPO / name).is_file():
            shutil.copy2(REPO / name, root / name)
    pytest_args = ([] if target in WITH_CONFTEST else ["--noconftest"]) + ["-p", "no:cacheprovider", "-q"]
    config = "\n".join([
        "", "[tool.mutmut]",
        f"source_paths = {PACKAGES!r}",
        f"only_mutate = {files!r}",
        f"pytest_add_cli_args = {pytest_args!r}",
        f"pytest_add_cli_args_test_selection = {tests!r}",
        "use_git_change_detection = false",
        "",
    ])
    with open(root / "pyproject.toml", "a") as handle:
        handle.write(config.replace("'", '"'))
    return root


def mutmut(root: Path, *args, capture=True):
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    command = [sys.executable, "-m", "mutmut", *args]
    return subprocess.run(command, cwd=root, env=env, text=True, capture_output=capture)


def run_target(target: str, max_children: int) -> dict:
    files, tests = TARGETS[target]
    missing = [name for name in files if not (REPO / name).is_file()]
    if missing or not any((REPO / name).is_file() for name in tests):
        return {"target": target, "files": files, "missing": missing or ["its tests"]}
    root = scratch_copy(target, files, tests)
    commit, load = source_commit(), load_average()
    start = time.monotonic()
    run = mutmut(root, "run", "--max-children", str(max_children))
    elapsed = time.monotonic() - start
    if run.returncode != 0:
        print(run.stdout[-3000:], run.stderr[-3000:], sep="\n")
        raise SystemExit(f"mutmut run failed for {target} (exit {run.returncode})")
    statuses = {}
    for line in mutmut(root, "results", "--all", "true").stdout.splitlines():
        match = STATUS_RE.match(line)
        if match:
            statuses[match.group(1)] = match.group(2).strip()
    survivors = {name: mutmut(root, "show", name).stdout for name, status in sorted(statuses.items())
                 if status not in DETECTED}
    return {"target": target, "files": files, "statuses": statuses, "survivors": survivors, "seconds": elapsed,
            "commit": commit, "load": (load, load_average()),
            "sources": {name: (root / name).read_text() for name in files}}  # what was mutated, for the lines' context


def changed_lines(diff: str) -> tuple[list, list]:
    """(removed, added) lines of a `mutmut show` diff, without the file headers."""
    lines = [line for line in diff.splitlines() if line[:1] in "+-" and not line.startswith(("+++", "---"))]
    return [line[1:] for line in lines if line[0] == "-"], [line[1:] for line in lines if line[0] == "+"]


HUNK_RE = re.compile(r"^@@ -(\d+)")


def removed_positions(diff: str) -> list:
    """The line number, within the mutated function's code (its first line 1), of each removed
    line of a `mutmut show` diff (a diff of that function alone), in order."""
    positions, old = [], None
    for line in diff.splitlines():
        if line.startswith(("+++", "---")):
            continue
        hunk = HUNK_RE.match(line)
        if hunk:
            old = int(hunk.group(1))
        elif old is not None and line[:1] in (" ", "-"):
            if line[0] == "-":
                positions.append(old)
            old += 1
    return positions


def mutated_function(mutant: str) -> str:
    """The qualified name of the function a mutant changes: mutmut names a method's mutant
    module.xǁClassǁmethod__mutmut_N and a function's module.x_function__mutmut_N."""
    name = mutant.rsplit("__mutmut_", 1)[0]
    if "xǁ" in name:
        return ".".join(name.split("xǁ", 1)[1].split("ǁ"))
    return name.rsplit(".x_", 1)[1]


def function_spans(source: str) -> dict:
    """qualified name -> (first, last) line (decorators included) of every function that mutmut
    mutates as one: the module's functions and its classes' methods, nested definitions inside them."""
    spans = {}
    for node in ast.parse(source).body:
        members = [(f"{node.name}.", child) for child in node.body] if isinstance(node, ast.ClassDef) else [("", node)]
        for prefix, child in members:
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                spans[prefix + child.name] = (min([child.lineno] + [d.lineno for d in child.decorator_list]), child.end_lineno)
    return spans


def _enclosing(spans: dict, number: int) -> str:
    """The function holding line `number`, "<module>" for none."""
    return next((name for name, (first, last) in spans.items() if first <= number <= last), "<module>")


def line_context(source: str, function: str, line: str, occurrence: int):
    """Where a survivor's line sits: its function, which of that function's lines equal to it
    (stripped) it is, and the function holding each line of the module equal to it, sorted (so
    that the line copied anywhere, or moved to another function, changes the context). None if
    `function` has no such occurrence."""
    spans = function_spans(source)
    text = line.strip()
    lines = source.splitlines()
    equal = [number for number, candidate in enumerate(lines, 1) if candidate.strip() == text]
    if function not in spans:
        return None
    first, last = spans[function]
    inside = [number for number in equal if first <= number <= last]
    if not 0 <= occurrence < len(inside):
        return None
    return {"function": function, "occurrence": occurrence,
            "in_file": sorted(_enclosing(spans, number) for number in equal)}


def survivor_context(mutant: str, diff: str, source: str) -> list:
    """The line_context of each removed line of a survivor's diff, on the source mutmut ran on.
    The diff's line numbers tell which occurrence was mutated when the function holds the line
    more than once."""
    function = mutated_function(mutant)
    spans = function_spans(source)
    if function not in spans:
        raise ValueError(f"mutant {mutant!r}: no function {function} in its file")
    lines = source.splitlines()
    first, _ = spans[function]
    removed, _ = changed_lines(diff)
    positions = removed_positions(diff)
    contexts = []
    for k, line in enumerate(removed):
        number = first + positions[k] - 1 if k < len(positions) else None
        inside = [n for n in range(first, spans[function][1] + 1) if lines[n - 1].strip() == line.strip()]
        if number in inside:
            occurrence = inside.index(number)
        elif len(inside) == 1:
            occurrence = 0
        else:
            raise ValueError(f"mutant {mutant!r}: {line.strip()!r} is {len(inside)} times in {function}, "
                             "and the diff does not say which")
        contexts.append(line_context(source, function, line, occurrence))
    return contexts


def stale_lines(survivor: dict, source: str) -> list:
    """The survivor's removed lines whose context (line_context) is no longer what was recorded."""
    return [line.strip() for line, recorded in zip(survivor["removed"], survivor["context"], strict=True)
            if line_context(source, recorded["function"], line, recorded["occurrence"]) != recorded]


def module_file(mutant: str, files) -> str:
    """The mutated file of a mutant name (plant_fmu.arm_model.x_f__mutmut_3 -> plant_fmu/arm_model.py)."""
    module = mutant.split(".x_")[0].split(".xǁ")[0]
    path = module.replace(".", "/") + ".py"
    if path not in files:
        raise ValueError(f"mutant {mutant!r}: its module {module} is none of the mutated files {files}")
    return path


def survivor_record(report: dict, command: str, when: str) -> dict:
    """The entry of one target in bench/mutation_survivors.json."""
    survivors = []
    for name, diff in report["survivors"].items():
        removed, added = changed_lines(diff)
        path = module_file(name, report["files"])
        survivors.append({"mutant": name, "status": report["statuses"][name], "file": path,
                          "removed": removed, "added": added,
                          "context": survivor_context(name, diff, report["sources"][path])})
    return {
        "measured": when, "commit": report["commit"], "command": command,
        "load_average": [round(value, 1) for value in report["load"]], "seconds": round(report["seconds"]),
        "modules": {module: {"mutants": total, "killed": detected} for module, (total, detected) in sorted(per_file(report).items())},
        "survivors": survivors,
    }


def write_survivors(reports, command: str, path: Path = SURVIVORS) -> None:
    """Replace the entries of the targets just run, keep the others."""
    recorded = json.loads(path.read_text()) if path.is_file() else {}
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    for report in reports:
        if "statuses" in report:
            recorded[report["target"]] = survivor_record(report, command, when)
    path.write_text(json.dumps(dict(sorted(recorded.items())), indent=1, ensure_ascii=False) + "\n")


def per_file(report: dict) -> dict:
    """file -> (mutants, detected)"""
    counts = {}
    for name, status in report["statuses"].items():
        module = name.split(".x_")[0].split(".xǁ")[0]
        entry = counts.setdefault(module, [0, 0])
        entry[0] += 1
        entry[1] += status in DETECTED
    return counts


def print_report(reports) -> None:
    print("| target | module | mutants | killed | survived | score |")
    print("|---|---|---|---|---|---|")
    for report in reports:
        if "missing" in report:
            print(f"| {report['target']} | {', '.join(report['files'])} | pending: {', '.join(report['missing'])} missing | | | |")
            continue
        for module, (total, detected) in sorted(per_file(report).items()):
            score = 100.0 * detected / total if total else float("nan")
            print(f"| {report['target']} | {module} | {total} | {detected} | {total - detected} | {score:.1f} % |")
        total = len(report["statuses"])
        detected = sum(status in DETECTED for status in report["statuses"].values())
        score = 100.0 * detected / total if total else float("nan")
        print(f"| **{report['target']}** | all ({report['seconds']:.0f} s) | {total} | {detected} | {total - detected} | **{score:.1f} %** |")
    for report in reports:
        for name, diff in report.get("survivors", {}).items():
            removed, added = changed_lines(diff)
            print(f"\n{name} ({report['statuses'][name]})")
            for sign, lines in (("-", removed), ("+", added)):
                for line in lines:
                    print(f"    {sign} {line.strip()}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("targets", nargs="*", help=f"some of {', '.join(TARGETS)} (default: all)")
    parser.add_argument("--max-children", type=int, default=2, help="parallel mutant runs (default 2)")
    args = parser.parse_args(argv)
    if importlib.util.find_spec("mutmut") is None:
        parser.error("mutmut is not installed: pip install -e '.[test,mutation]'")
    unknown = [target for target in args.targets if target not in TARGETS]
    if unknown:
        parser.error(f"unknown target {unknown[0]!r}: choose from {', '.join(TARGETS)}")
    reports = [run_target(target, args.max_children) for target in (args.targets or list(TARGETS))]
    print_report(reports)
    write_survivors(reports, " ".join(["python -m bench.mutation", *args.targets]))
    print(f"\nwritten: {SURVIVORS.relative_to(REPO)} (commit {reports[0].get('commit', '?')})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
