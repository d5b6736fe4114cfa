"""The time series of each axis (positions, error, command and applied, saturated samples,
the disturbance estimate) and the belt's, chunk by chunk, with their static styles."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import rerun as rr

from .blueprint import VIEW_FIELDS
from .common import (
    BELT_SERIES,
    DRIVE_LIMITS,
    NAMES,
    SATURATED,
    SCALE,
    SERIES,
    STYLE,
    TIMELINE,
    axis_units,
    entity,
    marker,
    packed,
    style,
)
from .cycles import merge_extent

_VIEW_OF = {f: view for view, fields in VIEW_FIELDS.items() for f in fields}
# Series whose style goes with their first row, not in a static chunk of their own: the
# error, whose rows are whole cycles (what a killed run's partial recording is checked by).
_ROW_STYLED = ("error",)


class SeriesLog:
    """The axes' and the belt's series of one recording (``scaled``: a gantry's, in mm, um
    and V; else a plant's own units)."""

    def __init__(self, rec, axes, limits: dict[str, tuple[float, float]], scaled: bool) -> None:
        self._rec = rec
        self.axes = tuple(axes)
        self.limits = limits
        self._units = axis_units(scaled)
        self._scale = SCALE if scaled else dict.fromkeys(SCALE, 1.0)
        self._row_styled: set[tuple[str, str]] = set()
        self._saturated_styled: set[str] = set()
        self.belt_styled = False
        self.belt_extent: dict[str, list[float]] = {}  # speed (mm/s), period (samples)
        self.extents: dict[tuple[str, str], tuple[float, float]] = {}  # (axis, view) -> range
        self._styles()

    def _styles(self) -> None:
        rec, units = self._rec, self._units
        for a in self.axes:
            for field, name in SERIES.items():
                if field in _ROW_STYLED:
                    continue
                color, width = STYLE[field]
                options = {"interpolation_mode": "StepAfter"} if field == "applied" else {}
                style(
                    rec,
                    entity(a, name),
                    f"{NAMES[field]} ({units[field]})",
                    color,
                    width,
                    **options,
                )
            lo, hi = self.limits[a]
            if np.isfinite(lo) or np.isfinite(hi):
                rec.log(
                    entity(a, DRIVE_LIMITS),
                    rr.Scalars([lo, hi]),
                    rr.SeriesLines(
                        names=["lower drive limit (V)", "upper drive limit (V)"],
                        colors=[(120, 120, 120, 255)] * 2,
                    ),
                    static=True,
                )

    def append(self, t: np.ndarray, series_by_axis) -> dict[str, np.ndarray]:
        """Log one chunk of each axis's series; returns each axis's error as logged."""
        rec, scale, n = self._rec, self._scale, t.size
        time = rr.TimeColumn(TIMELINE, duration=t)
        errors = {}
        for a, series in series_by_axis.items():
            for field, name in SERIES.items():
                values = np.asarray(getattr(series, field), dtype=float)
                if scale[field] != 1.0:
                    values = values * scale[field]
                if field == "error":
                    errors[a] = values
                merge_extent(self.extents, (a, _VIEW_OF[field]), values)
                if field == "disturbance_estimate":
                    present = estimated(series, values)
                    if not present.all():
                        if present.any():
                            rec.send_columns(
                                entity(a, name),
                                indexes=[rr.TimeColumn(TIMELINE, duration=t[present])],
                                columns=rr.Scalars.columns(scalars=values[present]),
                            )
                        continue
                if field in _ROW_STYLED and (a, field) not in self._row_styled:
                    # The style with the first row only: the viewer carries it forward.
                    self._row_styled.add((a, field))
                    color, width = STYLE[field]
                    rec.send_columns(
                        entity(a, name),
                        indexes=[rr.TimeColumn(TIMELINE, duration=t[:1])],
                        columns=[
                            *rr.Scalars.columns(scalars=values[:1]),
                            *rr.SeriesLines.columns(
                                names=[f"{NAMES[field]} ({self._units[field]})"],
                                colors=packed(color),
                                widths=[width],
                            ),
                        ],
                    )
                    if n > 1:
                        rec.send_columns(
                            entity(a, name),
                            indexes=[rr.TimeColumn(TIMELINE, duration=t[1:])],
                            columns=rr.Scalars.columns(scalars=values[1:]),
                        )
                    continue
                rec.send_columns(
                    entity(a, name), indexes=[time], columns=rr.Scalars.columns(scalars=values)
                )
            self._saturated(a, t, series, n)
        return errors

    def _saturated(self, a: str, t, series, n: int) -> None:
        saturated = np.asarray(getattr(series, "saturated", np.zeros(n, bool)), dtype=bool)
        if not saturated.any():
            return
        if a not in self._saturated_styled:  # styled once, when the first one comes
            self._saturated_styled.add(a)
            marker(
                self._rec,
                entity(a, SATURATED),
                "saturated sample (V)",
                (214, 39, 40, 255),
                "Cross",
                3.0,
            )
        self._rec.send_columns(
            entity(a, SATURATED),
            indexes=[rr.TimeColumn(TIMELINE, duration=t[saturated])],
            columns=rr.Scalars.columns(scalars=np.asarray(series.applied, dtype=float)[saturated]),
        )

    def belt(self, t, belt: Mapping) -> None:
        """The belt's speed and measured speed (mm/s) and the cycle's period (samples)."""
        if not self.belt_styled:
            self.belt_styled = True
            for path, name, color, width in BELT_SERIES.values():
                style(self._rec, path, name, color, width)
        time = rr.TimeColumn(TIMELINE, duration=t)
        for key, (path, _, _, _) in BELT_SERIES.items():
            values = np.asarray(belt[key], dtype=float) * (1e3 if key != "period" else 1.0)
            if values.size and np.all(np.isfinite(values)):
                e = self.belt_extent.setdefault("speed" if key != "period" else "period", [])
                e[:] = [min([*e[:1], float(values.min())]), max([*e[1:], float(values.max())])]
            self._rec.send_columns(path, indexes=[time], columns=rr.Scalars.columns(scalars=values))


def estimated(series, estimate: np.ndarray) -> np.ndarray:
    """The samples whose controller has a disturbance estimate: not those with mu^ = 0 and
    u~ = u (a controller without one, e.g. a PID)."""
    u_tilde = getattr(series, "u_tilde", None)
    if u_tilde is None:
        return np.ones(estimate.size, dtype=bool)
    none = (estimate == 0.0) & (np.asarray(u_tilde) == np.asarray(series.command))
    return ~none
