"""A run's per-axis figures computed in one pass, as the run streams
(:class:`RunStatistics`, a sink of :func:`gantry_sim.rig.engine.run_env`): what a summary
(:func:`gantry_sim.output.summary.axis_figures`) and a sweep's row report, with memory that
does not grow with the run's length.

What is kept per axis: the open cycle's tracking error (the samples since the last of the
task's cycle starts), each complete cycle's RMS, sum of squares and length, the largest absolute
error and command and the number of saturated samples. The figures:

- each cycle's RMS and the largest values are computed from the same samples in the same order
  as from the whole series, so they have the same bits;
- an RMS over several cycles (the whole run's, the steady one over the last complete cycles)
  is the square root of the mean of the squares, the squares summed cycle by cycle (numpy's
  pairwise sum within a cycle, the cycles' sums then added exactly with :func:`math.fsum`);
  one pairwise sum over the whole series may differ from it in the last bit or two (about
  1e-16 relative). Over the same samples the two RMS figures are the same number;
- a value that is not finite makes the figure it enters not finite (None in JSON), as it does
  over the whole series.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..rig.engine import Chunk, Sink
from ..rig.env import AxisSample
from ..rig.mjcf import AXES
from .summary import STEADY_CYCLES, finite_or_none

__all__ = ["AxisStatistics", "CycleFigures", "RunStatistics"]

_FIELDS = AxisSample._fields
_POSITION = _FIELDS.index("position")
_REFERENCE = _FIELDS.index("reference")
_COMMAND = _FIELDS.index("command")
_SATURATED = _FIELDS.index("saturated")


def _peak(current: float, values: np.ndarray) -> float:
    """The running maximum of ``current`` and ``values`` (absolute values), NaN once any is."""
    if not values.size or math.isnan(current):
        return current
    with np.errstate(invalid="ignore"):
        v = float(np.max(values))
    return v if math.isnan(v) or v > current else current


def _rms(squares: list[float], samples: int) -> float:
    """The RMS of ``samples`` values whose squares sum, by parts, to ``squares``: the parts
    added exactly (NaN when one is not finite)."""
    if not all(map(math.isfinite, squares)):
        return math.nan if any(map(math.isnan, squares)) else math.inf
    return math.sqrt(math.fsum(squares) / samples)


class CycleFigures(NamedTuple):
    """A complete cycle's figures (a line of ``cycles.jsonl``)."""

    start: int  # its first sample (of the run)
    end: int  # the next cycle's first sample
    rms_error: dict[str, float]  # per axis, the RMS tracking error over the cycle (m)
    max_abs_error: dict[str, float]  # per axis, the largest absolute error in it (m)


class AxisStatistics:
    """One axis's figures, accumulated chunk by chunk (:meth:`add`) over the task's cycles
    (:meth:`close_cycle`)."""

    def __init__(self) -> None:
        self.samples = 0
        self.by_cycle: list[float] = []  # each complete cycle's RMS (m)
        self._squares: list[float] = []  # each complete cycle's sum of squares (m^2)
        self._lengths: list[int] = []  # each complete cycle's samples
        self._open: list[np.ndarray] = []  # the open cycle's errors, chunk by chunk
        self.max_abs_error = 0.0
        self.max_abs_command = 0.0
        self.saturated = 0

    def add(self, error: np.ndarray, command: np.ndarray, saturated: np.ndarray) -> None:
        """A chunk's tracking errors (m), commands (V) and saturation flags."""
        self.samples += error.size
        self._open.append(error)
        with np.errstate(over="ignore", invalid="ignore"):
            self.max_abs_error = _peak(self.max_abs_error, np.abs(error))
            self.max_abs_command = _peak(self.max_abs_command, np.abs(command))
        self.saturated += int(np.count_nonzero(saturated))

    def _open_error(self) -> np.ndarray:
        if len(self._open) != 1:
            self._open = [np.concatenate(self._open)] if self._open else [np.empty(0)]
        return self._open[0]

    def close_cycle(self, length: int) -> tuple[float, float]:
        """The open cycle's first ``length`` (>= 1) samples are a complete cycle: its RMS and
        its largest absolute error (m)."""
        e = self._open_error()
        cycle, rest = e[:length], e[length:]
        with np.errstate(over="ignore", invalid="ignore"):
            rms = float(np.sqrt(np.mean(cycle**2)))
            self._squares.append(float(np.sum(cycle**2)))
            peak = float(np.max(np.abs(cycle)))
        self.by_cycle.append(rms)
        self._lengths.append(length)
        self._open = [rest]
        return rms, peak

    def figures(self) -> dict:
        """The summary's figures of the axis
        (:func:`gantry_sim.output.summary.axis_figures`)."""
        if not self.samples:
            return dict.fromkeys(
                ("rms_error", "steady_rms_error", "max_abs_error", "max_abs_command"), None
            ) | {"rms_error_by_cycle": [], "saturated_fraction": None}
        rest = self._open_error()
        with np.errstate(over="ignore", invalid="ignore"):
            if not self.by_cycle:  # the run is the open cycle: its whole series is here
                rms, steady = np.sqrt(np.mean(rest**2)), None
            else:
                rms = _rms([*self._squares, float(np.sum(rest**2))], self.samples)
                last = slice(-STEADY_CYCLES, None)
                steady = finite_or_none(_rms(self._squares[last], sum(self._lengths[last])))
        return {
            "rms_error": finite_or_none(rms),
            "rms_error_by_cycle": [finite_or_none(x) for x in self.by_cycle],
            "steady_rms_error": steady,
            "max_abs_error": finite_or_none(self.max_abs_error),
            "max_abs_command": finite_or_none(self.max_abs_command),
            # the mean of 0s and 1s: their count (exact) over the samples
            "saturated_fraction": self.saturated / self.samples,
        }

    def last_cycle_rms(self) -> float:
        """The last complete cycle's RMS error (m), or the whole run's without one (a sweep's
        ``last_cycle_rms_error``)."""
        if self.by_cycle:
            return self.by_cycle[-1]
        with np.errstate(over="ignore", invalid="ignore"):
            return float(np.sqrt(np.mean(self._open_error() ** 2)))


class RunStatistics(Sink):
    """The per-axis figures of a run, in one pass over its chunks, over the task's cycles
    (the cycle starts the environment reports: every ``samples_per_cycle`` samples, or where
    the belt's travel passed each part spacing)."""

    def __init__(self) -> None:
        self.axes = {a: AxisStatistics() for a in AXES}
        self._start = 0  # the open cycle's first sample
        self.closed: list[CycleFigures] = []  # the cycles the last chunk completed

    def chunk(self, chunk: Chunk) -> None:
        n = chunk.size
        self.closed = []
        if not n:
            return
        for a in AXES:
            rows = chunk.arrays[a]
            self.axes[a].add(
                rows[:, _POSITION] - rows[:, _REFERENCE], rows[:, _COMMAND], rows[:, _SATURATED]
            )
        for end in chunk.cycle_starts:
            if self._start < end <= chunk.end:
                rms, peak = {}, {}
                for a, s in self.axes.items():
                    rms[a], peak[a] = s.close_cycle(end - self._start)
                self.closed.append(CycleFigures(self._start, end, rms, peak))
                self._start = end

    def figures(self) -> dict[str, dict]:
        """Per axis, the summary's figures."""
        return {a: s.figures() for a, s in self.axes.items()}
