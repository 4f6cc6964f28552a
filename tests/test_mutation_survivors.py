"""The survivors that bench.mutation wrote (bench/mutation_survivors.json, explained in
docs/testing.md) are still in the code they were measured on: each survivor's line is keyed by
its context (bench.mutation.line_context: the function mutmut mutated, which of that function's
equal lines it is, and the function of every equal line of the file). Once a listed survivor's
line is gone, moved to another function, or copied anywhere in its file, the code has changed
and the target must be run again (`python -m bench.mutation TARGET`, which rewrites its entry)."""
import json
from pathlib import Path

import pytest

from bench import mutation

REPO = Path(__file__).resolve().parent.parent
RECORDED = json.loads(mutation.SURVIVORS.read_text())
SURVIVORS = [(target, s) for target, entry in RECORDED.items() for s in entry["survivors"]]


def test_every_recorded_target_says_where_it_was_measured():
    assert RECORDED, "bench/mutation_survivors.json lists no target"
    for target, entry in RECORDED.items():
        assert target in mutation.TARGETS, target
        assert entry["commit"] and entry["command"].startswith("python -m bench.mutation") and entry["measured"], entry
        assert sum(m["mutants"] - m["killed"] for m in entry["modules"].values()) == len(entry["survivors"]), target


def _stale(survivor: dict, source: str) -> list:
    return mutation.stale_lines(survivor, source)


@pytest.mark.parametrize("target, survivor", SURVIVORS, ids=[s["mutant"] for _, s in SURVIVORS])
def test_a_listed_survivors_line_still_exists(target, survivor):
    path = REPO / survivor["file"]
    assert survivor["file"] in mutation.TARGETS[target][0] and path.is_file(), survivor["file"]
    assert survivor["removed"] and len(survivor["context"]) == len(survivor["removed"]), survivor["mutant"]
    assert all(c["function"] == mutation.mutated_function(survivor["mutant"]) for c in survivor["context"]), survivor
    stale = _stale(survivor, path.read_text())
    assert not stale, (
        f"{survivor['mutant']}: {stale} no longer where it was measured in {survivor['file']}: "
        f"run `python -m bench.mutation {target}` again and update docs/testing.md")


# A module as mutmut sees it, and one of its survivors: the line is twice in the file (as 26 of
# the 312 recorded lines are), once in each function.
MODULE = """\
import math


def lower(x):
    if x < 0.0:
        return 0.0
    return x


class Gate:
    def upper(self, x):
        if x < 0.0:
            return -1.0
        return math.copysign(1.0, x)
"""
DIFF = ("--- m.py\n+++ m.py\n@@ -1,3 +1,3 @@\n def lower(x):\n-    if x < 0.0:\n+    if x <= 0.0:\n"
        "         return 0.0\n")
SURVIVOR = {"mutant": "m.x_lower__mutmut_1", "removed": ["    if x < 0.0:"],
            "context": [{"function": "lower", "occurrence": 0, "in_file": ["Gate.upper", "lower"]}]}


def test_the_context_of_a_line_that_is_twice_in_its_file():
    """By hand: the mutant's name says `lower`, the diff's hunk that it is the function's second
    line; the file holds the line once more, in Gate.upper."""
    assert mutation.survivor_context(SURVIVOR["mutant"], DIFF, MODULE) == SURVIVOR["context"]
    assert mutation.mutated_function("m.xǁGateǁupper__mutmut_4") == "Gate.upper"
    assert mutation.survivor_context("m.xǁGateǁupper__mutmut_4", DIFF.replace("def lower(x):", "def upper(self, x):"),
                                     MODULE)[0]["function"] == "Gate.upper"
    assert _stale(SURVIVOR, MODULE) == []


@pytest.mark.parametrize("edit", [
    lambda m: m.replace("    if x < 0.0:\n        return 0.0\n", "    return max(x, 0.0)\n"),  # gone from its function
    lambda m: m.replace("    return math", "    if x < 0.0:\n            pass\n        return math"),  # copied in Gate.upper
    lambda m: m + "\n\ndef third(x):\n    if x < 0.0:\n        return x\n",  # copied into a new function
    lambda m: m.replace("    return x\n", "    if x < 0.0:\n        return 1.0\n    return x\n"),  # twice in lower
    lambda m: m.replace("def lower(x):", "def lower_bound(x):"),  # its function renamed
    # moved: from lower into a new function, the file's count of the line unchanged
    lambda m: m.replace("    if x < 0.0:\n        return 0.0\n    return x\n",
                        "    return _clip(x)\n\n\ndef _clip(x):\n    if x < 0.0:\n        return 0.0\n    return x\n"),
], ids=["removed", "copied-in-another-function", "copied-into-a-new-function", "duplicated-in-its-function",
        "function-renamed", "moved-to-another-function"])
def test_the_guard_fails_once_the_line_is_gone_moved_or_copied(edit):
    """The old guard (the line's text anywhere in the file) passed every one of these: the line is
    still in Gate.upper."""
    edited = edit(MODULE)
    assert edited != MODULE
    assert _stale(SURVIVOR, edited) == ["if x < 0.0:"]


def test_a_line_twice_in_its_function_needs_the_diff_to_say_which():
    twice = MODULE.replace("    return x\n", "    if x < 0.0:\n        return 1.0\n    return x\n")
    with pytest.raises(ValueError, match="is 2 times in lower, and the diff does not say which"):
        mutation.survivor_context(SURVIVOR["mutant"], "-    if x < 0.0:\n+    if x <= 0.0:\n", twice)
    second = "@@ -4,1 +4,1 @@\n-    if x < 0.0:\n+    if x <= 0.0:\n"  # the function's fourth line: its second copy
    assert mutation.survivor_context(SURVIVOR["mutant"], second, twice)[0]["occurrence"] == 1


def test_the_record_is_what_a_mutmut_diff_says():
    diff = ("--- plant_fmu/arm_model.py\n+++ plant_fmu/arm_model.py\n@@ -2,1 +2,1 @@\n"
            "-        if x < 0.0:\n+        if x <= 0.0:\n")
    source = "def f(x):\n        if x < 0.0:\n            return 0\n"
    report = {"files": ["plant_fmu/arm_model.py"], "statuses": {"plant_fmu.arm_model.x_f__mutmut_1": "survived"},
              "survivors": {"plant_fmu.arm_model.x_f__mutmut_1": diff}, "commit": "abc1234", "load": (1.04, 2.0),
              "seconds": 12.3, "sources": {"plant_fmu/arm_model.py": source}}
    record = mutation.survivor_record(report, "python -m bench.mutation plant", "2026-12-17 12:00 UTC")
    assert record["survivors"] == [{"mutant": "plant_fmu.arm_model.x_f__mutmut_1", "status": "survived",
                                    "file": "plant_fmu/arm_model.py", "removed": ["        if x < 0.0:"],
                                    "added": ["        if x <= 0.0:"],
                                    "context": [{"function": "f", "occurrence": 0, "in_file": ["f"]}]}]
    assert record["modules"] == {"plant_fmu.arm_model": {"mutants": 1, "killed": 0}}
    assert record["load_average"] == [1.0, 2.0] and record["seconds"] == 12 and record["commit"] == "abc1234"
    with pytest.raises(ValueError, match="none of the mutated files"):
        mutation.module_file("orchestrator.core.metrics.x_f__mutmut_1", ["plant_fmu/arm_model.py"])


def test_running_one_target_keeps_the_others(tmp_path, monkeypatch):
    path = tmp_path / "survivors.json"
    path.write_text(json.dumps({"plant": {"kept": True}, "master": {"old": True}}))
    report = {"target": "master", "files": ["orchestrator/core/algorithm.py"], "statuses": {}, "survivors": {},
              "commit": "abc1234", "load": (1.0, 1.0), "seconds": 1.0}
    mutation.write_survivors([report], "python -m bench.mutation master", path)
    written = json.loads(path.read_text())
    assert written["plant"] == {"kept": True} and written["master"]["commit"] == "abc1234"
    assert written["master"]["survivors"] == [] and "old" not in written["master"]
