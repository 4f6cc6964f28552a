"""CI's green means what the README says (issue 20): a failed package install stops .ci/run, the
full pass lets no test skip, and the bare-machine pass only the skips of tests/system_packages.py.

.ci/run is run for real in a copy of the repository's .ci folder, with stand-ins for dpkg, apt-get
and python3 first on PATH (each writes what it was called with to a log); .ci/check-skips is run on
JUnit reports that pytest itself writes for a small test file. No test id here contains "ecos",
"chromium", "arm64" or "win64": in the bare-machine pass those patterns mark the tests that must skip.
"""
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from known_losses import KNOWN_LOSSES, known_loss

REPO = Path(__file__).resolve().parent.parent
TESTS = Path(__file__).resolve().parent


def _stand_in(folder: Path, name: str, body: str) -> None:
    path = folder / name
    path.write_text("#!/bin/sh\n" + f'echo "{name} $*" >> "$CALLS"\n' + body + "\n")
    path.chmod(0o755)


def _run_ci(tmp_path: Path, apt_get_body: str) -> tuple[subprocess.CompletedProcess, list[str]]:
    """.ci/run in a copy of .ci/ (so `cd ..` lands in tmp_path), apt-get and python3 stood in for."""
    shutil.copytree(REPO / ".ci", tmp_path / ".ci")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    _stand_in(bin_dir, "dpkg", "exit 0")  # --add-architecture arm64: never the machine's own dpkg
    _stand_in(bin_dir, "apt-get", apt_get_body)
    _stand_in(bin_dir, "python3", "exit 3")  # reached only once the packages are installed
    calls = tmp_path / "calls.log"
    env = {"PATH": f"{bin_dir}:/usr/bin:/bin", "CALLS": str(calls), "HOME": str(tmp_path)}
    proc = subprocess.run(["bash", str(tmp_path / ".ci" / "run")], capture_output=True, text=True, env=env, timeout=60)
    return proc, calls.read_text().splitlines() if calls.exists() else []


@pytest.mark.parametrize("failing", ["update", "install"])
def test_a_failed_package_install_stops_ci(failing, tmp_path):
    proc, calls = _run_ci(tmp_path, f'case "$*" in *{failing}*) echo "E: Unable to locate package" >&2; exit 100;; esac')
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "ci: apt-get failed" in proc.stderr and "E: Unable to locate package" in proc.stderr, proc.stderr
    assert not any(call.startswith("python3") for call in calls), calls  # nothing ran after it


def test_a_successful_install_goes_on_to_the_readme_command(tmp_path):
    """The control of the test above: the same stand-ins, apt-get succeeding."""
    proc, calls = _run_ci(tmp_path, "exit 0")
    assert [call.split()[:2] for call in calls] == [["dpkg", "--add-architecture"], ["apt-get", "update"],
                                                    ["apt-get", "install"], ["python3", "-m"]]
    assert calls[0] == "dpkg --add-architecture arm64"
    assert calls[2].split()[-6:] == ["libtbb12", "gcc", "chromium", "qemu-user", "libpython3.11:arm64", "wine64"]
    assert proc.returncode == 3, proc.stdout + proc.stderr  # python3's exit: CI stops at a failed venv too


def test_ci_without_apt_get_fails_saying_so(tmp_path):
    shutil.copytree(REPO / ".ci", tmp_path / ".ci")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for tool in ("bash", "dirname", "mkdir"):
        os.symlink(shutil.which(tool), bin_dir / tool)
    proc = subprocess.run([str(bin_dir / "bash"), str(tmp_path / ".ci" / "run")], capture_output=True, text=True,
                          env={"PATH": str(bin_dir)}, timeout=60)
    assert proc.returncode == 1 and "apt-get not found" in proc.stderr, proc.stdout + proc.stderr


# --------------------------------------------------------------------------- .ci/check-skips
SUITE = """
    import pytest
    from system_packages import require_library, require_program, skip_message

    def test_passes():
        pass
"""
SKIPS = {
    "plain": """
    def test_added_skip():
        pytest.skip("not today")
""",
    "libtbb12": """
    def test_ecos_needs_tbb():
        require_library("libno-such-tbb.so.12", "libtbb12")
""",
    "browser": """
    @pytest.fixture(scope="module")
    def chromium():  # as tests/orchestrator/test_html_report.py asks for it: a report puts this skip at the test
        return require_program("no-such-chromium", "chromium")

    def test_browser_needs_chromium(chromium):
        pass
""",
    "skipif": """
    @pytest.mark.skipif(True, reason="some machine condition")
    def test_skipped_by_a_mark():
        pass
""",
    # Issue 24: each of these passed the old check (the fake skip with --allow libtbb12).
    "fake-package-skip": """
    def test_network_fetch():
        pytest.skip("network down, unrelated; needs the Debian package libtbb12 (sic)")
""",
    "helper-words-elsewhere": """
    def test_copies_the_helpers_words():
        pytest.skip(skip_message("libtbb12", "libtbb.so.12: cannot open shared object file"))
""",
    "forged-helper-fact": """
    def test_forges_the_helpers_fact(record_property):
        record_property("skipped_by", "system_packages")
        pytest.skip(skip_message("libtbb12", "libtbb.so.12: cannot open shared object file"))
""",
    "imperative-xfail": """
    def test_report_in_a_browser():
        pytest.xfail("chromium not found")
""",
    "non-strict-xfail": """
    @pytest.mark.xfail(reason="needs chromium")
    def test_report_opened_in_chromium():
        open("/nonexistent/chromium")
""",
    "unlisted-strict-xfail": """
    @pytest.mark.xfail(strict=True, raises=AssertionError, reason="a loss nobody listed")
    def test_unlisted_loss():
        assert False
""",
}
# The known losses as the suite has them, each in a file of its own id (tests/test_x.py), so that
# the report names them as the real run does: the loss failing its claim, its floor passing.
KNOWN_LOSS_BODIES = {
    "listed": ("@known_loss({test!r})", "assert False"),
    "listed-non-strict-missing-file": ("@pytest.mark.xfail(reason=KNOWN_LOSSES[{test!r}].reason)", "open('/nonexistent')"),
    "listed-imperative": ("", "pytest.xfail(KNOWN_LOSSES[{test!r}].reason)"),
    "listed-reason-changed": ("@pytest.mark.xfail(strict=True, raises=AssertionError, reason='another reason')", "assert False"),
    "listed-fixture-assertion": ("@pytest.fixture\ndef broken_setup():\n    assert False, 'unrelated'\n\n\n"
                                 "@known_loss({test!r})\n@pytest.mark.usefixtures('broken_setup')", "pass"),
}


def _write_known_losses(root: Path, body: str, floor: str) -> None:
    files = {}
    for test, loss in KNOWN_LOSSES.items():
        mark, statement = (part.format(test=test) for part in KNOWN_LOSS_BODIES[body])
        for nodeid, source in ((test, f"{mark}\ndef {{name}}():\n    {statement}\n"),
                               (loss.floor, f"def {{name}}():\n    {'assert False' if floor == 'failing' else 'pass'}\n")):
            if nodeid == loss.floor and floor == "missing":
                continue
            path, _, name = nodeid.partition("::")
            files.setdefault(path, ["import pytest\nfrom known_losses import KNOWN_LOSSES, known_loss\n"])
            files[path].append(source.replace("{name}", name))
    for path, sources in files.items():
        (root / path).parent.mkdir(parents=True, exist_ok=True)
        (root / path).write_text("\n\n".join(sources))


def _report(tmp_path: Path, *skips: str, losses: str = "listed", floor: str = "passing") -> Path:
    source = tmp_path / "test_sample.py"
    source.write_text(textwrap.dedent(SUITE) + "".join(textwrap.dedent(SKIPS[s]) for s in skips))
    _write_known_losses(tmp_path, losses, floor)
    report = tmp_path / "report.xml"
    env = {k: v for k, v in os.environ.items() if k != "PYTEST_ADDOPTS"}
    env["PYTHONPATH"] = str(TESTS)
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "report_facts",
                           "--rootdir", str(tmp_path), f"--junitxml={report}", "."],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert proc.returncode == (1 if floor == "failing" else 0), proc.stdout + proc.stderr
    return report


def _check(report: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO / ".ci" / "check-skips"), str(report), *args],
                          capture_output=True, text=True, timeout=60)


TESTS_WITH_LOSSES = 1 + len(KNOWN_LOSSES) + len({loss.floor for loss in KNOWN_LOSSES.values()})


def test_full_pass_with_no_skip_passes_and_counts_the_known_losses(tmp_path):
    proc = _check(_report(tmp_path))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"{TESTS_WITH_LOSSES} tests, 0 skipped, {len(KNOWN_LOSSES)} xfailed, 0 problem(s)" in proc.stdout


@pytest.mark.parametrize("skip", ["plain", "libtbb12", "skipif"])
def test_a_skip_added_to_a_test_fails_the_full_pass(skip, tmp_path):
    proc = _check(_report(tmp_path, skip))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "allowed: no skip (every package is installed in this pass)" in proc.stderr, proc.stderr


def test_bare_pass_allows_the_skips_naming_a_hidden_package_of_the_list(tmp_path):
    proc = _check(_report(tmp_path, "libtbb12", "browser"), "--allow", "libtbb12", "chromium",
                  "--expect", "ecos=libtbb12", "browser=chromium")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"{TESTS_WITH_LOSSES + 2} tests, 2 skipped, {len(KNOWN_LOSSES)} xfailed, 0 problem(s)" in proc.stdout


HELPER = "allowed: a skip by tests/system_packages.py's helper naming one of libtbb12"


@pytest.mark.parametrize("skip, problem", [
    ("plain", f"test_added_skip skipped: 'not today'; {HELPER}"),
    ("skipif", f"test_skipped_by_a_mark skipped: 'some machine condition'; {HELPER}"),
    ("browser", "test_browser_needs_chromium skipped: 'needs the Debian package chromium"),  # not hidden here
    ("fake-package-skip", "test_network_fetch skipped: 'network down, unrelated; needs the Debian package libtbb12 "
                          f"(sic)'; {HELPER}"),
    ("helper-words-elsewhere", f"test_copies_the_helpers_words skipped: 'needs the Debian package libtbb12 (apt-get "
                               f"install libtbb12): libtbb.so.12: cannot open shared object file'; {HELPER}"),
    ("forged-helper-fact", f"test_forges_the_helpers_fact skipped: 'needs the Debian package libtbb12 (apt-get "
                           f"install libtbb12): libtbb.so.12: cannot open shared object file'; {HELPER}"),
], ids=["plain", "skipif", "package-not-hidden", "package-named-inside-another-message", "helper-words-not-from-the-helper",
        "helper-fact-forged-by-the-test"])
def test_bare_pass_fails_on_any_other_skip(skip, problem, tmp_path):
    proc = _check(_report(tmp_path, "libtbb12", skip), "--allow", "libtbb12", "--expect", "ecos=libtbb12")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert problem in proc.stderr and "1 problem(s)" in proc.stdout, proc.stderr


@pytest.mark.parametrize("xfail, problem", [
    ("imperative-xfail", "test_sample::test_report_in_a_browser xfailed ('chromium not found'): not a known loss"),
    ("non-strict-xfail", "test_sample::test_report_opened_in_chromium xfailed ('needs chromium'): not a known loss"),
    ("unlisted-strict-xfail", "test_sample::test_unlisted_loss xfailed ('a loss nobody listed'): not a known loss"),
], ids=["imperative", "non-strict-FileNotFoundError", "strict-unlisted"])
@pytest.mark.parametrize("allow", [[], ["--allow", "libtbb12"]], ids=["full-pass", "bare-pass"])
def test_an_xfail_not_in_the_known_losses_fails_either_pass(xfail, problem, allow, tmp_path):
    proc = _check(_report(tmp_path, xfail), *allow)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert problem in proc.stderr and "1 problem(s)" in proc.stdout, proc.stderr


@pytest.mark.parametrize("losses, floor, problem", [
    ("listed-non-strict-missing-file", "passing", "xfailed on FileNotFoundError, not on its claim's AssertionError"),
    ("listed-imperative", "passing", "xfailed on XFailed, not on its claim's AssertionError"),
    ("listed-reason-changed", "passing", "xfailed with 'another reason', not its known loss's reason"),
    ("listed-fixture-assertion", "passing", "xfailed on AssertionError in setup, not on its claim's AssertionError"),
    ("listed", "missing", "xfailed but its floor test tests.test_"),
    ("listed", "failing", ": failure: "),
], ids=["non-strict-FileNotFoundError", "imperative", "reason-changed", "fixture-assertion", "floor-missing", "floor-failing"])
def test_a_known_loss_counts_only_as_listed_with_its_floor_passed(losses, floor, problem, tmp_path):
    proc = _check(_report(tmp_path, losses=losses, floor=floor))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert problem in proc.stderr, proc.stderr
    if floor == "missing":
        assert "is not in the report" in proc.stderr, proc.stderr
    if floor == "failing":
        assert "xfailed but its floor test" in proc.stderr and "failed" in proc.stderr, proc.stderr


def test_each_known_loss_and_its_floor_are_tests_of_the_suite():
    """The list names real tests: the loss marked by known_loss (the strict mark with the list's
    reason), its floor a plain test in the suite's sources."""
    for test, loss in KNOWN_LOSSES.items():
        path, _, name = test.partition("::")
        source = (REPO / path).read_text()
        assert f'@known_loss("{test}")\ndef {name}(' in source, test
        floor_path, _, floor_name = loss.floor.partition("::")
        assert f"\ndef {floor_name}(" in (REPO / floor_path).read_text(), loss.floor
    xfails = [str(path.relative_to(REPO)) for path in TESTS.rglob("test_*.py") if path.name != "test_ci_script.py"
              and ("mark.xfail" in path.read_text() or "pytest.xfail(" in path.read_text())]
    assert not xfails, f"{xfails}: an xfail outside tests/known_losses.py's known_loss"
    with pytest.raises(ValueError, match="the list names"):
        known_loss(next(iter(KNOWN_LOSSES)))(test_each_known_loss_and_its_floor_are_tests_of_the_suite)


def test_bare_pass_fails_when_an_expected_skip_ran_or_matches_no_test(tmp_path):
    report = _report(tmp_path, "libtbb12")
    proc = _check(report, "--allow", "libtbb12", "--expect", "ecos=libtbb12", "passes=libtbb12", "nowhere=libtbb12")
    assert proc.returncode == 1
    assert "test_sample::test_passes was not skipped naming libtbb12 (it ran)" in proc.stderr, proc.stderr
    assert "no test matches 'nowhere': nothing shows that libtbb12 is optional" in proc.stderr, proc.stderr


def test_an_allowed_package_must_be_in_the_list(tmp_path):
    proc = _check(_report(tmp_path), "--allow", "gcc")
    assert proc.returncode == 1 and "--allow gcc: not in tests/system_packages.py's DEBIAN_PACKAGES" in proc.stderr


def test_a_failure_fails_the_check(tmp_path):
    report = tmp_path / "report.xml"
    report.write_text('<testsuites><testsuite><testcase classname="t" name="a"><failure message="boom"/></testcase>'
                      '</testsuite></testsuites>')
    proc = _check(report)
    assert proc.returncode == 1 and "t::a: failure: boom" in proc.stderr, proc.stderr
