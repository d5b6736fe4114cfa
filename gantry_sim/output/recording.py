"""Rerun recordings of gantry runs: the one module that knows rerun.

A run is recorded after it is simulated (or after a fault or an interrupt stopped it), from
its arrays, with buffered ``send_columns`` on the ``time`` timeline: logging observes the
run and never takes part in it. Entity paths are the constants below.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..rig.mjcf import AXES
from ..rig.run import GantryRun, rms_by_cycle

__all__ = ["APPLICATION_ID", "entity", "write_loop_recording", "write_recording"]

APPLICATION_ID = "gantry-sim"
TIMELINE = "time"
EVENTS = "events"
SERIES = {
    "reference": "position/reference",
    "measurement": "position/measured",
    "error": "error",
    "command": "input/command",
    "applied": "input/applied",
    "disturbance_estimate": "disturbance_estimate",
}
RMS_BY_CYCLE = "rms_error_by_cycle"
SCENE = "scene"
LIMITS = ("input/limit_lower", "input/limit_upper")


def entity(axis: str, name: str) -> str:
    """Entity path of an axis's series, e.g. ``entity("x", "error") == "axes/x/error"``."""
    return f"axes/{axis}/{name}"


def _blueprint(axes=AXES, *, with_scene: bool = True) -> rrb.Blueprint:
    columns = []
    for a in axes:
        columns.append(
            rrb.Vertical(
                rrb.TimeSeriesView(
                    origin=f"axes/{a}/position", name=f"{a}: reference and measured"
                ),
                rrb.TimeSeriesView(origin=entity(a, "error"), name=f"{a}: tracking error"),
                rrb.TimeSeriesView(origin=f"axes/{a}/input", name=f"{a}: command, applied, limits"),
                rrb.TimeSeriesView(
                    origin=entity(a, "disturbance_estimate"), name=f"{a}: disturbance estimate"
                ),
                rrb.TimeSeriesView(origin=entity(a, RMS_BY_CYCLE), name=f"{a}: RMS error by cycle"),
                name=f"axis {a}",
            )
        )
    panels = rrb.Vertical(
        rrb.Horizontal(*columns),
        rrb.TextLogView(origin=EVENTS, name="task events"),
        row_shares=[5, 1],
        name="axes",
    )
    if with_scene:
        panels = rrb.Tabs(panels, rrb.Spatial3DView(origin=SCENE, name="gantry"))
    return rrb.Blueprint(panels, collapse_panels=True)


def _xyzw(quat_wxyz) -> np.ndarray:
    return np.asarray(quat_wxyz)[..., [1, 2, 3, 0]]


def _colors(geoms) -> list:
    return [(np.asarray(g["rgba"]) * 255).astype(np.uint8) for g in geoms]


def _log_scene(rec: rr.RecordingStream, run: GantryRun, time: rr.TimeColumn) -> None:
    """The MJCF's boxes and cylinders, and each body's pose over time (MuJoCo world frame)."""
    scene = run.scene
    by_body: dict[str, list[dict]] = {}
    for g in scene["geometry"]:
        by_body.setdefault(g["body"], []).append(g)
    for body, geoms in by_body.items():
        path = f"{SCENE}/{body}"
        boxes = [g for g in geoms if g["kind"] == "box"]
        cylinders = [g for g in geoms if g["kind"] == "cylinder"]
        if boxes:
            shapes = rr.Boxes3D(
                half_sizes=[g["size"] for g in boxes],
                centers=[g["pos"] for g in boxes],
                quaternions=[_xyzw(g["quat"]) for g in boxes],
                colors=_colors(boxes),
                fill_mode="solid",
            )
            rec.log(f"{path}/boxes", shapes, static=True)
        if cylinders:
            shapes = rr.Cylinders3D(
                lengths=[2 * g["size"][1] for g in cylinders],
                radii=[g["size"][0] for g in cylinders],
                centers=[g["pos"] for g in cylinders],
                quaternions=[_xyzw(g["quat"]) for g in cylinders],
                colors=_colors(cylinders),
                fill_mode="solid",
            )
            rec.log(f"{path}/cylinders", shapes, static=True)
    if not scene["position"].size:
        return
    for i, body in enumerate(scene["bodies"]):
        rec.send_columns(
            f"{SCENE}/{body}",
            indexes=[time],
            columns=rr.Transform3D.columns(
                translation=scene["position"][:, i], quaternion=_xyzw(scene["quaternion"][:, i])
            ),
        )


def write_recording(
    run: GantryRun, path: str | Path, *, drive_limits: tuple[float, float], note: str = ""
) -> Path:
    """Write a gantry run to the ``.rrd`` file ``path`` (buffered columns, then flushed).

    The file is read back before returning. Raises OSError (or rerun's error) when it cannot
    be written or does not read back, e.g. on a full disk.
    """
    entries = [(e.time, f"part {e.part} {e.kind}") for e in run.events]
    entries += [
        (s.time, f"axis {s.axis} controller switch {s.name}: command jump {s.command_jump:.4g} V")
        for s in run.switches
    ]
    return _write(
        path,
        run.time,
        run.axes,
        samples_per_cycle=run.task.samples_per_cycle,
        limits=drive_limits,
        entries=entries,
        note=note,
        scene=run,
    )


def write_loop_recording(
    result,
    path: str | Path,
    *,
    axis: str,
    dt: float,
    limits: tuple[float, float],
    samples_per_cycle: int | None = None,
    note: str = "",
) -> Path:
    """Write a transfer-function loop (:class:`controllers.LoopResult`) as one axis ``axis``."""
    time = np.arange(result.output.size) * dt
    return _write(
        path,
        time,
        {axis: result},
        samples_per_cycle=samples_per_cycle,
        limits=limits,
        entries=[],
        note=note,
        scene=None,
        axes=(axis,),
    )


def _write(
    path, t, series_by_axis, *, samples_per_cycle, limits, entries, note, scene, axes=AXES
) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APPLICATION_ID)
    rec.save(str(path))
    rec.send_blueprint(_blueprint(axes, with_scene=scene is not None))
    time = rr.TimeColumn(TIMELINE, duration=t)
    n = t.size
    if scene is not None:
        rec.log(SCENE, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        _log_scene(rec, scene, time)
    dt = float(t[1] - t[0]) if n > 1 else 0.0
    for a, series in series_by_axis.items():
        for field, name in SERIES.items():
            rec.send_columns(
                entity(a, name),
                indexes=[time],
                columns=rr.Scalars.columns(scalars=getattr(series, field)),
            )
        for limit, name in zip(limits, LIMITS, strict=True):
            if np.isfinite(limit):
                rec.send_columns(
                    entity(a, name),
                    indexes=[time],
                    columns=rr.Scalars.columns(scalars=np.full(n, limit)),
                )
        if samples_per_cycle:
            rms = rms_by_cycle(series.error, samples_per_cycle)
            if rms.size:
                ends = rr.TimeColumn(
                    TIMELINE, duration=(np.arange(rms.size) + 1) * samples_per_cycle * dt
                )
                rec.send_columns(
                    entity(a, RMS_BY_CYCLE), indexes=[ends], columns=rr.Scalars.columns(scalars=rms)
                )
    entries = sorted(entries, key=lambda item: item[0])
    if entries:
        times = rr.TimeColumn(TIMELINE, duration=[x for x, _ in entries])
        rec.send_columns(
            EVENTS, indexes=[times], columns=rr.TextLog.columns(text=[x for _, x in entries])
        )
    if note:
        rec.log(EVENTS, rr.TextLog(note, level="WARN"), static=True)
    rec.flush()
    rec.disconnect()
    _verify(path)
    return path


def _verify(path: Path) -> None:
    """Read the file back: a full disk can leave a short file without any error on writing."""
    import rerun.chunk

    try:
        reader = rerun.chunk.RrdReader(str(path))
        ok = any(s.application_id == APPLICATION_ID for s in reader.recordings())
    except (RuntimeError, OSError) as exc:
        raise OSError(f"{path} does not read back as a recording: {exc}") from exc
    if not ok:
        raise OSError(f"{path} holds no {APPLICATION_ID} recording after writing")
