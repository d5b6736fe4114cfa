"""Distribution plots of a sweep (matplotlib, the ``figures`` extra): per grid point with more
than one sample, histograms of the last-cycle RMS error of each axis (um); with more than one
grid point, an overview of the same per grid point (box plots)."""

from __future__ import annotations

import math
from pathlib import Path

from matplotlib.figure import Figure  # no pyplot: no backend, no global state

from ..rig.mjcf import AXES

__all__ = ["overview_figure", "write_plots"]

UM = 1e6


def _values(rows: list[dict], name: str) -> list[float]:
    out = []
    for r in rows:
        if r["status"] != "ok":
            continue
        try:
            v = float(r[name])
        except ValueError:
            continue
        if math.isfinite(v):
            out.append(v * UM)
    return out


def _label(values: dict) -> str:
    return ", ".join(f"{k} = {v}" for k, v in values.items()) or "the scenario"


def _tick(point: int, values: dict) -> str:
    """A grid point's values when they are short, else its number."""
    text = ", ".join(str(v) for v in values.values())
    return text if 0 < len(text) <= 16 else str(point)


def write_plots(spec, rows: list[dict], directory: Path) -> list[Path]:
    """Write the plots into ``directory``; returns their paths."""
    directory.mkdir(parents=True, exist_ok=True)
    by_point: dict[int, list[dict]] = {p: [] for p in range(spec.n_points)}
    for r in rows:
        by_point[int(r["case"]) // spec.samples].append(r)
    written = []
    if spec.samples > 1:
        for p, point_rows in by_point.items():
            fig = Figure(figsize=(12, 3.6), layout="constrained")
            axes = fig.subplots(1, len(AXES))
            for ax, a in zip(axes, AXES, strict=True):
                v = _values(point_rows, f"last_cycle_rms_error_{a}")
                if v:
                    ax.hist(v, bins=min(30, max(5, len(v) // 4)), color="tab:blue", alpha=0.8)
                ax.set_xlabel(f"{a.upper()}: last-cycle RMS error (um)")
                ax.set_ylabel("cases")
            ok = sum(r["status"] == "ok" for r in point_rows)
            fig.suptitle(
                f"grid point {p}: {_label(spec.point_values(p))} ({ok} of {len(point_rows)} ok)",
                fontsize=10,
            )
            path = directory / f"point-{p:04d}.png"
            fig.savefig(path, dpi=90)
            written.append(path)
    if spec.n_points > 1:
        path = directory / "overview.png"
        overview_figure(spec, by_point).savefig(path, dpi=90)
        written.append(path)
    return written


def overview_figure(spec, by_point: dict[int, list[dict]]) -> Figure:
    """The box plots of each axis's last-cycle RMS error per grid point (``by_point``: each
    point's rows), the points' labels under the last axis only, the figure wide enough for
    them not to run into each other (about 0.08 in a character at 10 pt)."""
    labels = [_tick(p, spec.point_values(p)) for p in by_point]
    slot = max(0.6, 0.085 * max(map(len, labels)))  # in a grid point
    fig = Figure(figsize=(max(6, slot * spec.n_points + 2), 8), layout="constrained")
    axes = fig.subplots(len(AXES), 1)
    for ax, a in zip(axes, AXES, strict=True):
        data = [_values(by_point[p], f"last_cycle_rms_error_{a}") or [math.nan] for p in by_point]
        ax.boxplot(data, tick_labels=labels)
        ax.set_yscale("log")
        ax.set_ylabel(f"{a.upper()} RMS (um)")
        ax.tick_params(axis="x", labelbottom=ax is axes[-1])
    axes[-1].set_xlabel(", ".join(spec.grid_keys) + " (or the grid point: sweep.json)")
    fig.suptitle("last-cycle RMS error per grid point", fontsize=10)
    return fig
