"""Rerun recordings of gantry runs: the one package that knows rerun.

A :class:`RecordingWriter` writes a recording chunk by chunk while a run is simulated (or a
whole run at once, :func:`write_recording`), with ``send_columns`` on the ``time`` timeline,
the ``phase`` timeline (the time within the task's cycle, s) and the ``cycle`` timeline (the
task's cycle number): logging observes the run and never takes part in it. The file is
written as ``NAME.rrd.partial`` and renamed to ``NAME.rrd`` once closed and read back; a
recording that fails to write or to verify stays at ``NAME.rrd.partial``. A run killed
outright leaves ``NAME.rrd.partial`` with every chunk it flushed: a file without rerun's
footer, which ``rerun.chunk.RrdReader`` and the viewer read (``rerun rrd verify`` reports
the missing footer).

One module per concern: :mod:`.common` (timelines, entity paths, units, names),
:mod:`.blueprint` (tabs and views), :mod:`.writer` (the chunks), :mod:`.files` (the file
and its check), :mod:`.series` (each axis's and the belt's series), :mod:`.scene` (the rig
in 3D), :mod:`.documents` (controller, run-summary and sweep-case documents),
:mod:`.cycles` (the per-cycle views), :mod:`.runs` (whole runs at once), :mod:`.opened`
(the blueprint a recording opens with, read back from the file).

What is logged, per axis ``a`` (entity paths below ``axes/a``; a gantry's positions logged in
mm and its errors in um, :data:`SCALE`; commands in V):

- ``position/reference``, ``position/measured`` (mm), ``error`` (um, the true position less
  the reference), ``input/command`` (u, V), ``input/applied`` (u_act after the drive limits,
  V, drawn as a zero-order hold), ``input/saturated`` (the applied value of the samples
  where the limits cut the command), ``disturbance_estimate`` (mu^, V at the drive; absent at
  the samples of a controller that has none: mu^ = 0 and u~ = u), each series named with its
  unit (static ``SeriesLines``/``SeriesPoints``);
- ``drive_limits``: the drive's limits, static, once;
- ``error_by_cycle/cycle_NNN`` (um): task cycle NNN's error on the ``phase`` timeline,
  coloured from the first cycle (dark violet) to the last (yellow), named with the
  controller that drove it, for the cycles :func:`cycle_logged` picks and those at a belt
  step (the step's and the next); ``by_cycle/rms`` and ``by_cycle/peak``: each task cycle's
  RMS and peak |error| (um) at the cycle's end, on the ``time`` and ``cycle`` timelines;
  ``by_cycle/switch_NN``: a controller switch there; ``command_by_cycle/peak`` and
  ``command_by_cycle/limit``: each cycle's peak |u| and the drive limit (V), as those;
  on servo drives ``drive/...``: each cycle's motor force figures and the ratings (N);
- ``design``: a markdown document of the controller driving the axis, logged when each
  design takes effect (the start, a switch, a belt-following design's new period);
- ``/markers/cycle_start``, ``/markers/belt_NN`` and ``axes/a/markers/switch_NN``: points at
  0 on the time-series views at each task cycle's start, each change of the belt's speed and
  each controller switch (named with the change and its jump);
- ``/cycle_length``: each task cycle's length (samples), at its end; when the task follows
  the belt, ``/belt/speed``, ``/belt/measured_speed`` (mm/s) and ``/belt/period`` (the
  cycle's period from the belt, samples);
- ``/events``: the text log (task events naming parts by number, belt speed changes,
  switches, end stops); ``/run_summary``: at close, per axis the last cycle's and the steady
  RMS error (um), the parts, the switches, the motor force figures; ``/drives``: the drives'
  command limits and force ratings; ``/sweep_case``: a sweep case's index and values;
- ``/scene``: the rig in 3D (:mod:`.scene`).
"""

from .blueprint import blueprint
from .common import (
    APPLICATION_ID,
    BELT_MARKER,
    BELT_SERIES,
    BY_CYCLE,
    BY_CYCLE_PEAK,
    BY_CYCLE_RMS,
    CASE,
    CYCLE,
    CYCLE_MARKER,
    DESIGN,
    DRIVE_LIMITS,
    ERROR_BY_CYCLE,
    EVENTS,
    LEARNING_TAB,
    PER_CYCLE_TAB,
    PHASE,
    SCALE,
    SCENE,
    SCENE_EVERY,
    SERIES,
    STEADY_CYCLES,
    STEADY_FROM_CYCLE,
    SUMMARY,
    TIMELINE,
    UNITS,
    Entry,
    cycle_color,
    cycle_entity,
    cycle_logged,
    entity,
)
from .cycles import CYCLE_LENGTH
from .documents import case_text, describe_controller, summary_text
from .files import RecordingError, partial_path, writer_failed
from .opened import Opened, OpenedView, opened_blueprint, save_variant
from .runs import gantry_entries, write_loop_recording, write_recording
from .scene import frame_boxes
from .writer import RecordingWriter

__all__ = [
    "APPLICATION_ID",
    "BELT_MARKER",
    "BELT_SERIES",
    "BY_CYCLE",
    "BY_CYCLE_PEAK",
    "BY_CYCLE_RMS",
    "CASE",
    "CYCLE",
    "CYCLE_LENGTH",
    "CYCLE_MARKER",
    "DESIGN",
    "DRIVE_LIMITS",
    "ERROR_BY_CYCLE",
    "EVENTS",
    "LEARNING_TAB",
    "PER_CYCLE_TAB",
    "PHASE",
    "SCALE",
    "SCENE",
    "SCENE_EVERY",
    "SERIES",
    "STEADY_CYCLES",
    "STEADY_FROM_CYCLE",
    "SUMMARY",
    "TIMELINE",
    "UNITS",
    "Entry",
    "Opened",
    "OpenedView",
    "RecordingError",
    "RecordingWriter",
    "blueprint",
    "case_text",
    "cycle_color",
    "cycle_entity",
    "cycle_logged",
    "describe_controller",
    "entity",
    "frame_boxes",
    "gantry_entries",
    "opened_blueprint",
    "partial_path",
    "save_variant",
    "summary_text",
    "write_loop_recording",
    "write_recording",
    "writer_failed",
]
