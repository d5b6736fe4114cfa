"""The recording's file: where it is written until verified, its read-back check, and a
disconnect that cannot hang on a dead writer."""

from __future__ import annotations

import contextlib
import threading
from pathlib import Path

from .common import APPLICATION_ID

FLUSH_TIMEOUT_S = 15.0  # a flush that takes longer stops the recording (its writer is stuck)
# Set once a recording's writer failed (a full disk) in this process: rerun's own shutdown
# may then wait on its dead file writer, so the command line ends the process without it
# (gantry_sim.cli.entry), once every file of the run is closed.
WRITER_FAILURES: list[bool] = []


def writer_failed() -> bool:
    """Whether a recording's writer failed in this process (see :data:`WRITER_FAILURES`)."""
    return bool(WRITER_FAILURES)


def disconnect(rec) -> bool:
    """``rec.disconnect()``, given at most :data:`FLUSH_TIMEOUT_S`: after its file writer
    died (a full disk) a disconnect was seen to wait for ever. Returns whether it finished."""
    done = threading.Event()

    def run() -> None:
        with contextlib.suppress(Exception):
            rec.disconnect()
        done.set()

    threading.Thread(target=run, name="rerun-disconnect", daemon=True).start()
    return done.wait(FLUSH_TIMEOUT_S)


def partial_path(path: str | Path) -> Path:
    """Where the recording of ``path`` is written until it is complete and verified."""
    path = Path(path)
    return path.with_name(path.name + ".partial")


class RecordingError(OSError):
    """A recording could not be written, closed or verified; it stays at its partial path."""


def verify_recording(path: Path) -> None:
    """Read the file back: a full disk can leave a short file without any error on writing."""
    import rerun.chunk

    try:
        reader = rerun.chunk.RrdReader(str(path))
        ok = any(s.application_id == APPLICATION_ID for s in reader.recordings())
    except (RuntimeError, OSError) as exc:
        raise OSError(f"{path} does not read back as a recording: {exc}") from exc
    if not ok:
        raise OSError(f"{path} holds no {APPLICATION_ID} recording after writing")
