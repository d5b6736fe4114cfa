"""The ``gantry-sim`` argument parser. It imports no command: the names of the built-in
scenarios and models are the file names in :mod:`gantry_sim.config.builtin`'s folders."""

from __future__ import annotations

import argparse
import re

from .. import __version__
from ..config.builtin import DESIGN_DIR, SCENARIO_DIR, builtin_names
from ..design.catalogue import (
    COMPILED_KIND_NAMES,
    DEFAULT_KIND,
    FEEDFORWARD_NAMES,
    KIND_NAMES,
    MODEL_KIND_NAMES,
    joined,
)
from ..design.names import ENTRY_POINT_GROUP, IMPORT_PATH_FORM
from ..drives import DEFAULT_DRIVE, DRIVE_KINDS, drives_text

__all__ = ["build_parser"]

EPILOG = (
    "exit codes: 0 success; 1 a run fault (a plug-in controller's code that raised, exited or "
    "returned a bad command included), an unstable design or a failed write; 2 bad input (a "
    "plug-in that cannot be imported or built included); 130 and 143 interrupted by SIGINT "
    "and SIGTERM. Designed controllers are cached in $GANTRY_CACHE_DIR (default "
    "$XDG_CACHE_HOME/gantry-rc or ~/.cache/gantry-rc); GANTRY_NO_CACHE=1 turns the cache off"
)


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's help ends with its default: the value when it has one, else the help
    says itself what happens by default ("(default: ...)" in its text). Required options,
    flags and repeatable options (whose default is none given) show none of argparse's
    "(default: None)", "(default: False)" or "(default: [])"."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        d = action.default
        if (
            "(default" in text
            or "%(default)" in text
            or action.required
            or not action.option_strings
            or d is None
            or d is argparse.SUPPRESS
            or isinstance(d, bool)
            or d == []
        ):
            return text
        return super()._get_help_string(action)


MAX_DIGITS = 18  # a whole number on the command line: below 10^18


def _whole(text: str, least: int) -> int:
    # ASCII digits only: int() would also take "1_0", "+1", " 1" and other scripts' digits.
    if text[:1] == "-" and text[1:].isascii() and text[1:].isdigit():
        raise argparse.ArgumentTypeError(f"must be at least {least}; got {text}")
    if not (text.isascii() and text.isdigit()):
        shown = repr(text) if len(text) <= 40 else f"{text[:40]!r}... ({len(text)} characters)"
        raise argparse.ArgumentTypeError(f"must be a whole number in ASCII digits 0-9; got {shown}")
    if len(text.lstrip("0")) > MAX_DIGITS:
        raise argparse.ArgumentTypeError(
            f"must have at most {MAX_DIGITS} digits; got one of {len(text.lstrip('0'))}"
        )
    value = int(text, 10)
    if value < least:
        raise argparse.ArgumentTypeError(f"must be at least {least}; got {value}")
    return value


def _nonnegative_int(text: str) -> int:
    return _whole(text, 0)


def _positive_int(text: str) -> int:
    return _whole(text, 1)


MAX_PERIOD_SAMPLES = 100_000  # --period: a cycle of at most 1000 s at 100 Hz
_DECIMAL = re.compile(r"(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


def _period(text: str) -> float:
    # ASCII decimal only: float() would also take "2_00", " 200", "inf" and other scripts'
    # digits.
    shown = repr(text) if len(text) <= 40 else f"{text[:40]!r}... ({len(text)} characters)"
    if not (text.isascii() and _DECIMAL.fullmatch(text)):
        raise argparse.ArgumentTypeError(
            f"must be a number of samples in ASCII decimal digits (like 194.17); got {shown}"
        )
    value = float(text)
    if not 0.0 < value <= MAX_PERIOD_SAMPLES:
        raise argparse.ArgumentTypeError(
            f"must be more than 0 and at most {MAX_PERIOD_SAMPLES} samples; got {shown}"
        )
    return value


# The gantry's axes as the MJCF names them (gantry_sim.rig.mjcf.AXES): spelled here because
# the parser imports neither MuJoCo nor the rig (--help's start-up); a test checks they agree.
AXIS_NAMES = ("x", "y", "z")
MAX_FIT_POLES = 12  # --order P,Z: at most this many poles


def _order(text: str) -> tuple[str | None, str | tuple[int, int]]:
    # [AXIS=]auto or [AXIS=]P,Z: P poles (one at the origin) and Z < P zeros, ASCII digits.
    shown = repr(text) if len(text) <= 40 else f"{text[:40]!r}... ({len(text)} characters)"
    axis, _, value = text.rpartition("=")
    if axis and axis not in AXIS_NAMES:
        raise argparse.ArgumentTypeError(f"names an axis that is not x, y or z; got {shown}")
    if value == "auto":
        return axis or None, value
    parts = value.split(",")
    if len(parts) != 2 or not all(q.isascii() and q.isdigit() and len(q) <= 3 for q in parts):
        raise argparse.ArgumentTypeError(
            f"must be [AXIS=]auto or [AXIS=]POLES,ZEROS in ASCII digits (like 7,3 or y=5,4); "
            f"got {shown}"
        )
    poles, zeros = int(parts[0]), int(parts[1])
    if not 2 <= poles <= MAX_FIT_POLES or zeros >= poles:
        raise argparse.ArgumentTypeError(
            f"must have 2 to {MAX_FIT_POLES} poles (one at the origin) and fewer zeros than "
            f"poles; got {shown}"
        )
    return axis or None, (poles, zeros)


def _path(text: str) -> str:
    if not text:
        raise argparse.ArgumentTypeError("must not be empty")
    return text


def _debug(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--debug",
        action="store_true",
        help="show the traceback of an unforeseen error, a plug-in's included (default: one "
        "line naming it)",
    )


def _source_arguments(p: argparse.ArgumentParser, verb: str, kinds: str) -> None:
    """The SCENARIO|MODEL, --axis and --controller arguments of a command that takes a
    scenario or a model file (analyze, export); ``kinds``: what --controller takes for a
    model file's loop."""
    p.add_argument(
        "source",
        metavar="SCENARIO|MODEL",
        help="scenario file or built-in scenario ("
        + ", ".join(builtin_names(SCENARIO_DIR))
        + "), or model file or built-in model ("
        + ", ".join(builtin_names(DESIGN_DIR))
        + "); a built-in name is a scenario first, a file with a [scenario] table a scenario",
    )
    p.add_argument(
        "--axis",
        choices=(*AXIS_NAMES, "all"),
        default="all",
        help=f"the gantry axis to {verb}, or all three (a model file's loop: all)",
    )
    p.add_argument(
        "--controller",
        action="append",
        default=[],
        metavar="AXIS=KIND",
        help=f"controller of an axis, repeatable, as for run (a model file's loop: {kinds})",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gantry-sim",
        description="Repetitive control of a gantry robot: run, design, identify, reproduce "
        "the paper, export controllers as C, benchmark.",
        epilog=EPILOG,
    )
    parser.add_argument("--version", action="version", version=f"gantry-sim {__version__}")
    sub = parser.add_subparsers(
        dest="command",
        required=True,
        metavar="COMMAND",
        help="the command; gantry-sim COMMAND --help gives its options and their defaults",
    )

    def command(name: str, help: str) -> argparse.ArgumentParser:
        return sub.add_parser(
            name,
            help=help,
            description=help,
            epilog=EPILOG,
            formatter_class=HelpFormatter,
        )

    p = command("run", "a headless gantry run, with an optional rerun recording")
    p.add_argument(
        "scenario",
        help="scenario file (TOML) or built-in scenario: " + ", ".join(builtin_names(SCENARIO_DIR)),
    )
    p.add_argument(
        "--out", default="runs/latest", type=_path, metavar="DIR", help="output directory"
    )
    p.add_argument(
        "--rrd",
        type=_path,
        metavar="FILE",
        help="write a rerun recording to this file (default: no recording)",
    )
    p.add_argument(
        "--seed",
        type=_nonnegative_int,
        metavar="N",
        help="seed of the sensor noise (default: the scenario's)",
    )
    p.add_argument(
        "--cycles",
        type=_positive_int,
        metavar="N",
        help="number of cycles (default: the scenario's; a gantry scenario only)",
    )
    p.add_argument(
        "--controller",
        action="append",
        default=[],
        metavar="AXIS=KIND[+FEEDFORWARD]",
        help="controller of an axis, repeatable; KIND one of "
        + ", ".join(KIND_NAMES)
        + f" (a built-in kind may take {joined(f'+{n}' for n in FEEDFORWARD_NAMES)}: its "
        f"reference feedforward, e.g. x={DEFAULT_KIND}+zpetc)"
        + f", or a plug-in: an import path {IMPORT_PATH_FORM} or the name of a kind an "
        f"installed package registers under the entry-point group {ENTRY_POINT_GROUP}; for a "
        "transfer-function scenario one of "
        + ", ".join(MODEL_KIND_NAMES)
        + " (default: the scenario's)",
    )
    p.add_argument(
        "--switch",
        action="append",
        default=[],
        metavar="AXIS=KIND[+FEEDFORWARD]@SECONDS",
        help="hand an axis over to a controller of KIND (as for --controller, e.g. "
        "x=pid+zpetc@20) at SECONDS, "
        "repeatable; bumpless, except for a plug-in without track(), which starts cold "
        "(default: the scenario's switches)",
    )
    p.add_argument(
        "--spawn",
        action="store_true",
        help="open the recording in the rerun viewer afterwards (needs --rrd; default: off)",
    )
    _debug(p)

    p = command("design", "design a controller from a model file and print JSON")
    p.add_argument(
        "model",
        help="model file (TOML with [plant], [internal_model], [design]) or a built-in model: "
        + ", ".join(builtin_names(DESIGN_DIR)),
    )
    p.add_argument(
        "--variant",
        choices=("exact", "paper"),
        default="exact",
        help="NMSS realization: exact separation or literal as printed",
    )
    p.add_argument(
        "--controller",
        choices=("nmss", "minimal"),
        default="nmss",
        help="NMSS disturbance-observer RC or the minimal-realization one (paper sec. 5.1)",
    )

    p = command(
        "analyze",
        "frequency-domain analysis of each axis's loop as run builds it (or a model file's, "
        "as design does): loop shapes L, S, T, PS, CS on the design model and the MJCF's "
        "linearization, margins, each harmonic's notch and learning factor, the noise gain, "
        "robust stability; DIR/analysis.json and one figure per quantity",
    )
    _source_arguments(
        p,
        "analyse",
        "plant=KIND, KIND one of " + ", ".join(MODEL_KIND_NAMES) + "; default: the "
        f"scenario's, or {DEFAULT_KIND}",
    )
    p.add_argument(
        "--out",
        required=True,
        type=_path,
        metavar="DIR",
        help="output directory (DIR/analysis.json and the figures); required",
    )
    p.add_argument(
        "--period",
        type=_period,
        metavar="SAMPLES",
        help="the cycle's period in samples to analyse the harmonics at (a belt at another "
        "speed: 194.17 is 3 %% faster); an NMSS that follows the belt is set to it "
        "(default: each controller's own, the task's 200)",
    )
    p.add_argument(
        "--no-figures",
        action="store_true",
        help="write analysis.json only (default: the figures too, with matplotlib)",
    )

    p = command(
        "export",
        "each axis's designed controller as standalone C99 (a state struct, init and step; "
        "the Python controller's bits): DIR/gantry_AXIS.h and .c, and DIR/export.json",
    )
    _source_arguments(
        p,
        "export",
        "plant=KIND, KIND one of " + ", ".join(MODEL_KIND_NAMES) + "; default: the "
        f"scenario's, or {DEFAULT_KIND}; on a gantry axis the kinds whose step is a compiled "
        f"kernel, {joined(COMPILED_KIND_NAMES, 'and')}, with or without "
        f"{joined((f'+{n}' for n in FEEDFORWARD_NAMES if n != 'none'), 'or')} feedforward, "
        "can be exported",
    )
    p.add_argument(
        "--out",
        required=True,
        type=_path,
        metavar="DIR",
        help="output directory for the C files; required",
    )

    p = command("identify", "frequency-response tests and model fit of the simulated axes")
    p.add_argument(
        "--axis",
        choices=(*AXIS_NAMES, "all"),
        default="all",
        help="the axis to identify, or all three (tested at once)",
    )
    p.add_argument(
        "--out",
        required=True,
        type=_path,
        metavar="DIR",
        help="output directory (DIR/<axis>/frf.csv, model.json); required",
    )
    p.add_argument("--seed", type=_nonnegative_int, default=0, help="seed of the sensor noise")
    p.add_argument(
        "--order",
        type=_order,
        action="append",
        metavar="[AXIS=]auto|P,Z",
        help="the fit's order: auto (the default: the order the held-out frequencies support, "
        "gantry_sim.identification.fit.select_order) or P poles (one at the origin) and Z "
        "zeros; for every axis, or one axis with AXIS= (repeat for each; the shipped models are "
        "the criterion's: x=5,4 y=5,4 z=3,1)",
    )
    p.add_argument(
        "--drive",
        choices=DRIVE_KINDS,
        default=DEFAULT_DRIVE,
        help=f"the axes' drives, with their rig's effects: {drives_text()} (models/README.md)",
    )

    p = command("reproduce", "reproduce a case study of the paper")
    p.add_argument(
        "case",
        choices=("case-study-1", "case-study-2", "all"),
        help="the case study: case-study-1 (paper sec. 4, the X axis's model in both unit "
        "readings, the harmonics and anti-windup studies, the MuJoCo X axis), case-study-2 "
        "(sec. 5: the NMSS and minimal designs and the minimal one with a deadbeat observer), "
        "or all (both, in DIR/case-study-1 and DIR/case-study-2)",
    )
    p.add_argument(
        "--out",
        required=True,
        type=_path,
        metavar="DIR",
        help="output directory (DIR/metrics.json, figures, recordings); required",
    )
    p.add_argument("--seed", type=_nonnegative_int, default=0, help="seed of the output noise")

    p = command("study", "run a study of the rig beyond the paper")
    p.add_argument(
        "study",
        choices=("rig-effects", "belt-speed", "baselines", "convergence"),
        help="rig-effects (nmss, minimal, pid, pid-ff, plugin-rc on every axis, on the servo "
        "drives with each of the rig's effects alone (friction, ripple, encoder, force limit, "
        "DAC), none and all, the noise off and on: the error at the X and Y reversals in cycles "
        "1, 10 and 30, the last cycle's RMS error and the motor forces), belt-speed (the NMSS "
        "with a fixed period, the NMSS following the belt, plugin-rc, under the "
        "belt-speed-step and belt-speed-wobble scenarios) or baselines (every kind with and "
        "without feedforward on the rig, noise off and on, and through the belt-speed step: "
        "DIR/baselines.md, the table) or convergence (the default scenario at physics steps "
        "from 1 ms to 0.05 ms: each axis's steady RMS error, peak and RMS motor force, time at "
        "the limit, the parts placed and the small-signal match to the published models; "
        "DIR/convergence.md, the table)",
    )
    p.add_argument(
        "--out",
        required=True,
        type=_path,
        metavar="DIR",
        help="output directory (DIR/metrics.json, DIR/STUDY.png); required",
    )
    p.add_argument("--seed", type=_nonnegative_int, default=0, help="seed of the sensor noise")
    p.add_argument(
        "--cycles",
        type=_positive_int,
        default=None,
        help="cycles of each rig-effects, baselines pick-and-place or convergence run (default: "
        "30 for rig-effects and convergence, 10 for baselines); the belt-speed runs last their "
        "scenarios' cycles",
    )

    p = command("bench", "run every benchmark and write DIR/bench.json")
    p.add_argument(
        "--out",
        required=True,
        type=_path,
        metavar="DIR",
        help="output directory (DIR/bench.json); required",
    )
    p.add_argument(
        "--against",
        metavar="PYTHON",
        default=None,
        help="also time gantry-sim run pick-and-place by the gantry-sim this Python "
        "interpreter imports (another version's environment, e.g. the commit before) beside "
        "this one's, in interleaved rounds: their real-time factors and ratio (default: this "
        "version alone)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="every benchmark once and short (runs of 4 s, one repeat): figures too noisy to "
        "quote, that show the benchmarks run (default: the full benchmarks, about 3 minutes)",
    )

    p = command(
        "sweep",
        "a robustness sweep: a grid of scenario settings times Monte Carlo rigs, on every core "
        "or on a Dask cluster",
    )
    p.add_argument(
        "spec",
        help="sweep spec file (TOML: [sweep], [grid], [monte_carlo]; docs/guides/sweeps.md)",
    )
    p.add_argument(
        "--out",
        required=True,
        type=_path,
        metavar="DIR",
        help="output directory (DIR/results.csv, sweep.json, plots/, worst/); required",
    )
    p.add_argument(
        "--workers",
        type=_positive_int,
        metavar="N",
        help="worker processes of the local pool, at most 4 per core, and no more are "
        "started than the sweep has cases (default: one per core)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the cases on a Dask cluster: tcp://HOST:PORT of a running scheduler, or "
        "local:N to start one of N local worker processes (needs the cluster extra; default: "
        "the local process pool)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="run only the cases that have no row in DIR/results.csv yet, with the same spec "
        "(default: a directory that holds a sweep is refused)",
    )
    p.add_argument(
        "--record-worst",
        type=_nonnegative_int,
        default=0,
        metavar="K",
        help="re-run the K worst cases by --worst-by with a rerun recording, into DIR/worst/",
    )
    p.add_argument(
        "--worst-by",
        metavar="FIGURE",
        help="the results.csv column that ranks the cases for --record-worst "
        "(last_cycle_rms_error_x, max_abs_error_y, parts_placed, ...: the highest value is "
        "the worst, the fewest parts the worst); required with --record-worst",
    )
    p.add_argument(
        "--no-plots",
        action="store_true",
        help="draw no distribution plots (default: drawn into DIR/plots/ when matplotlib is "
        "installed)",
    )
    _debug(p)
    return parser
