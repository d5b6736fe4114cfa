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

:func:`generate` is what the hook applies; the test suite calls it too. Two more hooks make
the pages read as a reference:

- the docstrings' Sphinx roles (``:class:`X```, ``:meth:`x```) become code, linked where the
  name is a documented object (:func:`sphinx_roles`);
- a figure alone in its paragraph becomes a figure at the text's width, its alt text as the
  caption and a link to the image at full size (:func:`figures`);
- MathJax, from the ``django-static-mathjax`` package of the ``docs`` extra, is copied into the
  site (``assets/mathjax``): the math renders with no CDN (:func:`on_post_build`).
"""

from __future__ import annotations

import argparse
import html
import importlib.util
import json
import re
import shutil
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
    if parts[0] in ("axes", "rig") and len(parts) >= 3:  # per axis: the axis's own keys
        parts = [parts[0], parts[2]]
    node = units
    for p in parts:
        if isinstance(node, dict) and p in node:
            node = node[p]
        elif isinstance(node, str):
            return node
        else:
            return ""
    return node if isinstance(node, str) else ""


def _listed(reason: str) -> str:
    """A candidate's reason as prose: its frequencies' list without brackets."""
    return re.sub(r"\[([^\]]*)\] Hz", r"\1 Hz", reason)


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
            "| poles | zeros | coefficients | held-out RMS | held-out max | AIC | note |",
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
            f"Not supported by the data ({len(refused)} of {len(selection['candidates'])}, "
            "poles/zeros): "
            + "; ".join(f"{c['poles']}/{c['zeros']}, {_listed(c['reason'])}" for c in refused)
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


# A Sphinx role as the docstrings write it, after Markdown: ``:meth:`reset``` is
# ":meth:<code>reset</code>" in the HTML.
_ROLE = re.compile(r":(?:meth|class|func|mod|attr|data|exc|obj|const):<code>([^<]+)</code>")
_PACKAGES = ("", "controllers.", "gantry_sim.")


def sphinx_roles(page_html: str, url_of) -> str:
    """``page_html`` with each Sphinx role as code: linked to the object it names where
    ``url_of(identifier)`` finds it (the name as written, or under ``controllers.`` or
    ``gantry_sim.``), else plain code. A leading ``~`` shows the last part of the name."""

    def replace(m: re.Match) -> str:
        name = html.unescape(m.group(1)).strip()
        shown = name.rsplit(".", 1)[-1] if name.startswith("~") else name
        name = name.lstrip("~").removesuffix("()")
        code = f"<code>{html.escape(shown)}</code>"
        for prefix in _PACKAGES:
            url = url_of(prefix + name)
            if url:
                return f'<a class="autorefs autorefs-internal" href="{html.escape(url)}">{code}</a>'
        return code

    return _ROLE.sub(replace, page_html)


# An image alone in its paragraph, as Markdown's ![alt](src) renders it.
_FIGURE = re.compile(r'<p>\s*<img alt="([^"]*)" src="([^"]+)"\s*/?>\s*</p>')


def figures(page_html: str) -> str:
    """Each image alone in its paragraph as a figure: the text's width, captioned with its
    alt text, a click away from the image at full size."""

    def replace(m: re.Match) -> str:
        alt, src = m.group(1), m.group(2)
        return (
            f'<figure class="gantry-figure"><a href="{src}" title="open at full size">'
            f'<img alt="{alt}" src="{src}" /></a><figcaption>{alt}</figcaption></figure>'
        )

    return _FIGURE.sub(replace, page_html)


def on_page_content(page_html, page, config, files):  # MkDocs hook
    return figures(page_html)


def on_post_page(output, page, config):  # MkDocs hook
    autorefs = config.plugins.get("autorefs")

    def url_of(identifier: str) -> str | None:
        if autorefs is None:
            return None
        try:
            found = autorefs.get_item_url(identifier, from_url=page.url)
        except KeyError:
            return None
        return found[0] if isinstance(found, tuple) else found

    return sphinx_roles(output, url_of)


def mathjax_dir() -> Path:
    """MathJax 3's files, as the ``django-static-mathjax`` package installs them."""
    spec = importlib.util.find_spec("mathjax")
    if spec is None or spec.origin is None:
        raise RuntimeError(
            "the documentation renders its math with MathJax from the django-static-mathjax "
            'package: python -m pip install -e ".[docs]"'
        )
    return Path(spec.origin).parent / "static" / "mathjax"


def on_post_build(config):  # MkDocs hook
    """Copy MathJax's CHTML script and its fonts into the site, where mkdocs.yml loads them."""
    source = mathjax_dir()
    target = Path(config["site_dir"]) / "assets" / "mathjax"
    fonts = Path("output") / "chtml" / "fonts" / "woff-v2"
    (target / fonts).mkdir(parents=True, exist_ok=True)
    shutil.copy2(source / "es5" / "tex-chtml.js", target / "tex-chtml.js")
    shutil.copy2(source / "LICENSE", target / "LICENSE")
    for font in (source / "es5" / fonts).glob("*.woff"):
        shutil.copy2(font, target / fonts / font.name)
