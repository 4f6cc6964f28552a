"""A terminal progress bar on stderr that appears only once a task has run for a while."""
import sys
import time


class ProgressBar:
    def __init__(self, label: str, delay_s: float = 1.0, stream=None, enabled: bool = True):
        self.label = label
        self.delay = delay_s
        self.stream = stream or sys.stderr
        self.enabled = enabled and getattr(self.stream, "isatty", lambda: False)()
        self.started = time.monotonic()
        self.shown = False

    def __call__(self, done: int, total: int, extra: str = "") -> None:
        if not self.enabled:
            return
        elapsed = time.monotonic() - self.started
        if elapsed < self.delay and done < total:
            return
        if not self.shown and done >= total:
            return
        self.shown = True
        frac = done / total if total else 1.0
        width = 30
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        rate = done / elapsed if elapsed > 0 else 0.0
        self.stream.write(f"\r{self.label} [{bar}] {100 * frac:5.1f}% {rate:8.1f}/s {extra}")
        if done >= total:
            self.stream.write("\n")
        self.stream.flush()
