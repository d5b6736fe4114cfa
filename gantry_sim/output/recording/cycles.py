"""The per-cycle views: each task cycle's error on the ``phase`` timeline (the time since the
cycle's start), the cycle-start markers, each cycle's RMS and peak |error| (um) and its
length (samples) at its end, on the ``time`` and ``cycle`` timelines, and the controller
switches marked there too.

The cycles are the task's: they start where the task's cycles start (every
``samples_per_cycle`` samples, or where the belt's travel passes each part spacing when the
task follows the belt), given to :meth:`CycleLog.append` as sample indices."""

from __future__ import annotations

import math

import numpy as np
import rerun as rr

from .common import (
    BY_CYCLE,
    BY_CYCLE_PEAK,
    BY_CYCLE_RMS,
    COMMAND_BY_CYCLE,
    COMMAND_STYLE,
    CYCLE,
    CYCLE_MARKER,
    MARKER_GREY,
    PHASE,
    STEADY_CYCLES,
    STEADY_FROM_CYCLE,
    SWITCH_MAGENTA,
    TIMELINE,
    cycle_color,
    cycle_entity,
    cycle_logged,
    entity,
    marker,
    packed,
    style,
)


def merge_extent(extents: dict, key, values) -> None:
    """Widen ``extents[key]`` (low, high; from 0, where the markers are) to ``values``."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return
    lo, hi = extents.get(key, (0.0, 0.0))
    extents[key] = (min(lo, float(v.min())), max(hi, float(v.max())))


CYCLE_LENGTH = "cycle_length"  # each cycle's length (samples), at its end
_RMS_BLUE, _PEAK_RED = (31, 119, 180, 255), (214, 39, 40, 255)


class CycleLog:
    """The per-cycle series of one recording.

    ``samples_per_cycle``: the task's nominal cycle (the clock's cycles when no starts are
    given); ``cycles``: the planned number (the colours go from the first to it); ``unit``:
    the error's unit in the names; ``kinds``: each axis's controller kind at the start (the
    cycle series are named with the controller that drove them), or None; ``limits``: each
    axis's drive limits (V), which each cycle's peak |u| is logged against (None: no command
    figures)."""

    def __init__(
        self,
        rec,
        axes,
        *,
        samples_per_cycle: int,
        cycles: int,
        unit: str,
        kinds=None,
        limits: dict[str, tuple[float, float]] | None = None,
    ):
        self._rec = rec
        self.axes = tuple(axes)
        self.N = int(samples_per_cycle)
        self.cycles = cycles
        self.unit = unit
        self.starts: list[int] = [0]
        self._buf = {a: np.array([]) for a in self.axes}  # error since the open cycle's start
        self._ubuf = {a: np.array([]) for a in self.axes}  # |u| since the open cycle's start
        self._limit = {
            a: max(abs(lo), abs(hi))
            for a, (lo, hi) in (limits or {}).items()
            if np.isfinite(lo) and np.isfinite(hi)
        }
        self.extra: set[int] = set()  # cycles logged besides cycle_logged's (a belt step's)
        self.closed = 0  # complete cycles so far
        self.rms: dict[str, list[float]] = {a: [] for a in self.axes}  # per complete cycle
        self.peak: dict[str, list[float]] = {a: [] for a in self.axes}
        self.lengths: list[int] = []
        self._styled: set[tuple[str, int]] = set()
        self._kinds = dict(kinds) if kinds else {}
        self._switches: dict[str, list[tuple[float, str]]] = {a: [] for a in self.axes}
        self._n_switch = 0
        self.steady_extents: dict[tuple[str, str], tuple[float, float]] = {}  # cycle 3 on
        marker(rec, CYCLE_MARKER, "cycle start", MARKER_GREY, "Diamond", 2.5)
        style(rec, CYCLE_LENGTH, "cycle length (samples)", (44, 160, 44, 255), 1.5)
        for a in self.axes:
            for path, name, color in (
                (BY_CYCLE_RMS, f"RMS error ({unit})", _RMS_BLUE),
                (BY_CYCLE_PEAK, f"peak |error| ({unit})", _PEAK_RED),
            ):
                rec.log(
                    entity(a, path),
                    rr.SeriesLines(names=name, colors=packed(color), widths=2.0),
                    rr.SeriesPoints(
                        names=name, colors=packed(color), markers="Circle", marker_sizes=3.0
                    ),
                    static=True,
                )
            if a in self._limit:
                for name, (label, color, width) in COMMAND_STYLE.items():
                    style(rec, entity(a, f"{COMMAND_BY_CYCLE}/{name}"), label, color, width)

    def logged(self, cycle: int) -> bool:
        """Whether cycle ``cycle`` (1-based) has its own error series on the phase timeline:
        :func:`cycle_logged`'s, and those :meth:`log_around` added."""
        return cycle_logged(cycle) or cycle in self.extra

    def log_around(self, k: int) -> None:
        """Log the cycle of sample ``k`` and the next one too (a belt step's: its effect and
        the learning after it), from the starts known so far."""
        c = self.cycle_at(k)
        self.extra.update((c, c + 1))

    def cycle_at(self, k: int) -> int:
        """The (1-based) cycle of sample ``k``, from the starts known so far."""
        return int(np.searchsorted(self.starts, k, side="right"))

    def _name(self, axis: str, c: int) -> str:
        name = f"cycle {c} ({self.unit})"
        kind = self._kind_at(axis, c)
        return f"{name}, {kind}" if kind else name

    def _kind_at(self, axis: str, c: int) -> str:
        """The controller that drove ``axis`` in cycle ``c``: its kind at the cycle's start,
        and each switch within it."""
        kind = self._kinds.get(axis, "")
        start = self.starts[c - 1] if c - 1 < len(self.starts) else None
        end = self.starts[c] if c < len(self.starts) else None
        within = []
        for t_k, new in self._switches[axis]:
            if start is not None and t_k < start:
                kind = new
            elif end is None or t_k < end:
                within.append(new)
        return " -> ".join([kind, *within]) if kind else ""

    def switch(
        self, axis: str, k: int, t: float, change: str, jump: float | None, kind: str = ""
    ) -> None:
        """Mark a controller switch of ``axis`` at sample ``k`` (time ``t``; ``change``, e.g.
        "nmss -> pid", to ``kind``) on the per-cycle views, and name the cycle it falls in
        with the kind."""
        new = kind or ""
        if not self._kinds and not new:
            return
        self._switches[axis].append((k, new))
        self._n_switch += 1
        c = self.cycle_at(k)
        path = entity(axis, f"{BY_CYCLE}/switch_{self._n_switch:02d}")
        label = f"switch {change} at {t:.2f} s (cycle {c})"
        marker(self._rec, path, label, SWITCH_MAGENTA, "Asterisk", 6.0)
        self._rec.send_columns(
            path,
            indexes=[rr.TimeColumn(TIMELINE, duration=[t]), rr.TimeColumn(CYCLE, sequence=[c])],
            columns=rr.Scalars.columns(scalars=[0.0]),
        )
        if (axis, c) in self._styled:  # already named: named again with the switch
            self._style_cycle(axis, c)

    def _style_cycle(self, axis: str, c: int) -> None:
        style(
            self._rec, cycle_entity(axis, c), self._name(axis, c), cycle_color(c, self.cycles), 1.0
        )

    def add_starts(self, k0: int, n: int, starts=None) -> None:
        """The task's cycle starts known at the end of the chunk of ``n`` samples from
        ``k0`` (sample indices; None: every ``samples_per_cycle``)."""
        end = k0 + n
        if starts is None:
            starts = range(((self.starts[-1] // self.N) + 1) * self.N, end + 1, self.N)
        for s in starts:
            if self.starts[-1] < s <= end:
                self.starts.append(int(s))

    def append(
        self, k0: int, t: np.ndarray, errors: dict, dt: float = 0.0, commands: dict | None = None
    ) -> None:
        """One chunk of samples ``k0 ..`` at times ``t`` (its starts given first,
        :meth:`add_starts`): per axis its error (in the logged unit) and, with ``commands``,
        its command u (V)."""
        n = t.size
        end = k0 + n
        S = np.asarray(self.starts)
        k = k0 + np.arange(n)
        idx = np.searchsorted(S, k, side="right") - 1
        cycle = idx + 1
        phase = (k - S[idx]) * dt
        rec = self._rec
        marks = S[(S >= k0) & (S < end)]
        if marks.size:
            rec.send_columns(
                CYCLE_MARKER,
                indexes=[rr.TimeColumn(TIMELINE, duration=t[marks - k0])],
                columns=rr.Scalars.columns(scalars=np.zeros(marks.size)),
            )
        pieces = np.split(np.arange(n), np.flatnonzero(np.diff(cycle)) + 1)
        steady = cycle >= STEADY_FROM_CYCLE
        for a, error in errors.items():
            if steady.any():
                merge_extent(self.steady_extents, (a, "steady"), error[steady])
            for rows in pieces:
                c = int(cycle[rows[0]])
                if not self.logged(c):
                    continue
                if (a, c) not in self._styled:
                    self._styled.add((a, c))
                    self._style_cycle(a, c)
                rec.send_columns(  # on the phase timeline only: the learning tab's
                    cycle_entity(a, c),
                    indexes=[rr.TimeColumn(PHASE, duration=phase[rows])],
                    columns=rr.Scalars.columns(scalars=error[rows]),
                )
        self._close(k0, end, errors, dt, commands or {})

    def _close(self, k0: int, end: int, errors: dict, dt: float, commands: dict) -> None:
        """The RMS, peak and length of each cycle completed by the chunk, at its end."""
        S = self.starts
        bounds = [(S[i], S[i + 1]) for i in range(self.closed, len(S) - 1) if S[i + 1] <= end]
        base = S[self.closed]  # the buffers' first sample
        for a, error in errors.items():
            self._buf[a] = np.concatenate((self._buf[a], error))
        for a, u in commands.items():
            if a in self._limit:
                self._ubuf[a] = np.concatenate((self._ubuf[a], np.abs(np.asarray(u, float))))
        if not bounds:
            return
        first = self.closed + 1
        numbers = np.arange(first, first + len(bounds))
        ends = np.array([b for _, b in bounds])
        index = [
            rr.TimeColumn(TIMELINE, duration=ends * dt),
            rr.TimeColumn(CYCLE, sequence=numbers),
        ]
        for a in errors:
            buf = self._buf[a]
            rms = np.array([np.sqrt(np.mean(buf[s - base : e - base] ** 2)) for s, e in bounds])
            peak = np.array([np.max(np.abs(buf[s - base : e - base])) for s, e in bounds])
            self.rms[a] += rms.tolist()
            self.peak[a] += peak.tolist()
            self._buf[a] = buf[ends[-1] - base :]
            for path, values in ((BY_CYCLE_RMS, rms), (BY_CYCLE_PEAK, peak)):
                self._rec.send_columns(
                    entity(a, path), indexes=index, columns=rr.Scalars.columns(scalars=values)
                )
            u = self._ubuf[a]
            if a in self._limit and u.size >= ends[-1] - base:
                figures = {
                    "peak": [float(np.max(u[s - base : e - base], initial=0.0)) for s, e in bounds],
                    "limit": [self._limit[a]] * len(bounds),
                }
                for name, values in figures.items():
                    self._rec.send_columns(
                        entity(a, f"{COMMAND_BY_CYCLE}/{name}"),
                        indexes=index,
                        columns=rr.Scalars.columns(scalars=values),
                    )
                self._ubuf[a] = u[ends[-1] - base :]
        lengths = [e - s for s, e in bounds]
        self.lengths += lengths
        self._rec.send_columns(
            CYCLE_LENGTH, indexes=index, columns=rr.Scalars.columns(scalars=lengths)
        )
        self.closed += len(bounds)

    def extents(self) -> dict:
        """Per axis the views' y ranges, each on the steady level, so that it fills the view
        (what leaves it, the learning transient at the start of cycle 3 or a belt step's,
        the whole-run view above it shows): the per-cycle figures' (``per_cycle``), from 0
        to the largest peak of the last :data:`STEADY_CYCLES` complete cycles from cycle
        :data:`STEADY_FROM_CYCLE` on; the steady error's (``steady``), +- that peak, or the
        error's whole range from that cycle on before such a cycle is complete."""
        out = dict(self.steady_extents)
        k = STEADY_FROM_CYCLE - 1
        for a in self.axes:
            if len(self.peak[a]) > k:
                last = [p for p in self.peak[a][k:][-STEADY_CYCLES:] if math.isfinite(p)]
                if last and max(last) > 0:
                    out[(a, "steady")] = (-max(last), max(last))
                    out[(a, "per_cycle")] = (0.0, max(last))
        return out

    def command_limit(self, axis: str) -> float | None:
        """The drive limit ``axis``'s per-cycle peak |u| is held against (V), or None."""
        return self._limit.get(axis)

    def figures(self) -> dict:
        """Per axis the last complete cycle's RMS, the steady RMS (over the last
        :data:`STEADY_CYCLES` complete cycles, weighted by their lengths) and the peak, in
        the logged unit (None without a complete cycle)."""
        out = {}
        n = min(STEADY_CYCLES, self.closed)
        w = np.asarray(self.lengths[-n:], dtype=float) if n else np.array([])
        for a in self.axes:
            r = np.asarray(self.rms[a][-n:]) if n else np.array([])
            out[a] = {
                "last_cycle_rms_um": self.rms[a][-1] if self.rms[a] else None,
                "steady_rms_um": float(np.sqrt(np.sum(w * r**2) / np.sum(w))) if n else None,
                "peak_um": max(self.peak[a]) if self.peak[a] else None,
            }
        return out
