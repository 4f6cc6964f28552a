"""README's command-line synopsis against the argparse parsers (orchestrator/cli.py): every
subcommand has a line, every option of every subcommand appears, and an option is in [brackets]
exactly when argparse does not require it. A new option, or one made required, fails here until
the README says so."""
import argparse
import re
from pathlib import Path

import pytest

from orchestrator.cli import build_parser

REPO = Path(__file__).resolve().parent.parent


def synopsis_block() -> str:
    readme = (REPO / "README.md").read_text()
    section = readme[readme.index("## Using the command line"):]
    return re.search(r"```\n(.*?)\n```", section, re.S).group(1)


def synopsis_entries() -> dict:
    """Command ('' for the top level) -> its synopsis text: a line starting 'hydroarm', plus the
    indented lines after it; '# ...' comments left out."""
    entries, current = {}, None
    for line in synopsis_block().splitlines():
        text = line.split("  #")[0].rstrip()
        if text.startswith("hydroarm "):
            words = text.split()
            current = "" if words[1].startswith("-") or words[1] == "COMMAND" or words[1].startswith("[") else words[1]
            assert current not in entries, f"README synopsis: {current or 'hydroarm'} has two entries"
            entries[current] = text
        elif text.strip():
            assert line.startswith(" ") and current is not None, f"README synopsis: stray line {line!r}"
            entries[current] += " " + text.strip()
    return entries


def options_with_depth(text: str) -> dict:
    """'--option' -> the bracket depths at which it occurs in text."""
    found, depth = {}, 0
    for match in re.finditer(r"\[|\]|(?<![\w-])(--?[a-zA-Z][\w-]*)", text):
        token = match.group(0)
        if token == "[":
            depth += 1
        elif token == "]":
            depth -= 1
            assert depth >= 0, f"unbalanced ] in {text!r}"
        else:
            found.setdefault(token, []).append(depth)
    assert depth == 0, f"unbalanced [ in {text!r}"
    return found


def parsers() -> dict:
    top = build_parser()
    sub = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    return {"": top, **sub.choices}


def long_options(parser) -> dict:
    """'--option' -> required, for every option but --help."""
    out = {}
    for action in parser._actions:
        if not action.option_strings or isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        longest = max(action.option_strings, key=len)
        out[longest] = bool(action.required)
    return out


def test_every_subcommand_has_a_synopsis_line():
    assert sorted(synopsis_entries()) == sorted(parsers())


@pytest.mark.parametrize("command", sorted(parsers()), ids=lambda c: c or "hydroarm")
def test_synopsis_lists_every_option_with_the_right_brackets(command):
    text = synopsis_entries()[command]
    written = options_with_depth(text)
    options = long_options(parsers()[command])
    assert sorted(written) == sorted(options), f"README synopsis of {command or 'hydroarm'}: {text}"
    for option, required in options.items():
        if required:
            assert 0 in written[option], f"{command} {option} is required: README must show it without [ ]"
        else:
            assert min(written[option]) > 0, f"{command} {option} is optional: README must show it in [ ]"


def test_synopsis_lists_the_positional_arguments():
    """Positionals: SCENARIO, FMU, MODULE:CLASS, as argparse names them (its metavar or dest, upper case)."""
    entries = synopsis_entries()
    for command, parser in parsers().items():
        for action in parser._actions:
            if action.option_strings or isinstance(action, argparse._SubParsersAction):
                continue
            name = (action.metavar or action.dest).upper()
            name = {"SCENARIOS": "SCENARIO", "FMUS": "FMU"}.get(name, name)
            assert re.search(rf"(?<![\w-]){re.escape(name)}(?![\w-])", entries[command]), f"{command}: {name}"


def test_the_checks_catch_a_stale_synopsis():
    """The check above on the README of main at 142c6e0: sweep's --samples in no brackets though
    optional, and simulate without --trajectory-fmu / --fmu-dir (nor the later --plant-interface /
    --plant-tolerance)."""
    old_sweep = ("hydroarm sweep SCENARIO --controller A.fmu [--controller B.fmu ...] --samples N "
                 "--vary plant.M='uniform(22,33)' [--grid plant.b1=0,2,4] [--seed S] [--scheduler tcp://HOST:PORT]")
    written = options_with_depth(old_sweep)
    assert written["--samples"] == [0] and not long_options(parsers()["sweep"])["--samples"]
    assert "--workers" not in written
    old_simulate = options_with_depth("hydroarm simulate SCENARIO [--controller FMU] [--plant FMU] [--set component.name=value ...] "
                                      "[--algorithm gauss-seidel|jacobi] [--stop-time T] [--output-interval S] [--out DIR]")
    assert set(long_options(parsers()["simulate"])) - set(old_simulate) == {"--trajectory-fmu", "--fmu-dir",
                                                                            "--plant-interface", "--plant-tolerance"}


def test_help_names_both_fmi_versions(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--help"])
    assert "(FMI 2.0 and 3.0)" in " ".join(capsys.readouterr().out.split())
