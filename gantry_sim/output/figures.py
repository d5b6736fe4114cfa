"""Figures of the reproductions (the paper's Figs. 2-4), as PNG. Needs matplotlib (the
``figures`` extra); every function returns the path written."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["available", "figure_2", "figure_3", "figure_4", "pyplot"]


def available() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def pyplot():
    """matplotlib's pyplot on the Agg backend (files only: no display is needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_2(result, dt: float, path: Path, *, units: str = "mm") -> Path:
    """Fig. 2: X-axis tracking with measurement noise: output and reference; error r - y."""
    plt = pyplot()
    t = np.arange(result.output.size) * dt
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    a.plot(t, result.reference, "k--", lw=1, label="reference r")
    a.plot(t, result.output, "r", lw=0.8, label="output y")
    a.set_ylabel(f"position ({units})")
    a.legend(loc="upper right")
    b.plot(t, -result.error, "b", lw=0.6)
    b.set_ylabel(f"error r - y ({units})")
    b.set_xlabel("time (s)")
    fig.suptitle("Case study 1: X-axis tracking with measurement noise (NMSS RC, exact)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _compare(series: dict, span: slice, path: Path, title: str) -> Path:
    plt = pyplot()
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    styles = {"nmss": ("r", "-", "(1) non-minimal (NMSS)"), "minimal": ("k", "-.", "(2) minimal")}
    for name, result in series.items():
        color, ls, label = styles[name]
        k = np.arange(result.output.size)[span]
        a.plot(k, result.output[span], color=color, ls=ls, lw=1, label=label)
        b.plot(k, result.applied[span], color=color, ls=ls, lw=1, label=label)
    a.set_ylabel("output y")
    a.legend(loc="lower right")
    b.set_ylabel("control u")
    b.set_xlabel("sample k")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_3(series: dict, path: Path) -> Path:
    """Fig. 3: disturbance rejection around the jump of 2 at k = 300, both designs."""
    return _compare(series, slice(280, 360), path, "Case study 2: disturbance rejection")


def figure_4(series: dict, path: Path) -> Path:
    """Fig. 4: reference following from k = 0, both designs."""
    return _compare(series, slice(0, 60), path, "Case study 2: reference following")
