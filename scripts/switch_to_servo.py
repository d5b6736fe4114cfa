"""Switch the gantry's default drives to the servo drives (models/README.md, "The servo
drives"), re-identify, rewrite the golden files and re-run the studies.

Without ``--apply`` it prints the steps and changes nothing. With ``--apply`` it runs them in
order, stopping at the first that fails:

1. ``gantry_sim/rig/servo.py``: ``DEFAULT_DRIVE = "servo"`` (a scenario without ``[rig]
   drive``, ``GantryPhysics()``, and so every default run, design and study, then use
   models/scene-servo.xml and its rig's effects);
2. ``gantry-sim identify --drive servo`` into ``gantry_sim/identification/identified`` (the
   models the controllers are designed from);
3. the golden files, ``GANTRY_GOLDEN_WRITE=1 python -m pytest
   tests/test_gantry_sim/test_golden.py``;
4. the studies and the built-in pick-and-place runs with NMSS and PID, noise off and on, into
   ``--out`` (each run's summary.json holds its motor force figures).

What is left to a reviewer after it: the figures quoted in README.md and models/README.md, and
the tests whose expectations name the ideal-damper drives (test_model.py's, test_fit.py's).
Usage: python scripts/switch_to_servo.py [--apply] [--out DIR]
"""

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SERVO = ROOT / "gantry_sim" / "rig" / "servo.py"


def steps(out: Path) -> list[tuple[str, list[str] | None, dict]]:
    py = [sys.executable, "-m"]
    runs = []
    for scenario in ("pick-and-place-servo", "pick-and-place-servo-noisy"):
        for kind in ("nmss", "pid"):
            options = [] if kind == "nmss" else [f"--controller={a}=pid" for a in "xyz"]
            runs.append(
                (
                    f"run {scenario} with {kind}",
                    [
                        *py,
                        "gantry_sim",
                        "run",
                        scenario,
                        *options,
                        "--out",
                        str(out / f"{scenario}-{kind}"),
                    ],
                    {},
                )
            )
    return [
        ("set DEFAULT_DRIVE = 'servo' in gantry_sim/rig/servo.py", None, {}),
        (
            "re-identify the axes on the servo drives",
            [
                *py,
                "gantry_sim",
                "identify",
                "--drive",
                "servo",
                "--out",
                str(ROOT / "gantry_sim" / "identification" / "identified"),
            ],
            {},
        ),
        (
            "rewrite the golden files",
            [*py, "pytest", "-q", "tests/test_gantry_sim/test_golden.py"],
            {"GANTRY_GOLDEN_WRITE": "1"},
        ),
        (
            "study rig-effects",
            [*py, "gantry_sim", "study", "rig-effects", "--out", str(out / "rig-effects")],
            {},
        ),
        (
            "study belt-speed",
            [*py, "gantry_sim", "study", "belt-speed", "--out", str(out / "belt-speed")],
            {},
        ),
        *runs,
    ]


def set_default() -> None:
    text = SERVO.read_text()
    new, n = re.subn(
        r'^DEFAULT_DRIVE = "ideal-damper"$', 'DEFAULT_DRIVE = "servo"', text, flags=re.M
    )
    if n != 1:
        raise SystemExit(f'{SERVO}: no line DEFAULT_DRIVE = "ideal-damper" to switch')
    SERVO.write_text(new)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--apply", action="store_true", help="run the steps (default: list them)")
    parser.add_argument(
        "--out",
        type=Path,
        default=ROOT / "runs" / "servo-switch",
        help="where the studies and runs go",
    )
    args = parser.parse_args()
    for i, (what, command, env) in enumerate(steps(args.out), 1):
        shown = " ".join(command) if command else "(edit)"
        prefix = " ".join(f"{k}={v}" for k, v in env.items())
        print(f"{i}. {what}: {prefix + ' ' if prefix else ''}{shown}", flush=True)
        if not args.apply:
            continue
        if command is None:
            set_default()
            continue
        done = subprocess.run(command, cwd=ROOT, env={**os.environ, **env}, check=False)
        if done.returncode != 0:
            raise SystemExit(f"step {i} failed ({what}): exit code {done.returncode}")


if __name__ == "__main__":
    main()
