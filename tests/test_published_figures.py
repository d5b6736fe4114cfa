"""The figures the README and the analysis guide publish are what their commands measure, at
the rounding they are printed with.

Each figure is read from the page itself (not copied here), and the command beside it is run
as a user runs it: `gantry-sim run pick-and-place` (the default run: C kernels, servo drives,
the rig's effects, noise) and `gantry-sim analyze pick-and-place --axis all`. A page edited
without re-measuring, or a change that moves a published figure, fails here."""

from __future__ import annotations

import json
import os
import re
from decimal import Decimal
from pathlib import Path

import pytest

from gantry_sim.cli import main

ROOT = Path(__file__).resolve().parents[1]
NUMBER = r"-?\d+(?:\.\d+)?"


def _prose(path: Path) -> str:
    """The page with its line breaks folded, so a sentence reads as one line."""
    return re.sub(r"\s+", " ", path.read_text())


def _agrees(printed: str, value: float) -> bool:
    """True when ``value``, rounded to the significant digits of ``printed``, reads as it.

    "20" has two significant digits (19.9 prints as 20), "0.031" two, "3.5" two."""
    digits = len(printed.lstrip("-").replace(".", "").lstrip("0")) or 1
    return Decimal(f"{value:.{digits}g}") == Decimal(printed)


def test_agrees_reads_the_rounding_as_printed():
    assert _agrees("20", 19.9) and not _agrees("20", 19.4)
    assert _agrees("0.031", 0.03052) and not _agrees("0.031", 0.0316)
    assert _agrees("-12.3", -12.34) and _agrees("166", 165.6) and _agrees("0.01", 0.0103)
    assert not _agrees("5.6", 5.66)


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("published") / "run"
    assert main(["run", "pick-and-place", "--out", str(out)]) == 0
    return json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="module")
def analysis(tmp_path_factory):
    out = tmp_path_factory.mktemp("published") / "analysis"
    assert (
        main(["analyze", "pick-and-place", "--axis", "all", "--out", str(out), "--no-figures"]) == 0
    )
    return json.loads((out / "analysis.json").read_text())


def test_the_readmes_default_run_is_what_the_run_measures(default_run):
    text = _prose(ROOT / "README.md")
    found = re.search(
        rf"tracks X/Y/Z at ({NUMBER})/({NUMBER})/({NUMBER}) um RMS \(steady\), picks all "
        rf"(\d+) parts and places (\d+) .*? peak at ({NUMBER})/({NUMBER})/({NUMBER}) N, "
        rf"({NUMBER})/({NUMBER})/({NUMBER}) N RMS \(`gantry-sim run pick-and-place`",
        text,
    )
    assert found, "the README's sentence on the default run is not where this test reads it"
    steady, (picked, placed), peak, rms = (
        found.groups()[0:3],
        found.groups()[3:5],
        found.groups()[5:8],
        found.groups()[8:11],
    )
    for i, axis in enumerate("xyz"):
        assert _agrees(steady[i], default_run["axes"][axis]["steady_rms_error"] * 1e6), axis
        assert _agrees(peak[i], default_run["drives"][axis]["peak_force_n"]), axis
        assert _agrees(rms[i], default_run["drives"][axis]["rms_force_n"]), axis
    assert default_run["task"]["parts_picked"] == int(picked)
    assert default_run["task"]["parts_placed"] == int(placed)
    assert default_run["complete"] is True


TABLE_ROW = re.compile(
    rf"^\| (X|Y|Z) \| ({NUMBER}) dB at ({NUMBER}) Hz \| ({NUMBER}) deg at ({NUMBER}) Hz \| "
    rf"({NUMBER}) ms \| ({NUMBER}) at ({NUMBER}) Hz \| ({NUMBER}) \| "
    rf"({NUMBER}) \(({NUMBER}) at ({NUMBER}) Hz\) \| ({NUMBER}) \| ({NUMBER}), ({NUMBER}) \|$",
    re.M,
)


def _harmonic(report: dict, h: int) -> dict:
    return next(item for item in report["harmonics"] if item["h"] == h)


def test_the_analysis_guides_table_is_what_analyze_measures(analysis):
    rows = TABLE_ROW.findall((ROOT / "docs" / "guides" / "analysis.md").read_text())
    assert [row[0] for row in rows] == ["X", "Y", "Z"]
    for row in rows:
        report = analysis["axes"][row[0].lower()]
        m, robust = report["margins"], report["robust_stability"]
        measured = [
            m["gain_margin_db"],
            m["phase_crossover_hz"],
            m["phase_margin_deg"],
            m["gain_crossover_hz"],
            m["delay_margin_s"] * 1e3,
            m["modulus_margin"],
            m["modulus_margin_hz"],
            report["noise_gain"]["rms_gain"],
            robust["margin"],
            robust["max_relative_error"],
            robust["max_relative_error_hz"],
            robust["uniform_tolerance"],
            _harmonic(report, 1)["learning_factor"],
            _harmonic(report, 3)["learning_factor"],
        ]
        for printed, value in zip(row[1:], measured, strict=True):
            assert _agrees(printed, value), (row[0], printed, value)


def test_the_analysis_guides_prose_on_x_is_what_analyze_measures(analysis):
    text = _prose(ROOT / "docs" / "guides" / "analysis.md")
    x = analysis["axes"]["x"]
    factor = re.search(
        rf"Every one of X's (\w+) harmonics has a learning factor of ({NUMBER}):", text
    )
    assert factor and factor.group(1) == "ten" and len(x["harmonics"]) == 10
    assert all(_agrees(factor.group(2), item["learning_factor"]) for item in x["harmonics"])
    gain = re.search(rf"X's noise gain, .*? is ({NUMBER}):", text)
    assert gain and _agrees(gain.group(1), x["noise_gain"]["rms_gain"])
    share = re.search(
        rf"around the ten harmonics carry ({NUMBER}) % of that noise power, ({NUMBER}) to "
        rf"({NUMBER}) % each",
        text,
    )
    assert share
    shares = [100 * item["noise_share"] for item in x["harmonics"]]
    assert _agrees(share.group(1), sum(shares))
    assert float(share.group(2)) <= min(shares) and max(shares) <= float(share.group(3))
    band = re.search(
        rf"On `pick-and-place` X, Y and Z read ({NUMBER}), ({NUMBER}) and ({NUMBER})\.", text
    )
    assert band
    for i, axis in enumerate("xyz"):
        margin = analysis["axes"][axis]["robust_stability"]["error_band_margin"]
        assert _agrees(band.group(1 + i), margin), axis


def _baselines_rows(labels=None) -> tuple[dict, list[str]]:
    """The study's metrics, and its tables' rows as it prints them."""
    from gantry_sim.paper.baselines_study import BASELINES, baselines_study, table

    chosen = tuple(b for b in BASELINES if labels is None or b[0] in labels)
    metrics = baselines_study(baselines=chosen)
    lines = table(metrics).splitlines()
    rows = [
        line
        for line in lines
        if line.startswith("| ") and "---" not in line and not line.startswith("| controller")
    ]
    return metrics, rows


def test_the_baselines_pages_rows_for_zpetc_are_what_the_study_measures():
    """Three of the study's baselines (the NMSS and the PID, each with ZPETC, and the PID with
    the ZPETC of the published models), run as the study runs them: their rows of both
    tables on the page are what the study prints. And the identification's purpose (issue
    32): the PID with the identified models' ZPETC tracks Y within 2 times what it does with
    the published Y model's, noise off and on."""
    page = (ROOT / "docs" / "explanation" / "baselines.md").read_text().splitlines()
    metrics, rows = _baselines_rows(
        {"nmss + zpetc", "pid-ff (zpetc)", "pid-ff (zpetc), published models"}
    )
    assert len(rows) == 9
    for row in rows:
        assert row in page, row
    for noise in (0.0, 10e-6):
        by = {r["controller"]: r for r in metrics["rows"] if r["noise_std_m"] == noise}
        identified = by["pid-ff (zpetc)"]["last_cycle_rms_y"]
        published = by["pid-ff (zpetc), published models"]["last_cycle_rms_y"]
        assert by["pid-ff (zpetc), published models"]["model"] == "reference"
        assert identified <= 2 * published, (noise, identified, published)


@pytest.mark.slow
@pytest.mark.skipif(
    os.environ.get("GANTRY_FULL_STUDIES") != "1",
    reason="the whole baselines study (about 60 s): GANTRY_FULL_STUDIES=1 runs it",
)
def test_the_baselines_pages_tables_and_the_readme_are_what_the_study_measures():
    """The whole study (about 60 s; outside the default run, which checks two of its
    baselines above, with ``GANTRY_FULL_STUDIES=1``): every row of the page's two tables,
    and the README's last-cycle figures of the NMSS and the PID with ZPETC."""
    page = (ROOT / "docs" / "explanation" / "baselines.md").read_text().splitlines()
    metrics, rows = _baselines_rows()
    assert len(rows) == 33
    for row in rows:
        assert row in page, row
    readme = _prose(ROOT / "README.md")
    found = re.search(
        rf"last cycle X/Y/Z: ({NUMBER})/({NUMBER})/({NUMBER}) um against ({NUMBER})/({NUMBER})/"
        rf"({NUMBER}) um",
        readme,
    )
    assert found
    off = {r["controller"]: r for r in metrics["rows"] if r["noise_std_m"] == 0.0}
    for i, axis in enumerate("xyz"):
        assert _agrees(found.group(1 + i), off["nmss + zpetc"][f"last_cycle_rms_{axis}"] * 1e6)
        assert _agrees(found.group(4 + i), off["pid-ff (zpetc)"][f"last_cycle_rms_{axis}"] * 1e6)
