"""The ``gantry-sim`` argument parser. It imports no command: the names of the built-in
scenarios and models are the file names in :mod:`gantry_sim.config.builtin`'s folders."""

from __future__ import annotations

import argparse

from .. import __version__
from ..config.builtin import DESIGN_DIR, SCENARIO_DIR, builtin_names
from ..design.names import KIND_NAMES

__all__ = ["build_parser"]

EPILOG = (
    "exit codes: 0 success; 1 a run fault, an unstable design or a failed write; "
    "2 bad input; 130 and 143 interrupted by SIGINT and SIGTERM"
)


def _nonnegative_int(text: str) -> int:
    try:
        value = int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number; got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0; got {value}")
    return value


def _positive_int(text: str) -> int:
    value = _nonnegative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1; got {value}")
    return value


def _path(text: str) -> str:
    if not text:
        raise argparse.ArgumentTypeError("must not be empty")
    return text


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gantry-sim",
        description="Repetitive control of a gantry robot: run, design, identify, reproduce "
        "the paper, benchmark.",
        epilog=EPILOG,
    )
    parser.add_argument("--version", action="version", version=f"gantry-sim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, help: str) -> argparse.ArgumentParser:
        return sub.add_parser(
            name,
            help=help,
            description=help,
            epilog=EPILOG,
            formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        )

    p = command("run", "a headless gantry run, with an optional rerun recording")
    p.add_argument(
        "scenario",
        help="scenario file (TOML) or built-in scenario: " + ", ".join(builtin_names(SCENARIO_DIR)),
    )
    p.add_argument("--out", default="runs/latest", type=_path, help="output directory")
    p.add_argument("--rrd", type=_path, help="write a rerun recording to this file")
    p.add_argument(
        "--seed", type=_nonnegative_int, help="seed of the sensor noise (default: the scenario's)"
    )
    p.add_argument(
        "--cycles", type=_positive_int, help="number of cycles (default: the scenario's)"
    )
    p.add_argument(
        "--controller",
        action="append",
        default=[],
        metavar="AXIS=KIND",
        help="controller of an axis (repeatable), KIND one of " + ", ".join(KIND_NAMES),
    )
    p.add_argument(
        "--switch",
        action="append",
        default=[],
        metavar="AXIS=KIND@SECONDS",
        help="hand an axis over to another controller during the run, bumpless (repeatable)",
    )
    p.add_argument(
        "--spawn", action="store_true", help="open the recording in the rerun viewer afterwards"
    )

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

    p = command("identify", "frequency-response tests and model fit of the simulated axes")
    p.add_argument(
        "--axis", choices=("x", "y", "z", "all"), default="all", help="the axis to identify"
    )
    p.add_argument(
        "--out", required=True, type=_path, help="output directory (DIR/<axis>/frf.csv, model.json)"
    )
    p.add_argument("--seed", type=_nonnegative_int, default=0, help="seed of the sensor noise")

    p = command("reproduce", "reproduce a case study of the paper")
    p.add_argument(
        "case",
        choices=("case-study-1", "case-study-2", "all"),
        help="the case study (paper sec. 4 or 5), or both",
    )
    p.add_argument("--out", required=True, type=_path, help="output directory (metrics.json)")
    p.add_argument("--seed", type=_nonnegative_int, default=0, help="seed of the output noise")

    p = command("bench", "run every benchmark and write DIR/bench.json")
    p.add_argument("--out", required=True, type=_path, help="output directory (bench.json)")
    return parser
