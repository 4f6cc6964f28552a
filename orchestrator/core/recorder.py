"""Recorder: one preallocated row per communication point, returned as a numpy structured array
like fmpy's simulate_fmu result (a 'time' field plus 'component.variable' fields)."""
import numpy as np


class Recorder:
    def __init__(self, columns, n_rows: int):
        self.columns = ["time"] + list(columns)
        self.rows = np.full((n_rows, len(self.columns)), np.nan)
        self.count = 0

    def record(self, k: int, row) -> None:
        """Row k: the values in column order, time (s) first (an array of len(columns))."""
        self.rows[k] = row
        self.count = k + 1

    def result(self) -> np.ndarray:
        """The rows recorded so far as a structured array (float64 fields)."""
        out = np.empty(self.count, dtype=[(name, np.float64) for name in self.columns])
        for j, name in enumerate(self.columns):
            out[name] = self.rows[: self.count, j]
        return out
