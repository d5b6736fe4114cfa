"""Figures of ``gantry-sim analyze``, as PNG: one per quantity, one column per loop analysed.
Needs matplotlib (the ``figures`` extra).

Each function takes the loops' analyses (:class:`gantry_sim.runs.analysis.AxisAnalysis`:
``axis``, ``freq_hz``, ``shapes`` by plant, ``"model"`` and, for a gantry axis, ``"mjcf"``,
each with the complex responses ``G``, ``L``, ``S``, ``T``, ``PS``, ``CS``; ``harmonic_hz``,
``bands`` and the JSON ``report``) and the file to write, and returns the path written.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import available, pyplot

__all__ = [
    "available",
    "harmonics_figure",
    "margins_figure",
    "noise_figure",
    "response_figure",
    "robust_stability_figure",
]

_STYLE = {"model": ("C0", "-", "design model"), "mjcf": ("C3", "--", "MJCF linearization")}


def _db(x):
    with np.errstate(divide="ignore", invalid="ignore"):
        return 20 * np.log10(np.abs(x))


def _columns(n: int, rows: int = 1, height: float = 3.2):
    plt = pyplot()
    fig, ax = plt.subplots(rows, n, figsize=(4.6 * n, height * rows), squeeze=False)
    return plt, fig, ax


def _mark_harmonics(ax, result) -> None:
    for f in result.harmonic_hz:
        ax.axvline(f, color="0.85", lw=0.6, zorder=0)


def _light(fig) -> None:
    """Log axes without minor ticks and with plain tick labels (0.01, 0.1, 1): matplotlib's
    minor ticks and mathtext labels were most of a figure's cost."""
    from matplotlib.ticker import LogFormatter, LogLocator, NullLocator

    for ax in fig.axes:
        if ax.get_xscale() == "log":  # frequency: decades
            ax.xaxis.set_minor_locator(NullLocator())
            ax.xaxis.set_major_formatter(LogFormatter(labelOnlyBase=True))
        if ax.get_yscale() == "log":  # 1, 2, 5 per decade: a narrow range keeps labels
            ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            ax.yaxis.set_minor_locator(NullLocator())
            ax.yaxis.set_major_formatter(LogFormatter(labelOnlyBase=False))


def _save(plt, fig, path: Path, title: str) -> Path:
    _light(fig)
    fig.suptitle(title, fontsize=10)
    # Fixed margins: tight_layout draws every figure once more (most of a figure's cost).
    width, inches = fig.get_size_inches()
    fig.subplots_adjust(
        left=0.8 / width,
        right=1 - 0.15 / width,
        bottom=0.55 / inches,
        top=1 - 0.75 / inches,
        wspace=0.28,
        hspace=0.45,
    )
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def response_figure(results, quantity: str, path: Path, unit: str = "") -> Path:
    """|quantity| in dB against frequency (log) for each loop, on each plant; for L also its
    phase. ``unit`` labels the magnitude's axis (PS: m/V, CS: V/m)."""
    rows = 2 if quantity == "L" else 1
    plt, fig, axes = _columns(len(results), rows)
    for j, r in enumerate(results):
        ax = axes[0, j]
        for plant, shapes in r.shapes.items():
            color, ls, label = _STYLE[plant]
            y = getattr(shapes, quantity)
            keep = np.isfinite(y)
            ax.semilogx(r.freq_hz[keep], _db(y[keep]), color=color, ls=ls, lw=1, label=label)
            if rows == 2:
                phase = np.degrees(np.angle(y[keep]))
                axes[1, j].semilogx(r.freq_hz[keep], phase, color=color, ls=ls, lw=1)
        _mark_harmonics(ax, r)
        ax.set_title(f"{r.axis}: |{quantity}|")
        ax.set_ylabel(f"dB{f' ({unit})' if unit else ''}")
        ax.grid(True, lw=0.3)
        if rows == 2:
            axes[1, j].set_ylabel("phase (deg)")
            axes[1, j].grid(True, lw=0.3)
            axes[1, j].set_xlabel("frequency (Hz)")
        else:
            ax.set_xlabel("frequency (Hz)")
        if quantity != "L":  # at the harmonics S vanishes: rounding, -300 dB, not shown
            lo, hi = ax.get_ylim()
            ax.set_ylim(max(lo, hi - 100.0), hi)
        if quantity == "L":  # |L| is infinite at the internal model's frequencies
            lo, hi = ax.get_ylim()
            ax.set_ylim(lo, min(hi, 100))
            axes[1, j].set_ylim(-185, 185)
            axes[1, j].set_yticks([-180, -90, 0, 90, 180])
        ax.legend(fontsize=7, loc="best")
    return _save(plt, fig, path, f"{quantity} (e = y - r, L = -C G; grey: harmonics)")


def margins_figure(results, path: Path) -> Path:
    """Nyquist plot of L near -1, the modulus-margin circle around -1 and the unit circle."""
    plt, fig, axes = _columns(len(results), height=4.4)
    t = np.linspace(0, 2 * np.pi, 400)
    for j, r in enumerate(results):
        ax = axes[0, j]
        for plant, shapes in r.shapes.items():
            color, ls, label = _STYLE[plant]
            # Broken where |L| is large (near the internal model's poles, where L circles
            # at infinity): no chords across the plot.
            L = np.where(np.abs(shapes.L) < 20, shapes.L, np.nan)
            ax.plot(L.real, L.imag, color=color, ls=ls, lw=1, label=label)
        m = r.report["margins"]
        mm = m["modulus_margin"]
        ax.plot(-1 + mm * np.cos(t), mm * np.sin(t), "k:", lw=0.8, label=f"modulus margin {mm:.3f}")
        ax.plot(np.cos(t), np.sin(t), color="0.7", lw=0.5)
        ax.plot([-1], [0], "k+", ms=10)
        ax.set_xlim(-3, 1.5)
        ax.set_ylim(-2.5, 2.5)
        ax.set_aspect("equal")
        gm, pm = m["gain_margin_db"], m["phase_margin_deg"]
        gm_text = "inf" if gm is None else f"{gm:.1f} dB"
        pm_text = "inf" if pm is None else f"{pm:.1f} deg"
        ax.set_title(f"{r.axis}: GM {gm_text}, PM {pm_text}", fontsize=9)
        ax.set_xlabel("Re L")
        ax.set_ylabel("Im L")
        ax.legend(fontsize=7, loc="lower left")
        ax.grid(True, lw=0.3)
    return _save(plt, fig, path, "L = -C G near the critical point -1")


def harmonics_figure(results, path: Path) -> Path:
    """Per harmonic: the notch width (relative period error at which |S| reaches -20 dB) and
    the predicted learning factor per cycle, the dominant pole's and the notch's own."""
    plt, fig, axes = _columns(len(results), rows=2)
    for j, r in enumerate(results):
        items = r.report["harmonics"]
        h = np.array([i["h"] for i in items])
        width = np.array([np.nan if i["notch_width"] is None else i["notch_width"] for i in items])
        # A factor below 1e-12 (the error gone within a cycle) is drawn at 1e-12.
        lf = np.maximum([i["learning_factor"] for i in items], 1e-12)
        own = np.maximum([i["own_factor"] for i in items], 1e-12)
        a, b = axes[0, j], axes[1, j]
        if h.size:
            a.bar(h, 100 * np.nan_to_num(width), color="C0")
            for k in np.flatnonzero(np.isnan(width)):
                a.annotate("> 50 %", (h[k], 0), ha="center", va="bottom", fontsize=6, rotation=90)
            b.semilogy(h, lf, "o-", color="C3", label="learning factor (dominant pole)")
            b.semilogy(h, own, "s--", color="C0", ms=4, label="the notch's own pole")
            b.legend(fontsize=7)
        a.set_title(f"{r.axis}: notch width to -20 dB")
        a.set_ylabel("period error (%)")
        b.set_ylabel("error left per cycle")
        b.set_xlabel("harmonic h")
        a.grid(True, lw=0.3)
        b.grid(True, lw=0.3)
    return _save(plt, fig, path, "Harmonics: belt-speed tolerance and learning per cycle")


def noise_figure(results, path: Path) -> Path:
    """|T|^2 against frequency (linear, to the highest harmonic's band and beyond) with each
    harmonic's band and its share of the noise power."""
    plt, fig, axes = _columns(len(results))
    for j, r in enumerate(results):
        ax = axes[0, j]
        for plant, shapes in r.shapes.items():
            color, ls, label = _STYLE[plant]
            ax.loglog(r.freq_hz, np.abs(shapes.T) ** 2, color=color, ls=ls, lw=1, label=label)
        for (lo, hi), item in zip(r.bands, r.report["harmonics"], strict=False):
            ax.axvspan(lo, hi, color="C2" if item["h"] % 2 else "C1", alpha=0.12, lw=0)
        gain = r.report["noise_gain"]["rms_gain"]
        shares = [i["noise_share"] or 0.0 for i in r.report["harmonics"]]
        text = "inf" if gain is None else f"{gain:.3f}"
        ax.set_title(
            f"{r.axis}: noise gain {text}, harmonics' bands {100 * sum(shares):.1f} %",
            fontsize=9,
        )
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("|T|^2")
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7)
    return _save(plt, fig, path, "Sensor noise to true position: |T|^2 and the harmonics' bands")


def robust_stability_figure(results, path: Path) -> Path:
    """|Delta| (the MJCF linearization's multiplicative error against the model) and 1/|T|:
    the small-gain test holds where |Delta| stays below 1/|T|."""
    plt, fig, axes = _columns(len(results))
    for j, r in enumerate(results):
        ax = axes[0, j]
        model = r.shapes["model"]
        ax.loglog(r.freq_hz, 1 / np.abs(model.T), color="C0", lw=1, label="1 / |T|")
        if "mjcf" in r.shapes:
            delta = (r.shapes["mjcf"].G - model.G) / model.G
            ax.loglog(r.freq_hz, np.abs(delta), color="C3", lw=1, label="|Delta|")
            margin = r.report["robust_stability"]["margin"]
            ax.set_title(f"{r.axis}: margin min 1/|Delta T| = {margin:.3g}", fontsize=9)
        else:
            ax.set_title(f"{r.axis}: no second model; 1/|T| only", fontsize=9)
        tol = r.report["robust_stability"]["uniform_tolerance"]
        ax.axhline(tol, color="k", ls=":", lw=0.8, label=f"1 / max |T| = {tol:.3f}")
        ax.set_xlabel("frequency (Hz)")
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7)
    return _save(plt, fig, path, "Robust stability: multiplicative model error against 1/|T|")
