"""Results of long runs, kept bounded: CSV written in chunks, a decimated copy for plots.

A run of a century with outputs every ten minutes has five million rows; nothing here
holds them all. :class:`CsvWriter` appends each chunk of rows to the file as it is
produced, :class:`Decimator` keeps at most a few thousand rows per plotted quantity (the
first row and the rows of the smallest and largest value of each bucket, so the envelope
of a curve survives), and :class:`Progress` shows a line on stderr.

CSV headers carry the unit of each column after an underscore (``time_s``, ``rho_rad``,
``residual_rad``); dimensionless columns (unit vectors, ``mu``, ``regime``) have none.
"""

from __future__ import annotations

import math
import sys
import time as _time
from collections.abc import Iterable, Mapping
from pathlib import Path
from types import TracebackType
from typing import IO

import numpy as np

from ngfmu.units import DAY

PLOT_POINTS = 20_000
"""Buckets of a :class:`Decimator`: at most three rows each are kept for the plots."""

CHUNK_ROWS = 20_000
"""Rows produced (and written) at a time by the streaming runs."""


def column_name(name: str, unit: str | None) -> str:
    """The CSV header of the column ``name`` in ``unit`` (no suffix when dimensionless)."""
    return name if unit in (None, "", "1") else f"{name}_{unit.replace('/', '_per_')}"


class CsvWriter:
    """A CSV file written chunk by chunk: header ``column_name`` of each field, ``%.17g``."""

    def __init__(self, path: str | Path, names: Iterable[str],
                 units: Mapping[str, str | None]) -> None:
        self.path = Path(path)
        self.names = tuple(names)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[str] = self.path.open("w", encoding="ascii", newline="\n")
        self._file.write(",".join(column_name(n, units.get(n)) for n in self.names) + "\n")
        self.rows = 0

    def write(self, chunk: np.ndarray) -> None:
        """Append the rows of the structured array ``chunk``."""
        columns = np.column_stack([chunk[name] for name in self.names])
        np.savetxt(self._file, columns, delimiter=",", fmt="%.17g")
        self.rows += len(chunk)

    def close(self) -> None:
        """Flush and close the file."""
        self._file.close()

    def __enter__(self) -> CsvWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def write_csv(result: np.ndarray, path: str | Path,
              units: Mapping[str, str | None] | None = None) -> Path:
    """Write a whole structured array as CSV (headers with ``units``, see the module)."""
    with CsvWriter(path, result.dtype.names or (), units or {}) as writer:
        for start in range(0, len(result), CHUNK_ROWS):
            writer.write(result[start : start + CHUNK_ROWS])
    return Path(path)


class Decimator:
    """Keep a bounded, plot-worthy subset of a stream of rows.

    The rows are cut into ``buckets`` buckets of equal length (``total`` rows expected);
    of each bucket the first row and the rows where ``key`` is smallest and largest are
    kept, and the last row of the stream always. Fewer rows than ``buckets`` are kept
    whole.
    """

    def __init__(self, total: int, key: str, buckets: int = PLOT_POINTS) -> None:
        self.stride = max(1, math.ceil(total / buckets))
        self.key = key
        self._kept: list[np.ndarray] = []
        self._pending: np.ndarray | None = None
        self.last: np.ndarray | None = None
        self.rows = 0

    def add(self, chunk: np.ndarray) -> None:
        """Take the next rows of the stream."""
        if len(chunk) == 0:
            return
        self.last = chunk[-1:].copy()
        self.rows += len(chunk)
        if self._pending is not None:
            chunk = np.concatenate([self._pending, chunk])
        whole = len(chunk) // self.stride * self.stride
        self._pending = chunk[whole:].copy() if whole < len(chunk) else None
        if whole:
            self._kept.append(self._reduce(chunk[:whole]))

    def _reduce(self, rows: np.ndarray) -> np.ndarray:
        if self.stride == 1:
            return rows.copy()
        values = rows[self.key].reshape(-1, self.stride)
        base = np.arange(values.shape[0]) * self.stride
        picks = np.stack([base, base + np.argmin(values, axis=1),
                          base + np.argmax(values, axis=1)], axis=1)
        return rows[np.unique(picks.ravel())]

    def result(self) -> np.ndarray:
        """The rows kept, in order (the last row of the stream included)."""
        parts = list(self._kept)
        if self._pending is not None:
            values = self._pending[self.key]
            parts.append(self._pending[np.unique([0, np.argmin(values), np.argmax(values)])])
        if self.last is not None:
            parts.append(self.last)
        if not parts:
            raise ValueError("no rows were added")
        kept = np.concatenate(parts)
        _, first = np.unique(kept["time"], return_index=True)
        return kept[np.sort(first)]


class Progress:
    """A one-line progress report on stderr, refreshed at most every half second."""

    def __init__(self, label: str, total: float, enabled: bool = True) -> None:
        self.label = label
        self.total = total
        self.enabled = enabled
        self._last = _time.monotonic()
        self._shown = False

    def update(self, t: float) -> None:
        """Report that the run has reached time ``t`` (s)."""
        now = _time.monotonic()
        if not self.enabled or now - self._last < 0.5:
            return
        self._last = now
        self._shown = True
        print(f"\r{self.label}: t = {t / DAY:8.3f} d of {self.total / DAY:g} d "
              f"({100 * t / self.total:5.1f} %)", end="", file=sys.stderr, flush=True)

    def done(self) -> None:
        """Finish the line (only if something was shown)."""
        if self.enabled and self._shown:
            print(f"\r{self.label}: t = {self.total / DAY:8.3f} d of {self.total / DAY:g} d "
                  "(100.0 %)", file=sys.stderr, flush=True)
