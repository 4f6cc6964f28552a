"""Recorder: one preallocated row per communication point, returned as a numpy structured array
like fmpy's simulate_fmu result (a 'time' field plus 'component.variable' fields)."""
import numpy as np


class Recorder:
    def __init__(self, columns, n_rows: int):
        self.columns = ["time"] + list(columns)
        self.rows = np.full((n_rows, len(self.columns)), np.nan)
        self.count = 0

    def record(self, k: int, t: float, *blocks) -> None:
        """Row k: time t (s), then the blocks of values in column order."""
        row = self.rows[k]
        row[0] = t
        if len(blocks) == 1:  # the stepping loop's case: every value in one array
            row[1:] = blocks[0]
        else:
            start = 1
            for block in blocks:
                end = start + len(block)
                row[start:end] = block
                start = end
        self.count = k + 1

    def result(self) -> np.ndarray:
        """The rows recorded so far as a structured array (float64 fields)."""
        out = np.empty(self.count, dtype=[(name, np.float64) for name in self.columns])
        for j, name in enumerate(self.columns):
            out[name] = self.rows[: self.count, j]
        return out
