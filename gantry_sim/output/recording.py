"""Rerun recordings of gantry runs: the one module that knows rerun.

A :class:`RecordingWriter` writes a recording chunk by chunk while a run is simulated (or a
whole run at once, :func:`write_recording`), with ``send_columns`` on the ``time`` timeline:
logging observes the run and never takes part in it. The file is written as ``NAME.rrd.partial``
and renamed to ``NAME.rrd`` once closed and read back; a recording that fails to write or to
verify stays at ``NAME.rrd.partial``. A run killed outright leaves ``NAME.rrd.partial`` with
every chunk it flushed: a file without rerun's footer, which ``rerun.chunk.RrdReader`` and the
viewer read (``rerun rrd verify`` reports the missing footer). Entity paths are the constants
below.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..rig.mjcf import AXES
from ..rig.run import GantryRun, rms_by_cycle

__all__ = [
    "APPLICATION_ID",
    "RecordingError",
    "RecordingWriter",
    "entity",
    "gantry_entries",
    "partial_path",
    "write_loop_recording",
    "write_recording",
]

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
FLUSH_TIMEOUT_S = 60.0  # a flush that takes longer stops the recording (its writer is stuck)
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


def _log_geometry(rec: rr.RecordingStream, geometry: list[dict]) -> None:
    """The MJCF's boxes and cylinders, static, under each body's entity (MuJoCo world frame)."""
    by_body: dict[str, list[dict]] = {}
    for g in geometry:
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


def partial_path(path: str | Path) -> Path:
    """Where the recording of ``path`` is written until it is complete and verified."""
    path = Path(path)
    return path.with_name(path.name + ".partial")


class RecordingError(OSError):
    """A recording could not be written, closed or verified; it stays at its partial path."""


class RecordingWriter:
    """A recording written chunk by chunk.

    Parameters
    ----------
    path : the ``.rrd`` file to write (through ``path.rrd.partial``).
    axes : the axes recorded (gantry axes, or a transfer-function plant's one axis).
    limits : the drive limits (V) drawn with the commands.
    samples_per_cycle : for the per-cycle RMS error series, if the run has cycles.
    scene : (bodies, geometry) of the 3D scene, or None for a run without one.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        axes=AXES,
        limits: tuple[float, float],
        samples_per_cycle: int | None = None,
        scene: tuple[list[str], list[dict]] | None = None,
    ) -> None:
        self.path = Path(path)
        self.partial = partial_path(self.path)
        self.axes = tuple(axes)
        self.limits = limits
        self.samples_per_cycle = samples_per_cycle
        self._bodies = scene[0] if scene is not None else None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock_path = self.path.with_name(self.path.name + ".lock")
        self._lock = os.open(self._lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self._lock)
            raise RecordingError(
                f"{self.path} is being written by another live run; choose another --rrd"
            ) from None
        rec = self._rec = rr.RecordingStream(APPLICATION_ID)
        rec.save(str(self.partial))
        rec.send_blueprint(_blueprint(self.axes, with_scene=scene is not None))
        if scene is not None:
            rec.log(SCENE, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            _log_geometry(rec, scene[1])
        self._pending_error = {a: np.array([]) for a in self.axes}
        self._cycles = 0
        self._dt = 0.0
        self.error: str | None = None  # why the recording stopped being written, if it did

    def append(self, t: np.ndarray, series_by_axis, *, entries=(), poses=None) -> None:
        """Log one chunk: sample times ``t`` (s), per axis its series (objects with the
        fields of :data:`SERIES`), text entries ``(time, text)`` and the scene's ``poses``
        (positions (K, n, 3), quaternions (K, n, 4; w first)) at those times.

        A chunk that cannot be written (a full disk) stops the recording, not the run: later
        chunks are dropped and :meth:`close` raises RecordingError with the reason."""
        if self.error is not None:
            return
        try:
            self._append(t, series_by_axis, entries, poses)
        except Exception as exc:  # rerun reports a failed file writer as RuntimeError
            self.error = f"{type(exc).__name__}: {exc}"
            self.abandon()

    def _append(self, t, series_by_axis, entries, poses) -> None:
        rec = self._rec
        n = t.size
        if not n:
            return
        if n > 1:
            self._dt = float(t[1] - t[0])
        time = rr.TimeColumn(TIMELINE, duration=t)
        if poses is not None and self._bodies:
            pos, quat = poses
            for i, body in enumerate(self._bodies):
                rec.send_columns(
                    f"{SCENE}/{body}",
                    indexes=[time],
                    columns=rr.Transform3D.columns(
                        translation=pos[:, i], quaternion=_xyzw(quat[:, i])
                    ),
                )
        for a, series in series_by_axis.items():
            for field, name in SERIES.items():
                rec.send_columns(
                    entity(a, name),
                    indexes=[time],
                    columns=rr.Scalars.columns(scalars=getattr(series, field)),
                )
            for limit, name in zip(self.limits, LIMITS, strict=True):
                if np.isfinite(limit):
                    rec.send_columns(
                        entity(a, name),
                        indexes=[time],
                        columns=rr.Scalars.columns(scalars=np.full(n, limit)),
                    )
        self._per_cycle(t, series_by_axis)
        entries = sorted(entries, key=lambda item: item[0])
        if entries:
            times = rr.TimeColumn(TIMELINE, duration=[x for x, _ in entries])
            rec.send_columns(
                EVENTS, indexes=[times], columns=rr.TextLog.columns(text=[x for _, x in entries])
            )
        rec.flush(timeout_sec=FLUSH_TIMEOUT_S)

    def _per_cycle(self, t: np.ndarray, series_by_axis) -> None:
        N = self.samples_per_cycle
        if not N:
            return
        done = 0
        for a, series in series_by_axis.items():
            e = np.concatenate((self._pending_error[a], np.asarray(series.error, dtype=float)))
            rms = rms_by_cycle(e, N)
            self._pending_error[a] = e[rms.size * N :]
            if rms.size:
                ends = rr.TimeColumn(
                    TIMELINE,
                    duration=(self._cycles + np.arange(rms.size) + 1) * N * self._dt,
                )
                self._rec.send_columns(
                    entity(a, RMS_BY_CYCLE), indexes=[ends], columns=rr.Scalars.columns(scalars=rms)
                )
            done = rms.size
        self._cycles += done

    def close(self, note: str = "") -> Path:
        """Finish the file, read it back, and rename it to its final path. Raises
        RecordingError (the file left at its partial path) when any of it fails."""
        try:
            if self.error is not None:
                raise OSError(f"writing stopped: {self.error}")
            if note:
                self._rec.log(EVENTS, rr.TextLog(note, level="WARN"), static=True)
            self._rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
            self._rec.disconnect()
            _verify(self.partial)
            os.replace(self.partial, self.path)
        except Exception as exc:  # rerun reports a full disk as its own error type
            raise RecordingError(
                f"cannot write the recording {self.path} (kept as {self.partial.name}): {exc}"
            ) from exc
        finally:
            self._release()
        return self.path

    def abandon(self) -> None:
        """Stop writing, leaving what was flushed at the partial path."""
        with contextlib.suppress(Exception):
            self._rec.disconnect()
        self._release()

    def _release(self) -> None:
        if self._lock is not None:
            with contextlib.suppress(OSError):
                os.unlink(self._lock_path)
            os.close(self._lock)
            self._lock = None


def gantry_entries(events, switches, rig_events=()) -> list[tuple[float, str]]:
    """The text log's entries of a run's task events, controller switches and end stops."""
    out = [(e.time, f"part {e.part} {e.kind}") for e in events]
    out += [(e.time, f"axis {e.axis} reached an end stop") for e in rig_events]
    out += [
        (s.time, f"axis {s.axis} controller switch {s.name}: command jump {s.command_jump:.4g} V")
        for s in switches
    ]
    return out


def write_recording(
    run: GantryRun, path: str | Path, *, drive_limits: tuple[float, float], note: str = ""
) -> Path:
    """Write a whole gantry run to the ``.rrd`` file ``path``; read back before returning.
    Raises RecordingError (an OSError) when it cannot be written or does not read back."""
    scene = run.scene
    writer = RecordingWriter(
        path,
        limits=drive_limits,
        samples_per_cycle=run.task.samples_per_cycle,
        scene=(scene["bodies"], scene["geometry"]),
    )
    try:
        poses = (scene["position"], scene["quaternion"]) if run.time.size else None
        entries = gantry_entries(run.events, run.switches, run.rig_events)
        writer.append(run.time, run.axes, entries=entries, poses=poses)
    except BaseException:
        writer.abandon()
        raise
    return writer.close(note)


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
    writer = RecordingWriter(path, axes=(axis,), limits=limits, samples_per_cycle=samples_per_cycle)
    try:
        writer.append(np.arange(result.output.size) * dt, {axis: result})
    except BaseException:
        writer.abandon()
        raise
    return writer.close(note)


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
