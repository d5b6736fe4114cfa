"""Screenshots of a real recording in the real rerun viewer, for the README.

Runs ``gantry-sim run pick-and-place`` with a recording, then opens it in the viewer that
rerun-sdk installs once per view, each time with a blueprint that opens that view's tab
(and timeline), and saves what the viewer drew:

- ``docs/screenshots/default.png``: the ``axes`` tab (what the recording opens on);
- ``docs/screenshots/learning.png``: ``learning across cycles`` on the ``phase`` timeline;
- ``docs/screenshots/gantry-3d.png``: ``gantry 3D``.

Needs no GPU: the viewer renders with Vulkan on Mesa's lavapipe (CPU) into a virtual X
display. On Debian: ``apt-get install xvfb mesa-vulkan-drivers libvulkan1 x11-utils
imagemagick``. The script starts ``Xvfb :99`` itself when ``DISPLAY`` is unset (and stops it
at the end; with ``DISPLAY`` set it uses that server, where the pointer may leave a
tooltip), finds the lavapipe ICD file, and downscales each capture to 1280 px wide with
ImageMagick's ``convert`` (a 192-colour palette). About 20 s per screenshot on the CPU
rasterizer, after a 60 s run.

Usage: python scripts/screenshots.py [--out docs/screenshots] [--cycles 30] [--keep DIR]
"""

from __future__ import annotations

import argparse
import glob
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from gantry_sim.output.recording import APPLICATION_ID, PHASE, TIMELINE, blueprint
from gantry_sim.rig.mjcf import drive_range

ROOT = Path(__file__).resolve().parent.parent
CYCLE_S = 2.0  # the pick-and-place cycle
VIEWS = {  # file name: (tab, timeline)
    "default": ("axes", TIMELINE),
    "learning": ("learning across cycles", PHASE),
    "gantry-3d": ("gantry 3D", TIMELINE),
}
ICD_GLOBS = ("/usr/share/vulkan/icd.d/lvp_icd*.json", "/etc/vulkan/icd.d/lvp_icd*.json")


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


def _record(work: Path, cycles: int) -> Path:
    rrd = work / "pick-and-place.rrd"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "gantry_sim",
            "run",
            "pick-and-place",
            "--cycles",
            str(cycles),
            "--out",
            str(work / "run"),
            "--rrd",
            str(rrd),
        ],
        check=True,
    )
    return rrd


def _shoot(rrd: Path, rbl: Path, raw: Path, env: dict) -> None:
    viewer = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    subprocess.run(
        [
            viewer,
            "--renderer",
            "vulkan",
            "--window-size",
            "1920x1080",
            "--screenshot-to",
            str(raw),
            str(rrd),
            str(rbl),
        ],
        env=env,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        timeout=300,
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "screenshots")
    p.add_argument("--cycles", type=int, default=30)
    p.add_argument("--keep", type=Path, help="keep the recording and raw captures here")
    p.add_argument("--width", type=int, default=1280, help="width of the saved PNGs (px)")
    args = p.parse_args(argv)
    env = dict(os.environ)
    env["VK_ICD_FILENAMES"] = _lavapipe()
    env.pop("WAYLAND_DISPLAY", None)
    xvfb = _display(env)
    work = Path(args.keep or tempfile.mkdtemp(prefix="gantry-screenshots-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        rrd = _record(work, args.cycles)
        args.out.mkdir(parents=True, exist_ok=True)
        for name, (tab, timeline) in VIEWS.items():
            rbl = work / f"{name}.rbl"
            blueprint(
                with_scene=True,
                cycle_period=CYCLE_S,
                limits=drive_range("x"),
                active_tab=tab,
                timeline=timeline,
            ).save(APPLICATION_ID, str(rbl))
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
            print(f"{out} ({out.stat().st_size / 1e3:.0f} kB)")
    finally:
        if xvfb is not None:
            xvfb.terminate()
            xvfb.wait(timeout=10)
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
