"""Ctrl-C during a run: a SIGINT handler that only raises a flag, which the stepping loop reads
once per communication step, so that the run stops between two FMU calls.

Python runs a signal handler in the main thread at the next bytecode, which during a run is as
likely as not inside an FMU's own Python code (pythonfmu slaves run in this interpreter): a
KeyboardInterrupt raised there becomes pythonfmu's "Fatal py exception encountered: [doStep]
PyObject_CallMethod KeyboardInterrupt()" and an fmi2Fatal. A flag raised there harms nothing.

The same flag holds Ctrl-C back from the run's last step until its folder is written
(interrupts_deferred, given the flag of the stepping loop, which leaves it installed: the FMUs'
release, the metrics and the write): the folder is finished first, then the interrupt goes on,
saying what was kept.
"""
import signal
import threading
from contextlib import contextmanager


class InterruptFlag:
    """While installed (main thread only), SIGINT sets `requested` instead of raising
    KeyboardInterrupt; restore() puts the previous handler back. Elsewhere (a worker thread,
    or a caller that ignores SIGINT) install() changes nothing and `requested` stays False."""

    def __init__(self):
        self.requested = False
        self._installed = False
        self._previous = None  # the handler to put back (None too where C set it: SIG_DFL then)

    def _handler(self, signum, frame):
        self.requested = True

    def install(self) -> "InterruptFlag":
        """Install the handler (again: nothing changes while it is installed)."""
        if not self._installed and threading.current_thread() is threading.main_thread():
            if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:  # who ignores Ctrl-C keeps ignoring it
                self._previous = signal.signal(signal.SIGINT, self._handler)
                self._installed = True
        return self

    def restore(self) -> None:
        if self._installed:
            signal.signal(signal.SIGINT, signal.SIG_DFL if self._previous is None else self._previous)
            self._installed, self._previous = False, None


@contextmanager
def interrupts_deferred(kept: str, flag: InterruptFlag = None):
    """Inside, Ctrl-C (SIGINT, main thread) is held back; if one came, KeyboardInterrupt is
    raised once the block has ended normally, its message saying the block finished and `kept`
    (what the block kept, e.g. the run folder's path). flag: one already installed (the
    stepping loop's, held since the run's last step), taken over with the Ctrl-C it holds and
    restored at the end; else a new one."""
    flag = (flag or InterruptFlag()).install()
    try:
        yield flag
    finally:
        flag.restore()
    if flag.requested:
        raise KeyboardInterrupt(f"interrupted after the run's last step: its results were finished first, {kept}")
