"""A sweep's results: ``results.csv``, one row per case appended as each finishes, and the
statistics of ``sweep.json`` per grid point.

Columns of ``results.csv``: ``case``, ``status`` (``ok``, ``error``, ``diverged``,
``failed``), one column per grid key and per Monte Carlo parameter (named as in the spec: the
grid value, and the value drawn, a factor when the parameter is relative), then per axis
:data:`FIGURES` (``last_cycle_rms_error_x`` is the RMS tracking error of the last cycle, m;
``max_abs_error_x`` the largest over the run, m; ``max_abs_command_x`` the largest command,
V; ``saturated_fraction_x`` the fraction of samples the command saturated), the task's counts
(``parts_arrived``, ``parts_picked``, ``parts_placed``, ``parts_missed``), on the servo drives
each axis's motor force (:data:`DRIVE_FIGURES`), what drove each axis at the run's end
(``kind_x``, ``feedforward_x``, ...: :data:`CONTROLLER_COLUMNS`), ``wall_time_s``
(the case's, in its worker) and ``message`` (why a case is not ``ok``). A figure a case does
not have (not ``ok``) is an empty cell. Floats are written exactly (``repr``).

Each row is one ``write`` to a file opened for appending, so that an interrupted or killed
sweep leaves whole rows (a torn last line, from a power loss, is dropped when the file is read
back). A complete sweep's file is rewritten in case order: the same spec gives the same file,
wall times aside, whatever the workers, the backend and the order the cases finished in.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import stat
from pathlib import Path

import numpy as np

from ..drives import DEFAULT_DRIVE, drive_kind
from ..output.rundir import atomic_write_bytes
from ..rig.mjcf import AXES

__all__ = [
    "CONTROLLER_COLUMNS",
    "COUNTS",
    "DRIVE_FIGURES",
    "DRIVE_UNITS",
    "FIGURES",
    "STATUSES",
    "UNITS",
    "ResultsFile",
    "case_row",
    "check_results",
    "columns",
    "figure_names",
    "placed_every_part",
    "read_results",
    "servo_sweep",
    "statistics",
]

STATUSES = ("ok", "error", "diverged", "failed")
_AXIS_FIGURES = ("last_cycle_rms_error", "max_abs_error", "max_abs_command", "saturated_fraction")
FIGURES = tuple(f"{f}_{a}" for f in _AXIS_FIGURES for a in AXES)
COUNTS = ("parts_arrived", "parts_picked", "parts_placed", "parts_missed")
UNITS = {
    **{f"last_cycle_rms_error_{a}": "m (RMS over the last cycle)" for a in AXES},
    **{f"max_abs_error_{a}": "m" for a in AXES},
    **{f"max_abs_command_{a}": "V" for a in AXES},
    **{f"saturated_fraction_{a}": "1 (fraction of samples)" for a in AXES},
    **dict.fromkeys(COUNTS, "parts"),
    "wall_time_s": "s",
}
# Figures whose lowest value is the worst (for --worst-by); for the others the highest is.
LOWER_IS_WORSE = ("parts_placed", "parts_picked", "parts_arrived")


# A sweep of a servo-drive scenario ([rig] drive = "servo") has each axis's motor force too.
_DRIVE_FIGURES = ("peak_force_n", "rms_force_n", "at_limit_fraction", "continuous_use")
DRIVE_FIGURES = tuple(f"{f}_{a}" for f in _DRIVE_FIGURES for a in AXES)
DRIVE_UNITS = {
    **{f"peak_force_n_{a}": "N" for a in AXES},
    **{f"rms_force_n_{a}": "N" for a in AXES},
    **{f"at_limit_fraction_{a}": "1 (fraction of physics steps)" for a in AXES},
    **{f"continuous_use_{a}": "1 (RMS force over the continuous rating)" for a in AXES},
}


def servo_sweep(spec) -> bool:
    """Does the sweep run the servo drives (its scenario's [rig] drive)?"""
    return drive_kind(getattr(spec.point_scenario(0), "drive", DEFAULT_DRIVE)).servo


# What drove each axis at the end of the case's run (after its switches): the kind and its
# reference feedforward (empty for a plug-in, whose feedforward is its own).
CONTROLLER_COLUMNS = (*(f"kind_{a}" for a in AXES), *(f"feedforward_{a}" for a in AXES))


def figure_names(spec) -> tuple[str, ...]:
    """The figures of ``spec``'s rows that a case that is ok has, in column order: per axis
    :data:`FIGURES`, the task's :data:`COUNTS` and, on the servo drives, the motor force's
    :data:`DRIVE_FIGURES`. ``--worst-by`` ranks by one of them; ``sweep.json`` has the
    statistics of each."""
    return (*FIGURES, *COUNTS, *(DRIVE_FIGURES if servo_sweep(spec) else ()))


def columns(spec) -> tuple[str, ...]:
    return (
        "case",
        "status",
        *spec.grid_keys,
        *spec.parameter_names,
        *figure_names(spec),
        *CONTROLLER_COLUMNS,
        "wall_time_s",
        "message",
    )


def case_row(spec, case, status: str, figures: dict, wall_s: float, message: str) -> dict:
    """The row of ``case``: its labels, ``figures`` (empty for a case that is not ok)."""
    row = {"case": case.index, "status": status}
    row.update(case.values)
    row.update(case.draws)
    for name in (*FIGURES, *COUNTS):
        row[name] = figures.get(name)
    for name in (*DRIVE_FIGURES, *CONTROLLER_COLUMNS):  # (a sweep without them ignores them)
        if name in figures:
            row[name] = figures[name]
    row["wall_time_s"] = wall_s
    row["message"] = message
    return row


def cell(value) -> str:
    """A value as its CSV cell: empty for None, true/false, exact floats, JSON for lists and
    tables (a grid value may be one)."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, str):
        return value
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def _line(values) -> bytes:
    out = io.StringIO()
    # The writer quotes a cell that holds its line terminator "\n", the delimiter or a quote,
    # but not a lone "\r", which a reader takes for the end of a row: a row with one is
    # written with every cell quoted, and reads back as written.
    lone_cr = any(isinstance(v, str) and "\r" in v for v in values)
    quoting = csv.QUOTE_ALL if lone_cr else csv.QUOTE_MINIMAL
    csv.writer(out, lineterminator="\n", quoting=quoting).writerow(values)
    return out.getvalue().encode("utf-8")


def read_results(path: Path) -> tuple[list[str] | None, list[dict]]:
    """The header and the whole rows of a ``results.csv`` (a torn last line and rows of the
    wrong width are dropped; a case seen twice keeps its first row). Cells are strings."""
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        return None, []
    text = raw.decode("utf-8", errors="replace")
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    lines = list(csv.reader(io.StringIO(text, newline="")))
    if not lines:
        return None, []
    header, rows, seen = lines[0], [], set()
    for values in lines[1:]:
        if len(values) != len(header):
            continue
        row = dict(zip(header, values, strict=True))
        try:
            case = int(row["case"])
        except (KeyError, ValueError):
            continue
        if case in seen:
            continue
        seen.add(case)
        rows.append(row)
    return header, rows


def _is_number(text: str, *, whole: bool = False) -> bool:
    if whole:
        return text.isascii() and text.isdigit() and str(int(text)) == text
    try:
        return math.isfinite(float(text)) and text.strip() == text and "_" not in text
    except ValueError:
        return False


def check_results(spec, path: Path) -> None:
    """Refuse (ValueError naming the first bad line and the rule it breaks) a ``results.csv``
    that cannot be a resumable part of ``spec``'s sweep: not a regular file, another header,
    a row of another width, a case number that is not one of the sweep's (or seen twice), a
    status not of :data:`STATUSES`, grid values or draws that are not the spec's for that
    case (another seed's file), figures that are not numbers (an ok case's) or not empty (a
    case that is not ok), a wall time that is not a number >= 0. A torn last line (a row cut
    short by a power loss) is allowed: it is dropped when the file is read back. Reads
    nothing but a regular file (a FIFO would block)."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{path} is not a regular file")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path} is not UTF-8 text ({exc})") from None
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # the torn last line
    lines = list(csv.reader(io.StringIO(text, newline="")))
    if not lines:
        return
    header = tuple(columns(spec))
    if tuple(lines[0]) != header:
        raise ValueError(
            f"{path} line 1: the header {','.join(lines[0])!r} is not this sweep's "
            f"{','.join(header)!r}"
        )
    seen: set[int] = set()
    for n, values in enumerate(lines[1:], start=2):
        where = f"{path} line {n}"
        if len(values) != len(header):
            raise ValueError(f"{where}: {len(values)} cells; a row has {len(header)}")
        row = dict(zip(header, values, strict=True))
        if not _is_number(row["case"], whole=True) or int(row["case"]) >= spec.n_cases:
            raise ValueError(
                f"{where}: case {row['case']!r} is not a case of this sweep (0 to "
                f"{spec.n_cases - 1})"
            )
        index = int(row["case"])
        if index in seen:
            raise ValueError(f"{where}: case {index} has a row already")
        seen.add(index)
        status = row["status"]
        if status not in STATUSES:
            raise ValueError(f"{where}: status {status!r} is not one of {', '.join(STATUSES)}")
        case = spec.case(index)
        for name, value in (*case.values.items(), *case.draws.items()):
            if row[name] != cell(value):
                raise ValueError(
                    f"{where}: {name} = {row[name]!r} is not case {index}'s {cell(value)!r} "
                    "(the row is not of this sweep: another spec or seed)"
                )
        for name in figure_names(spec):
            v = row[name]
            if status != "ok":
                if v != "":
                    raise ValueError(
                        f"{where}: {name} = {v!r}; a case that is not ok has no figures"
                    )
            elif name in DRIVE_FIGURES and v == "":
                continue  # a drive figure that was not finite (the run's others were)
            elif not _is_number(v, whole=name in COUNTS):
                kind = "a whole number >= 0" if name in COUNTS else "a finite number"
                raise ValueError(f"{where}: {name} = {v!r} is not {kind}")
        if not _is_number(row["wall_time_s"]) or float(row["wall_time_s"]) < 0:
            raise ValueError(f"{where}: wall_time_s = {row['wall_time_s']!r} is not a number >= 0")


class ResultsFile:
    """``results.csv`` of a sweep: created with its header, or (``resume``) read back and
    rewritten with its whole rows; then one ``write`` per row appended."""

    def __init__(self, path: Path, header: tuple[str, ...], *, resume: bool) -> None:
        self.path = Path(path)
        self.header = tuple(header)
        self.rows: list[dict] = []
        if resume:
            found, rows = read_results(self.path)
            if found is not None and tuple(found) != self.header:
                raise ValueError(
                    f"{self.path} has the columns {', '.join(found)}, not this sweep's "
                    f"{', '.join(self.header)}"
                )
            self.rows = rows
        self._write_all(sort=False)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)

    @property
    def done(self) -> set[int]:
        return {int(r["case"]) for r in self.rows}

    def append(self, row: dict) -> None:
        values = [cell(row.get(c)) for c in self.header]
        os.write(self._fd, _line(values))
        self.rows.append(dict(zip(self.header, values, strict=True)))

    def _write_all(self, *, sort: bool) -> None:
        rows = sorted(self.rows, key=lambda r: int(r["case"])) if sort else self.rows
        data = _line(self.header) + b"".join(_line([r[c] for c in self.header]) for r in rows)
        atomic_write_bytes(self.path, data)

    def finish(self) -> None:
        """Rewrite the file in case order (once every case has its row)."""
        self.close()
        self._write_all(sort=True)
        self.rows.sort(key=lambda r: int(r["case"]))

    def close(self) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._fd)
            self._fd = None


def _number(text: str) -> float | None:
    if text == "":
        return None
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def placed_every_part(row: dict) -> bool:
    """Whether an ok case placed every part: none missed, and every part that arrived
    picked and placed but those still on their way when the run ends (at most one on the
    belt before its pick, when the run ends at a phase a belt that follows its own speed
    sets, and one in the gripper or falling into the bin)."""
    if row.get("status") != "ok":
        return False
    arrived, picked, placed, missed = (_number(row.get(k, "")) for k in COUNTS)
    if None in (arrived, picked, placed, missed):
        return False
    return missed == 0 and 0 <= arrived - picked <= 1 and 0 <= picked - placed <= 1


def _stats(values: list[float]) -> dict | None:
    if not values:
        return None
    v = np.asarray(values, dtype=float)
    return {
        "median": float(np.median(v)),
        "p90": float(np.percentile(v, 90)),
        "max": float(np.max(v)),
    }


def statistics(spec, rows: list[dict]) -> list[dict]:
    """Per grid point: its values, the cases done and their statuses, the median, 90th
    percentile and maximum of each figure over its ok cases, and the fraction of its cases
    (done) that placed every part."""
    by_point: dict[int, list[dict]] = {p: [] for p in range(spec.n_points)}
    for r in rows:
        by_point[int(r["case"]) // spec.samples].append(r)
    out = []
    for p, point_rows in by_point.items():
        ok = [r for r in point_rows if r["status"] == "ok"]
        status = {s: sum(r["status"] == s for r in point_rows) for s in STATUSES}
        figures = {}
        for name in figure_names(spec):
            values = [v for v in (_number(r.get(name, "")) for r in ok) if v is not None]
            figures[name] = _stats(values)
        placed = sum(placed_every_part(r) for r in point_rows)
        out.append(
            {
                "point": p,
                "values": spec.point_values(p),
                "cases": spec.samples,
                "done": len(point_rows),
                "status": status,
                "placed_every_part": placed / len(point_rows) if point_rows else None,
                "figures": figures,
            }
        )
    return out
