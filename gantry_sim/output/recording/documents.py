"""The recording's markdown documents: each axis's controller (logged at the start and when
each design takes effect: a switch, or a belt-following design's new period), the
run-summary document at close, a sweep case's document."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np
import rerun as rr

from controllers import LinearController, PlugInRepetitiveController
from controllers.feedforward import FeedforwardController

from .common import CASE, DESIGN, DRIVES_DOC, SUMMARY, TIMELINE, entity

# The units of a PID's gains (controllers.PIDController.gains: on the position error in m,
# to the command in V), by name; the back-calculation's tracking gain is a plain number.
GAIN_UNITS = {"kp": "V/m", "ki": "V/(m s)", "kd": "V s/m", "derivative_filter": "s"}


def _fmt(values, digits: int = 4) -> str:
    arr = np.atleast_1d(np.asarray(values))
    if np.iscomplexobj(arr):
        return ", ".join(f"{v.real:.{digits}g}{v.imag:+.{digits}g}j" for v in arr.ravel())
    return ", ".join(f"{v:.{digits}g}" for v in arr.ravel())


def _value(v, units: Mapping[str, str] | None = None) -> str:
    """A design value in a line of markdown: numbers to 4 digits, a diagonal matrix as its
    diagonal, a dataclass or dict as its fields (each with its unit from ``units``)."""
    units = units or {}

    def field(name, x) -> str:
        unit = units.get(name.lower())
        return f"{name} {_value(x)}" + (f" {unit}" if unit and unit != "1" else "")

    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return "; ".join(field(f.name, getattr(v, f.name)) for f in dataclasses.fields(v))
    if isinstance(v, Mapping):
        return ", ".join(
            f"{k} = {_value(x)}" + (f" {units[k]}" if k in units else "") for k, x in v.items()
        )
    if isinstance(v, str):
        return v
    if isinstance(v, bool | np.bool_):
        return "on" if v else "off"
    arr = np.asarray(v)
    if arr.dtype == object:
        return str(v)
    if (
        arr.ndim == 2
        and arr.shape[0] == arr.shape[1]
        and np.count_nonzero(arr - np.diag(np.diag(arr))) == 0
    ):
        return f"diag [{_fmt(np.diag(arr))}]"
    if arr.ndim == 0:
        return _fmt(arr)
    return f"[{_fmt(arr)}]"


def _internal_model(im, controller) -> str:
    """An internal model's modes and period: its harmonics (a belt-following controller's,
    whose model holds them as frequencies 2 pi h / N), its period (samples)."""
    h = tuple(getattr(im, "harmonics", ()) or getattr(controller, "harmonics", ()) or ())
    dc = "DC and " if getattr(im, "dc", True) else ""
    modes = (
        f"{dc}harmonics {', '.join(str(int(x)) for x in h)}" if h else dc.strip(" and") or "none"
    )
    period = getattr(im, "period", None) or getattr(controller, "period", None)
    if period is None:
        freqs = getattr(im, "frequencies", ())
        return modes + (f", frequencies {_fmt(freqs)} rad/sample" if len(freqs) else "")
    return f"{modes}, period {_value(period)} samples"


# The margins' frequency grid: 512 points (``gantry-sim design`` uses 4096) find the same
# crossings, each refined by brentq to 1e-13 rad/s, in an eighth of the time (0.2 s a loop).
MARGIN_POINTS = 512
_MARGINS: dict[int, tuple[object, object]] = {}  # id(design) -> (design, its margins' lines)
_FUTURES: dict[int, object] = {}  # id(design) -> the Future of its margins' lines
_DEFER: list[object] = []  # the open writers: while one is, margins are computed aside
_POOL: list = []


def _margin_lines(plant, controller) -> list[str]:
    try:
        from controllers import stability_margins

        m = stability_margins(plant, controller, points=MARGIN_POINTS)
    except Exception as exc:  # a margin that cannot be computed is said so, not fatal
        return [f"**margins**: not computed ({type(exc).__name__}: {exc})"]

    def f(x, unit, digits=3) -> str:
        return "none (infinite)" if x is None else f"{x:.{digits}g} {unit}"

    return [
        f"**gain margin**: {f(m.gain_margin_db, 'dB')} at {f(m.phase_crossover_hz, 'Hz')}: "
        + margin_meaning("gain", m.gain_margin_db),
        f"**phase margin**: {f(m.phase_margin_deg, 'deg')} at {f(m.gain_crossover_hz, 'Hz')}: "
        + margin_meaning("phase", m.phase_margin_deg),
        f"**delay margin**: {f(m.delay_margin_s, 's')}: "
        + margin_meaning("delay", m.delay_margin_s),
        f"**sensitivity peak**: {f(m.sensitivity_peak_db, 'dB')} at "
        f"{f(m.sensitivity_peak_hz, 'Hz')}: "
        + margin_meaning("sensitivity", m.sensitivity_peak_db),
    ]


def margin_meaning(kind: str, value: float | None) -> str:
    """One line on what a margin of the loop L = -C G says (the conventions of
    :class:`controllers.LoopMargins`). ``kind``: ``"gain"`` (dB), ``"phase"`` (deg),
    ``"delay"`` (s) or ``"sensitivity"`` (the sensitivity peak, dB); ``value`` None: the
    figure does not exist (no crossover)."""
    if kind == "gain":
        if value is None:
            return "no phase crossover: no change of the loop's gain alone destabilises it"
        if value < 0:
            return (
                f"negative: the loop is conditionally stable, and lowering its gain by "
                f"{-value:.3g} dB would destabilise it"
            )
        return f"raising the loop's gain by {value:.3g} dB would destabilise it"
    if kind == "phase":
        if value is None:
            return "no gain crossover (|L| = 1): no phase lag alone destabilises the loop"
        return "the extra phase lag at the gain crossover that would destabilise the loop"
    if kind == "delay":
        if value is None:
            return "no gain crossover: no extra delay destabilises the loop"
        return "the extra loop delay that would destabilise it"
    if value is None:
        return "1 + L vanishes on the unit circle: the loop is at its stability limit"
    return (
        f"the most an output disturbance is amplified (x {10 ** (value / 20):.3g}); "
        f"1/peak = {10 ** (-value / 20):.3g} is the modulus margin, the distance from L to -1"
    )


def _token(key: int) -> str:
    return f"<!-- margins {key} -->"


def _margins(controller) -> list[str]:
    """The implemented loop's classical margins (:func:`controllers.stability_margins`, as
    ``gantry-sim design`` gives them), for a controller whose design names its plant model;
    computed once per design. While a recording is being written (:func:`deferring`) they
    are computed on a thread beside the run: the text gets a placeholder that
    :func:`resolve_margins` replaces once they are known."""
    design = getattr(controller, "design", None)
    plant = getattr(design, "plant", None)
    if plant is None or not hasattr(controller, "analysis"):
        return []
    key = id(design)
    cached = _MARGINS.get(key)
    if cached is not None and cached[0] is design:
        return list(cached[1])
    if not _DEFER:
        lines = _margin_lines(plant, controller)
        _MARGINS[key] = (design, lines)
        return lines
    if key not in _FUTURES:
        if not _POOL:
            from concurrent.futures import ThreadPoolExecutor

            _POOL.append(ThreadPoolExecutor(max_workers=1, thread_name_prefix="margins"))

        def run(design=design):
            lines = _margin_lines(plant, controller)
            _MARGINS[key] = (design, lines)
            return lines

        _FUTURES[key] = _POOL[0].submit(run)
    return [_token(key)]


def deferring(writer, on: bool) -> None:
    """Compute the margins aside (``on``) while ``writer`` is open; back when it closes."""
    if on:
        _DEFER.append(writer)
    elif writer in _DEFER:
        _DEFER.remove(writer)


def resolve_margins(text: str, timeout: float | None = None) -> str:
    """``text`` with each margins placeholder replaced by the margins, waiting for them (at
    most ``timeout`` s each; one not known by then says so)."""
    for key, future in list(_FUTURES.items()):
        token = _token(key)
        if token not in text:
            continue
        try:
            lines = future.result(timeout=timeout)
        except Exception as exc:  # a time-out, or the computation's own failure
            lines = [f"**margins**: not computed ({type(exc).__name__})"]
        text = text.replace(token, "\n\n".join(lines))
    return text


def has_pending_margins(text: str) -> bool:
    return "<!-- margins " in text


def _gain_lines(design) -> list[str]:
    """The state feedback and observer gains of an observer-based design with their units:
    the NMSS's K on its state [e(k) .. e(k-n+1) (m), u~(k-1) .. (V)] and its K_ob (from the
    error, m, to the disturbance states, V); the minimal realization's K_p (on the canonical
    states, V) and its observer gain L (from the error, m, to the states, V)."""
    K = getattr(design, "state_feedback_gain", None)
    L = getattr(design, "observer_gain", None)
    lines = []
    if K is not None:
        k = np.asarray(K, dtype=float).ravel()
        plant = getattr(design, "plant", None)
        if hasattr(design, "A_m") and plant is not None:  # the NMSS: u = -K x
            n = len(plant.a)
            parts = [f"[{_fmt(k[:n])}] V/m on e(k) .. e(k-{n - 1})"]
            if k.size > n:
                parts.append(f"[{_fmt(k[n:])}] V/V on u~(k-1) .. u~(k-{k.size - n})")
            lines.append("**state feedback gain K** (u = -K x): " + "; ".join(parts))
        else:
            lines.append(f"**state feedback gain K_p** (u = -K_p x_p^): [{_fmt(k)}] V/V")
    if L is not None:
        label = "observer gain K_ob" if hasattr(design, "A_m") else "observer gain L"
        lines.append(f"**{label}** (error to the states' update): [{_fmt(np.ravel(L))}] V/m")
    return lines


def describe_controller(controller, *, kind: str = "", model: str = "", margins=True) -> str:
    """A markdown description of ``controller`` (any of the project's kinds): its kind, its
    design (gains with their units, poles, the implemented loop's spectral radius and its
    margins, the internal model's period and harmonics, the plant model it was designed
    from) and settings, as far as the controller exposes them."""
    lines = [f"**kind**: `{kind or type(controller).__name__}` ({type(controller).__name__})"]
    if isinstance(controller, FeedforwardController):
        ff = controller.feedforward
        lines.append(
            f"**reference feedforward**: `{ff.kind}` (a preview of {ff.preview} samples of "
            "the reference)"
        )
    elif isinstance(controller, LinearController | PlugInRepetitiveController):
        lines.append("**reference feedforward**: none")  # (a plug-in's is its own)
    if model:
        lines.append(f"**designed from**: the axis's {model} model")
    limits = getattr(controller, "limits", None)
    if limits is not None:
        lines.append(f"**command limits**: {limits.lower:g} to {limits.upper:g} V")
    dt = getattr(controller, "dt", None)
    if dt:
        lines.append(f"**control period**: {dt:g} s")
    design = getattr(controller, "design", None)
    if design is not None:
        plant = getattr(design, "plant", None)
        if plant is not None:
            a, b = getattr(plant, "a", None), getattr(plant, "b", None)
            if a is not None and b is not None:
                lines.append(f"**plant** (q^-1): a = [{_fmt(a, 6)}], b = [{_fmt(b, 6)}]")
        im = getattr(design, "internal_model", None)
        if im is not None:
            lines.append(f"**internal model**: {_internal_model(im, controller)}")
        for name, label in (("variant", "realization"), ("weights", "LQR weights")):
            v = getattr(design, name, None)
            if v is not None:
                lines.append(f"**{label}**: {_value(v)}")
        lines += _gain_lines(design)
        for name, label in (
            ("state_feedback_poles", "state feedback poles"),
            ("observer_poles", "observer poles"),
        ):
            v = getattr(design, name, None)
            if v is not None:
                lines.append(f"**{label}**: {_value(v)}")
    analysis = getattr(controller, "analysis", None)
    if analysis is not None:
        lines.append(f"**implemented closed loop**: spectral radius {analysis.spectral_radius:.6f}")
    if margins:
        lines += _margins(controller)
    gains = getattr(controller, "gains", None)
    if gains is not None:
        lines.append(f"**gains**: {_value(gains, GAIN_UNITS)}")
    for name, label in (
        ("period", "period (samples)"),
        ("gain", "gain"),
        ("lead", "lead (samples)"),
        ("q", "low-pass Q taps"),
    ):
        v = getattr(controller, name, None)
        if isinstance(v, int | float | list | tuple):
            lines.append(f"**{label}**: {_value(v)}")
    inner = getattr(controller, "inner", None)
    if inner is not None and getattr(inner, "gains", None) is not None:
        lines.append(f"**inner PID gains**: {_value(inner.gains, GAIN_UNITS)}")
    anti_windup = getattr(controller, "anti_windup", None)
    if anti_windup is not None:
        lines.append(f"**anti-windup**: {_value(anti_windup)}")
    return "\n\n".join(lines)


def log_document(rec, path: str, t: float | None, text: str) -> None:
    """A markdown document at time ``t`` (static when None)."""
    doc = rr.TextDocument(text.rstrip() + "\n", media_type="text/markdown")
    if t is None:
        rec.log(path, doc, static=True)
        return
    rec.set_time(TIMELINE, duration=t)
    rec.log(path, doc)
    rec.reset_time()


def design_document(axis: str, kind: str, t: float, body: str, *, after: str = "") -> str:
    """The text of ``axis``'s controller document from ``t`` on (``after``: what put it in)."""
    head = f"# axis {axis}: `{kind}`\n\ndriving from t = {t:.2f} s"
    if after:
        head += f", {after}"
    return f"{head}\n\n{body}".rstrip()


def log_design(rec, axis: str, kind: str, t: float, body: str, *, after: str = "") -> str:
    """Log ``axis``'s controller document at ``t``; returns its text."""
    text = design_document(axis, kind, t, body, after=after)
    log_document(rec, entity(axis, DESIGN), t, text)
    return text


def summary_text(figures: Mapping) -> str:
    """The run-summary document: per axis the last cycle's and the steady RMS error (um),
    the task's parts and the controller switches. ``figures``: ``axes`` (axis -> dict with
    ``last_cycle_rms_um``, ``steady_rms_um``, ``steady_cycles``, ``peak_um``), ``cycles``,
    ``parts`` (counts by kind), ``switches`` (texts), ``stopped`` (or None) and, on servo
    drives, ``drives`` (axis -> the run's motor force figures, ``summary.json``'s)."""
    lines = ["# run summary", ""]
    stopped = figures.get("stopped")
    lines.append(
        f"**complete cycles**: {figures.get('cycles', 0)}"
        + (f"; stopped: {stopped}" if stopped else "")
    )
    lines += ["", "**error** (um):", "", *_table(figures.get("axes", {}), SUMMARY_ERROR_COLUMNS)]
    n = figures.get("steady_cycles")
    if n:
        lines += ["", f"steady RMS: over the last {n} complete cycles"]
    parts = figures.get("parts")
    if parts:
        lines += ["", "**parts**: " + ", ".join(f"{k} {v}" for k, v in parts.items())]
    switches = figures.get("switches") or []
    lines += ["", f"**controller switches**: {len(switches) or 'none'}"]
    lines += [f"- {s}" for s in switches]
    drives = figures.get("drives")
    if drives:
        lines += ["", "**motor force**:", ""]
        lines += [*_table(drives, SUMMARY_FORCE_COLUMNS), "", *_table(drives, SUMMARY_USE_COLUMNS)]
    return "\n".join(lines)


def _um(x) -> str:
    """An error in um: 3 digits, or whole um from 1000 on (4027, not 4.03e+03)."""
    if x is None:
        return "-"
    return f"{x:.0f}" if abs(x) >= 1000 else f"{x:.3g}"


def _percent(x) -> str:
    return "-" if x is None else f"{100 * x:.3g} %"


# The run summary's tables, a row per axis and four short columns each, so that they fit
# the per-cycle tab's column at 1920 px: (header, the cell from the axis's figures).
SUMMARY_ERROR_COLUMNS = (
    ("last-cycle RMS", lambda f: _um(f.get("last_cycle_rms_um"))),
    ("steady RMS", lambda f: _um(f.get("steady_rms_um"))),
    ("peak", lambda f: _um(f.get("peak_um"))),
)
SUMMARY_FORCE_COLUMNS = (  # summary.json's drives (gantry_sim.rig.servo.drive_figures)
    ("peak (N)", lambda f: f"{f['peak_force_n']:.4g} of {f['peak_rating_n']:.4g}"),
    ("RMS (N)", lambda f: f"{f['rms_force_n']:.4g}"),
    ("at the limit", lambda f: f"{_percent(f['at_limit_fraction'])} of steps"),
)
SUMMARY_USE_COLUMNS = (
    (
        "continuous use",
        lambda f: f"{_percent(f['continuous_use'])} of {f['continuous_rating_n']:.4g} N",
    ),
    ("limit events", lambda f: str(f["force_limit_events"])),
    ("fold-backs", lambda f: str(f["fold_back_events"])),
)


def _table(by_axis: Mapping, columns) -> list[str]:
    """A markdown table of ``by_axis`` (axis -> its figures): a row per axis, a column per
    ``columns`` entry (header, the cell made from the axis's figures)."""
    out = [
        "| axis | " + " | ".join(h for h, _ in columns) + " |",
        "|---" * (len(columns) + 1) + "|",
    ]
    for axis, f in by_axis.items():
        out.append(f"| {axis} | " + " | ".join(cell(f) for _, cell in columns) + " |")
    return out


def ratings_text(figures: Mapping, limits: Mapping[str, tuple[float, float]]) -> str:
    """The drives' document: per axis its command limits (V) and its drive's peak and
    continuous force ratings (N). ``figures``: axis -> a chunk's motor force figures (with
    ``peak_rating_n`` and ``continuous_rating_n``); ``limits``: axis -> (lower, upper) V."""
    by_axis = {a: {**figures[a], "limits": limits[a]} for a in limits if a in figures}
    return "\n".join(
        [
            "The drive clips the command u to its limits (u_act); the motor force is held to "
            "the peak rating, and folded back to the continuous one once the I2t budget is "
            "spent.",
            "",
            *_table(by_axis, RATINGS_COLUMNS),
        ]
    )


RATINGS_COLUMNS = (  # the drives' document
    ("command limits (V)", lambda f: "{:g} to {:g}".format(*f["limits"])),
    ("peak rating (N)", lambda f: f"{f['peak_rating_n']:.4g}"),
    ("continuous rating (N)", lambda f: f"{f['continuous_rating_n']:.4g}"),
)


def log_ratings(rec, figures: Mapping, limits: Mapping[str, tuple[float, float]]) -> None:
    """Log the drives' document (:func:`ratings_text`), static."""
    log_document(rec, DRIVES_DOC, None, ratings_text(figures, limits))


def log_summary(rec, figures: Mapping) -> None:
    log_document(rec, SUMMARY, None, summary_text(figures))


def case_text(case: Mapping) -> str:
    """A sweep case's document: its index, grid values, Monte Carlo draws, seed, figure."""
    lines = [f"# sweep case {case.get('case')}", ""]
    for key, label in (("values", "grid values"), ("draws", "Monte Carlo draws")):
        items = case.get(key) or {}
        lines.append(f"**{label}**:" + ("" if items else " none"))
        lines += [f"- `{k}` = {_value(v)}" for k, v in items.items()]
        lines.append("")
    for k, v in case.items():
        if k not in ("case", "values", "draws"):
            lines.append(f"**{k}**: {_value(v)}")
    return "\n".join(lines)


def log_case(rec, case: Mapping) -> None:
    log_document(rec, CASE, None, case_text(case))
