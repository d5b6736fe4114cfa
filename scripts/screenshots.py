"""Screenshots of real recordings in the real rerun viewer, for the README.

Runs ``gantry-sim run`` with a recording for each scenario of :data:`SCENARIOS` (its default
length), then opens each recording in the viewer that rerun-sdk installs once per tab and
saves what the viewer drew to ``docs/screenshots/NAME.png``. The default tab is the
recording opened alone, as ``rerun FILE.rrd`` opens it (with the blueprint the recording
sends); each other tab is the recording with a variant of that same blueprint which only
opens that tab and its timeline
(:func:`gantry_sim.output.recording.opened.save_variant`), what a user sees on clicking
the tab and choosing the timeline. Beside each image, ``NAME.json``: the scenario, its length, and
its run's figures (:func:`gantry_sim.output.summary.summary_figures`, and their digest),
which ``tests/test_screenshots.py`` checks against a fresh run of the scenario, so that a
screenshot of a run that is no longer the default fails the tests.

For ``pick-and-place`` the names are ``default`` (the ``axes`` tab, what a recording opens
on), ``learning`` (``learning across cycles`` on the ``phase`` timeline), ``per-cycle``
(on the ``cycle`` timeline), ``gantry-3d`` and ``controllers``; for another scenario the same
with the scenario's name in front (``belt-speed-step-default``, ...).

Needs no GPU: the viewer renders with Vulkan on Mesa's lavapipe (CPU) into a virtual X
display. On Debian: ``apt-get install xvfb mesa-vulkan-drivers libvulkan1 x11-utils
imagemagick``. The script starts ``Xvfb :99`` itself when ``DISPLAY`` is unset (and stops it
at the end; with ``DISPLAY`` set it uses that server, where the pointer may leave a
tooltip), finds the lavapipe ICD file, and downscales each capture to 1280 px wide with
ImageMagick's ``convert`` (a 192-colour palette). About 20 s to 2 min per screenshot on the
CPU rasterizer.

Usage: python scripts/screenshots.py [--out docs/screenshots] [--scenario NAME ...]
    [--only TAB ...] [--keep DIR]
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from gantry_sim.output.recording import CYCLE, PHASE, TIMELINE
from gantry_sim.output.recording.opened import save_variant
from gantry_sim.output.summary import summary_digest, summary_figures

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ("pick-and-place", "belt-speed-step")
VIEWS = {  # name: (tab, timeline)
    "default": ("axes", TIMELINE),
    "learning": ("learning across cycles", PHASE),
    "per-cycle": ("per-cycle RMS and peak", CYCLE),
    "gantry-3d": ("gantry 3D", TIMELINE),
    "controllers": ("controllers", TIMELINE),
}
ICD_GLOBS = ("/usr/share/vulkan/icd.d/lvp_icd*.json", "/etc/vulkan/icd.d/lvp_icd*.json")


def image_name(scenario: str, view: str) -> str:
    """The file name (without .png) of ``view``'s screenshot of ``scenario``."""
    return view if scenario == SCENARIOS[0] else f"{scenario}-{view}"


def _lavapipe() -> str:
    for pattern in ICD_GLOBS:
        found = sorted(glob.glob(pattern))
        if found:
            return found[0]
    sys.exit("no lavapipe ICD file (lvp_icd*.json): apt-get install mesa-vulkan-drivers")


def _display(env: dict) -> subprocess.Popen | None:
    """Start Xvfb :99 unless a display is already set; returns the process started."""
    if env.get("DISPLAY"):
        return None
    if shutil.which("Xvfb") is None:
        sys.exit("no DISPLAY and no Xvfb: apt-get install xvfb")
    # The pointer starts at the screen's centre and the viewer shows a tooltip where it
    # hovers: a wide, low screen puts it over the top bar's empty middle. The viewer draws
    # its whole window (--window-size) whatever the screen's size.
    proc = subprocess.Popen(
        ["Xvfb", ":99", "-screen", "0", "3840x48x24"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    time.sleep(2.0)
    if proc.poll() is not None:
        sys.exit("Xvfb :99 did not start (another X server on :99?); set DISPLAY instead")
    env["DISPLAY"] = ":99"
    return proc


def _record(work: Path, scenario: str) -> tuple[Path, Path]:
    """Run ``scenario`` at its default length with a recording: (recording, run directory)."""
    rrd, out = work / f"{scenario}.rrd", work / scenario
    subprocess.run(
        [sys.executable, "-m", "gantry_sim", "run", scenario, "--out", str(out), "--rrd", str(rrd)],
        check=True,
    )
    return rrd, out


def _shoot(rrd: Path, rbl: Path | None, raw: Path, env: dict) -> None:
    """The viewer's capture of ``rrd`` (with the blueprint ``rbl``, or the recording's own)."""
    viewer = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    subprocess.run(
        [
            viewer,
            "--bind",
            "127.0.0.1",
            "--renderer",
            "vulkan",
            "--window-size",
            "1920x1080",
            "--screenshot-to",
            str(raw),
            str(rrd),
            *([str(rbl)] if rbl is not None else []),
        ],
        env=env,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        timeout=600,
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "screenshots")
    p.add_argument("--scenario", action="append", choices=SCENARIOS, help="default: all")
    p.add_argument("--only", action="append", choices=list(VIEWS), help="default: every tab")
    p.add_argument("--keep", type=Path, help="keep the recordings and raw captures here")
    p.add_argument("--width", type=int, default=1280, help="width of the saved PNGs (px)")
    args = p.parse_args(argv)
    env = dict(os.environ)
    env["VK_ICD_FILENAMES"] = _lavapipe()
    env.pop("WAYLAND_DISPLAY", None)
    xvfb = _display(env)
    work = Path(args.keep or tempfile.mkdtemp(prefix="gantry-screenshots-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        for scenario in args.scenario or SCENARIOS:
            rrd, run = _record(work, scenario)
            summary = json.loads((run / "summary.json").read_text())
            source = {
                "scenario": scenario,
                "command": f"gantry-sim run {scenario} --rrd FILE",
                "sim_time_s": summary["sim_time_s"],
                "summary_digest": summary_digest(summary),
                "summary_figures": summary_figures(summary),
            }
            for view in args.only or VIEWS:
                tab, timeline = VIEWS[view]
                name = image_name(scenario, view)
                rbl = None  # the default tab: the recording alone, as a user opens it
                if view != "default":
                    rbl = work / f"{name}.rbl"
                    save_variant(rrd, rbl, active_tab=tab, timeline=timeline)
                raw = work / f"{name}-raw.png"
                _shoot(rrd, rbl, raw, env)
                out = args.out / f"{name}.png"
                subprocess.run(
                    [
                        "convert",
                        str(raw),
                        "-resize",
                        f"{args.width}x",
                        "-strip",
                        "-colors",
                        "192",  # a palette: a third of the size, no visible loss on the UI
                        f"PNG8:{out}",
                    ],
                    check=True,
                )
                (args.out / f"{name}.json").write_text(
                    json.dumps({**source, "tab": tab, "timeline": timeline}, indent=2) + "\n"
                )
                print(f"{out} ({out.stat().st_size / 1e3:.0f} kB)", flush=True)
    finally:
        if xvfb is not None:
            xvfb.terminate()
            xvfb.wait(timeout=10)
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
