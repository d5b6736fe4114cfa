"""MkDocs hooks: the reference pages generated from the code at build time.

A page asks for generated content with a marker line:

- ``<!-- gantry:config KIND -->``: the keys of one kind of configuration file (``scenario``,
  ``loop-scenario``, ``model-file``, ``sweep``) from the schema, with their descriptions
  (:mod:`gantry_sim.config.reference`);
- ``<!-- gantry:cli -->``: every command's ``--help``, from the argparse parser;
- ``<!-- gantry:outputs -->``: a run directory's files, ``series.json``'s columns and every
  key of ``summary.json`` with its unit, from a one-cycle run made now;
- ``<!-- gantry:fit-errors -->``: the shipped identified models' fit errors;
- ``<!-- gantry:identified-models -->``: the shipped models' orders, their candidates'
  held-out errors and their error bands;
- ``<!-- gantry:include PATH -->``: a file of the repository (its headings one level down).

:func:`generate` is what the hook applies; the test suite calls it too.
"""

from __future__ import annotations

import argparse
import json
import re
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
_MARKER = re.compile(r"^<!-- gantry:([\w-]+)(?: ([^ ]+))? -->$", re.MULTILINE)


def config_tables():
    """The schema of each kind of configuration file, by kind."""
    from gantry_sim.config.model_file import MODEL_FILE
    from gantry_sim.config.scenario import GANTRY_SCENARIO, TRANSFER_FUNCTION_SCENARIO
    from gantry_sim.sweep.spec import SWEEP

    return {
        "scenario": GANTRY_SCENARIO,
        "loop-scenario": TRANSFER_FUNCTION_SCENARIO,
        "model-file": MODEL_FILE,
        "sweep": SWEEP,
    }


def config_reference(kind: str) -> str:
    from gantry_sim.config.descriptions import DESCRIPTIONS
    from gantry_sim.config.reference import markdown

    return markdown(config_tables()[kind], DESCRIPTIONS[kind])


def cli_reference() -> str:
    from gantry_sim.cli.parser import build_parser

    parser = build_parser()
    parts = ["```text", parser.format_help().rstrip(), "```", ""]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                parts += [f"## gantry-sim {name}", "", "```text", sub.format_help().rstrip()]
                parts += ["```", ""]
    return "\n".join(parts)


def _flatten(value, prefix: str = ""):
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _flatten(v, f"{prefix}.{k}" if prefix else k)
    else:
        yield prefix, value


def _unit(units: dict, key: str) -> str:
    parts = key.split(".")
    if parts[0] == "axes" and len(parts) >= 3:
        parts = ["axes", parts[2]]
    node = units
    for p in parts:
        if isinstance(node, dict) and p in node:
            node = node[p]
        elif isinstance(node, str):
            return node
        else:
            return ""
    return node if isinstance(node, str) else ""


def outputs_reference() -> str:
    from gantry_sim.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        code = main(["run", "pick-and-place", "--cycles", "1", "--out", str(out)])
        if code != 0:
            raise RuntimeError(f"the one-cycle run for the outputs reference exited {code}")
        files = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
        summary = json.loads((out / "summary.json").read_text())
        series = json.loads((out / "series.json").read_text())
    lines = [
        "Files of a run directory (a one-cycle `pick-and-place` run, made as this page was built):",
        "",
    ]
    lines += [f"- `{name}`" for name in files]
    lines += [
        "",
        "### `series.json`: the columns of `series.f64`",
        "",
        "| column | unit |",
        "| --- | --- |",
    ]
    lines += [f"| `{c}` | {series['units'].get(c, '')} |" for c in series["columns"]]
    units = summary.get("units", {})
    lines += [
        "",
        "### `summary.json`",
        "",
        "| key | unit | value in that run |",
        "| --- | --- | --- |",
    ]
    for key, value in _flatten({k: v for k, v in summary.items() if k != "units"}):
        shown = json.dumps(value)
        if len(shown) > 60:
            shown = shown[:57] + "..."
        lines.append(f"| `{key}` | {_unit(units, key)} | `{shown}` |")
    return "\n".join(lines) + "\n"


def fit_errors() -> str:
    rows = [
        "| axis | order (poles/zeros) | largest magnitude error | largest phase error | "
        "RMS magnitude error |",
        "| --- | --- | --- | --- | --- |",
    ]
    for axis in "xyz":
        path = ROOT / "gantry_sim" / "identification" / "identified" / axis / "model.json"
        prov = json.loads(path.read_text())["provenance"]
        e, o = prov["fit_error"], prov["orders"]
        rows.append(
            f"| {axis.upper()} | {o['poles']}/{o['zeros']} | {e['max_db']:.3f} dB | "
            f"{e['max_deg']:.3f} degrees | {e['rms_db']:.4f} dB |"
        )
    return "\n".join(rows) + "\n"


def identified_models() -> str:
    """Each shipped model's order, how it was chosen (every candidate's held-out error), its
    fit error and its error band, read from its model file."""
    out = []
    for axis in "xyz":
        path = ROOT / "gantry_sim" / "identification" / "identified" / axis / "model.json"
        prov = json.loads(path.read_text())["provenance"]
        orders, err, band = prov["orders"], prov["fit_error"], prov["error_band"]
        out += [
            f"### {axis.upper()}: {orders['poles']} poles (one at the origin), "
            f"{orders['zeros']} zero{'' if orders['zeros'] == 1 else 's'}",
            "",
            f"Fit error on the {len(band['freq_hz'])} test frequencies: at most "
            f"{err['max_db']:.3f} dB and {err['max_deg']:.3f} degrees. Error band (the fit's "
            "residual plus two standard deviations of the point, relative): at most "
            f"{100 * max(band['relative']):.2f} % (at "
            f"{band['freq_hz'][band['relative'].index(max(band['relative']))]:g} Hz); the "
            f"points' own standard deviation at most {100 * max(band['std_relative']):.3f} %.",
            "",
        ]
        selection = orders["selection"]
        p, z = selection["chosen"]
        if orders["given"]:
            out += [
                f"The order was given (`--order`). The criterion chooses {p} poles and {z} "
                f"zero{'' if z == 1 else 's'}: {selection['criterion']}.",
                "",
            ]
        else:
            out += [f"Chosen as {selection['criterion']}.", ""]
        out += [
            "The candidates, by held-out error (dB and degrees / 5, RMS), the supported ones:",
            "",
            "| poles | zeros | coefficients | held-out RMS | held-out max | AIC | |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        supported = [c for c in selection["candidates"] if c["supported"]]
        for c in sorted(supported, key=lambda c: c["held_out_rms"]):
            mark = []
            if (c["poles"], c["zeros"]) == (orders["poles"], orders["zeros"]):
                mark.append("**shipped**")
            if [c["poles"], c["zeros"]] == selection["chosen"]:
                mark.append("the criterion's choice")
            mark = ", ".join(mark)
            out.append(
                f"| {c['poles']} | {c['zeros']} | {c['coefficients']} | "
                f"{c['held_out_rms']:.4f} | {c['held_out_max_db']:.3f} dB, "
                f"{c['held_out_max_deg']:.2f} deg | {c['aic']:.1f} | {mark} |"
            )
        refused = [c for c in selection["candidates"] if not c["supported"]]
        out += [
            "",
            f"Not supported by the data ({len(refused)} of {len(selection['candidates'])}): "
            + "; ".join(f"{c['poles']}/{c['zeros']}: {c['reason']}" for c in refused[:4])
            + ("; ..." if len(refused) > 4 else "")
            + ".",
            "",
        ]
    return "\n".join(out)


def include(path: str) -> str:
    text = (ROOT / path).read_text(encoding="utf-8")
    return re.sub(r"^(#+) ", lambda m: "#" + m.group(1) + " ", text, flags=re.MULTILINE)


def generate(markdown: str) -> str:
    """``markdown`` with every marker replaced by what it asks for."""

    def replace(m: re.Match) -> str:
        what, arg = m.group(1), m.group(2)
        if what == "config":
            return config_reference(arg)
        if what == "cli":
            return cli_reference()
        if what == "outputs":
            return outputs_reference()
        if what == "include":
            return include(arg)
        if what == "fit-errors":
            return fit_errors()
        if what == "identified-models":
            return identified_models()
        raise ValueError(f"unknown marker gantry:{what}")

    return _MARKER.sub(replace, markdown)


def on_page_markdown(markdown, page, config, files):  # MkDocs hook
    return generate(markdown)
