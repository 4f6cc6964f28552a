"""Ctrl-C during a run (docs/orchestrator.md, "Ctrl-C"): a real SIGINT sent to a `hydroarm
simulate` process while it steps. The run stops between two steps and says where, keeps the rows
recorded up to there (marked incomplete), and the command exits 130; pythonfmu never sees a
KeyboardInterrupt inside an FMU. Also: the handler is the loop's only, and it is put back."""
import csv
import json
import os
import pty
import select
import signal
import subprocess
import sys
import time

import pytest

from orchestrator.core.interrupt import InterruptFlag

LONG_STOP_TIME_S = 600.0  # far longer than the test waits: the run is still stepping when SIGINT comes
WAIT_FOR_STEPPING_S = 120.0  # a generous bound on a loaded machine; the run itself needs ~1 s to show progress


def _start_simulate(fmu_dir, scenarios_dir, out_dir):
    """`hydroarm simulate` with stderr on a pseudo-terminal: its progress bar, which appears once the
    stepping loop has run for 1 s, tells the test that the loop is running."""
    controller, terminal = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "simulate", str(scenarios_dir / "sine.toml"),
                             "--fmu-dir", str(fmu_dir), "--stop-time", str(LONG_STOP_TIME_S), "--out", str(out_dir)],
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=terminal)
    os.close(terminal)
    return proc, controller


def _read_terminal(fd, until: str, timeout_s: float) -> str:
    text, deadline = "", time.monotonic() + timeout_s
    while until not in text and time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 0.5)
        if ready:
            try:
                chunk = os.read(fd, 4096)
            except OSError:  # the process closed the terminal
                break
            if not chunk:
                break
            text += chunk.decode(errors="replace")
    return text


def test_sigint_stops_simulate_between_steps_keeps_the_rows_and_exits_130(fmu_dir, scenarios_dir, tmp_path):
    out_dir = tmp_path / "run"
    proc, terminal = _start_simulate(fmu_dir, scenarios_dir, out_dir)
    try:
        shown = _read_terminal(terminal, "%", WAIT_FOR_STEPPING_S)
        assert "%" in shown, f"no progress bar from the stepping loop:\n{shown}"
        proc.send_signal(signal.SIGINT)
        stdout, _ = proc.communicate(timeout=120)
        stderr = shown + _read_terminal(terminal, "\x00", 5.0)  # the rest, up to the terminal's close
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(terminal)
    assert proc.returncode == 130, f"exit {proc.returncode}\n{stdout.decode()}\n{stderr}"
    assert "Fatal" not in stderr and "KeyboardInterrupt" not in stderr and "Traceback" not in stderr, stderr
    line = next((ln for ln in stderr.splitlines() if "interrupted at t = " in ln), None)
    assert line is not None, stderr
    assert line.strip().startswith("hydroarm simulate: interrupted at t = "), line
    t_stop = float(line.split("interrupted at t = ")[1].split(" s")[0])
    assert 0.0 < t_stop < LONG_STOP_TIME_S
    assert str(out_dir) in line and "INCOMPLETE" in line

    # The rows up to the interrupted step, no more, are in the run folder, marked incomplete.
    assert (out_dir / "INCOMPLETE").read_text().startswith(f"interrupted at t = {line.split('interrupted at t = ')[1].split(' s')[0]} s")
    with open(out_dir / "results.csv") as handle:
        rows = list(csv.DictReader(handle))
    times = [float(r["time"]) for r in rows]
    assert times[0] == 0.0 and times[-1] == pytest.approx(t_stop, abs=5e-7)
    assert len(rows) == round(t_stop / 0.005) + 1  # every step up to t_stop, recorded once
    metrics = json.loads((out_dir / "metrics.json").read_text())
    manifest = json.loads((out_dir / "manifest.json").read_text())
    assert metrics["complete"] is False and manifest["complete"] is False
    assert manifest["message"].startswith("interrupted at t = ")
    assert (out_dir / "tracking_error.png").is_file()


def test_the_flag_replaces_the_handler_only_while_installed_and_respects_an_ignored_sigint():
    before = signal.getsignal(signal.SIGINT)
    flag = InterruptFlag().install()
    try:
        assert signal.getsignal(signal.SIGINT) is not before
        os.kill(os.getpid(), signal.SIGINT)  # would raise KeyboardInterrupt with Python's handler
        time.sleep(0.01)
        assert flag.requested
    finally:
        flag.restore()
    assert signal.getsignal(signal.SIGINT) is before

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        ignored = InterruptFlag().install()
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        ignored.restore()
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


def test_a_flag_installed_twice_puts_the_first_handler_back():
    """The stepping loop installs the caller's flag, then the write's deferral installs it again
    (results.run_into_folder): one restore puts back the handler from before the first."""
    before = signal.getsignal(signal.SIGINT)
    flag = InterruptFlag().install()
    flag.install()
    flag.restore()
    assert signal.getsignal(signal.SIGINT) is before
    flag.restore()  # a second restore changes nothing
    assert signal.getsignal(signal.SIGINT) is before
