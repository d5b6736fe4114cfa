"""The documentation site (docs/, mkdocs.yml): the tutorials' code runs as written, the
configuration reference lists every key the schema accepts and nothing else, each with a
description, and every page the navigation names exists."""

from __future__ import annotations

import html
import importlib.util
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from gantry_sim.config.descriptions import DESCRIPTIONS
from gantry_sim.config.reference import keys

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
TUTORIALS = sorted((DOCS / "tutorials").glob("*.md"))
_BLOCK = re.compile(r"^```(console|python)\n(.*?)^```$", re.MULTILINE | re.DOTALL)


def _hooks():
    spec = importlib.util.spec_from_file_location("docs_hooks", DOCS / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _blocks(page: Path) -> list[tuple[str, str]]:
    return [(m.group(1), m.group(2)) for m in _BLOCK.finditer(page.read_text())]


@pytest.mark.slow
@pytest.mark.parametrize("page", TUTORIALS, ids=[p.stem for p in TUTORIALS])
def test_a_tutorials_code_runs_as_written(page, tmp_path):
    """Each ``console`` block runs as one bash script (its ``$`` prompts stripped), each
    ``python`` block in a fresh interpreter, in order, in a scratch directory holding a copy
    of examples/."""
    blocks = _blocks(page)
    assert blocks, f"{page.name} has no code to run"
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    bin_dir = str(Path(sys.executable).parent)
    env = {**os.environ, "PATH": bin_dir + os.pathsep + os.environ.get("PATH", "")}
    for i, (kind, code) in enumerate(blocks):
        if kind == "console":
            script = "set -euo pipefail\n" + "".join(
                line[2:] + "\n" if line.startswith("$ ") else line + "\n"
                for line in code.splitlines()
            )
            argv = ["bash", "-c", script]
        else:
            argv = [sys.executable, "-c", code]
        done = subprocess.run(
            argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600
        )
        assert done.returncode == 0, (
            f"{page.name}, block {i + 1} ({kind}) exited {done.returncode}:\n{code}\n"
            f"--- stdout\n{done.stdout[-2000:]}\n--- stderr\n{done.stderr[-3000:]}"
        )


@pytest.mark.parametrize("kind", sorted(DESCRIPTIONS))
def test_every_key_has_a_description_and_every_description_a_key(kind):
    table = _hooks().config_tables()[kind]
    paths = [k.path for k in keys(table)]
    assert len(paths) == len(set(paths))
    described = DESCRIPTIONS[kind]
    lacking = [p for p in paths if not described.get(p, "").strip()]
    assert not lacking, f"{kind}: keys without a description: {lacking}"
    stale = sorted(set(described) - set(paths))
    assert not stale, f"{kind}: descriptions of keys the schema does not have: {stale}"


def _expand(path: str) -> list[str]:
    """``axes.{x,y,z}.controller`` -> the three paths; ``switch[]`` -> ``switch``; a tagged
    variant ``disturbance{kind=step}.amplitude`` -> ``disturbance.amplitude``."""
    path = re.sub(r"\{kind=[^}]*\}", "", path).replace("[]", "")
    m = re.search(r"\{([^}]*)\}", path)
    if not m:
        return [path]
    return [p for name in m.group(1).split(",") for p in _expand(path.replace(m.group(0), name))]


def _accepted(table, prefix: tuple = ()) -> set[str]:
    """Every key path of the schema's tables, walked here without reference.keys's grouping
    of like tables and its path notation (a second walk, against which the generated page's
    rows are checked)."""
    from gantry_sim.config.schema import Table, Tables, Tagged

    out = set()
    for name, f in table.fields.items():
        path = (*prefix, name)
        out.add(".".join(path))
        spec = f.spec
        if isinstance(spec, Table):
            out |= _accepted(spec, path)
        elif isinstance(spec, Tables):
            out |= _accepted(spec.table, path)
        elif isinstance(spec, Tagged):
            for variant in spec.variants.values():
                out |= _accepted(variant, path)
    return out


@pytest.mark.parametrize("kind", sorted(DESCRIPTIONS))
def test_the_configuration_reference_lists_every_key_and_nothing_else(kind):
    hooks = _hooks()
    page = hooks.generate(f"<!-- gantry:config {kind} -->\n")
    listed = set()
    for row in [r for r in page.splitlines() if r.startswith("|")][2:]:
        cell = row.split("|")[1].strip().strip("`")
        listed.update(_expand(cell))
    assert listed == _accepted(hooks.config_tables()[kind])


def test_an_unknown_key_is_refused_so_the_reference_is_complete():
    # The schema refuses what it does not list: a key the reference does not name is not
    # silently accepted.
    from gantry_sim.config.scenario import GANTRY_SCENARIO
    from gantry_sim.config.schema import SchemaError

    with pytest.raises(SchemaError, match=re.escape("unknown key scenario.cycels")):
        GANTRY_SCENARIO.check({"scenario": {"cycels": 3}}, ())


def test_the_navigation_names_pages_that_exist():
    nav = (ROOT / "mkdocs.yml").read_text()
    pages = re.findall(r":\s+([\w/-]+\.md)\s*$", nav, re.MULTILINE)
    assert len(pages) >= 20
    missing = [p for p in pages if not (DOCS / p).is_file()]
    assert not missing, missing
    for page in DOCS.rglob("*.md"):
        rel = page.relative_to(DOCS).as_posix()
        assert rel in pages, f"docs/{rel} is not in mkdocs.yml's nav"


def test_the_command_reference_has_every_command():
    from gantry_sim.cli.parser import build_parser

    text = _hooks().cli_reference()
    import argparse

    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    for name in sub.choices:
        assert f"## gantry-sim {name}\n" in text
        assert sub.choices[name].format_usage().split()[1] in text


def test_the_readme_is_short_and_holds_the_three_commands():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    for command in (
        'python -m pip install -e ".[test]"',
        "gantry-sim run pick-and-place",
        "python -m pytest",
    ):
        assert command in text
    for link in re.findall(r"\]\((docs/[^)#]+)", text):
        assert (ROOT / link).exists(), link


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site as `mkdocs build --strict` builds it (the docs extra installed)."""
    if importlib.util.find_spec("mkdocs") is None:
        pytest.skip('the site needs the docs extra: python -m pip install -e ".[docs]"')
    out = tmp_path_factory.mktemp("site")
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return out


_TAG = re.compile(r"<[^>]+>")
_ARITHMATEX = re.compile(r'<(span|div) class="arithmatex">.*?</\1>', re.DOTALL)


def _text(page_html: str) -> str:
    """The page's visible text: scripts, styles and the math MathJax typesets left out."""
    body = re.sub(r"<(script|style)\b.*?</\1>", "", page_html, flags=re.DOTALL)
    return _TAG.sub(" ", _ARITHMATEX.sub(" ", body))


@pytest.mark.slow
def test_the_built_pages_hold_no_raw_markup(site):
    """No page shows a Sphinx role, a reST double backquote or math outside the spans
    MathJax typesets; the math's pages load MathJax from the site itself (no CDN)."""
    pages = sorted(site.rglob("*.html"))
    assert len(pages) >= 30
    role = re.compile(r":(meth|class|func|mod|attr|data|exc|obj):`?\w")
    math_pages = 0
    for page in pages:
        raw = page.read_text(encoding="utf-8")
        text = _text(raw)
        where = page.relative_to(site)
        assert not role.search(text), f"{where}: a Sphinx role: {role.search(text).group()}"
        assert "``" not in text, f"{where}: a reST double backquote"
        assert "\\[" not in text and "\\(" not in text, f"{where}: math outside arithmatex"
        if 'class="arithmatex"' in raw:
            math_pages += 1
            assert "assets/mathjax/tex-chtml.js" in raw, f"{where}: math without MathJax"
    assert math_pages >= 1
    assert (site / "assets" / "mathjax" / "tex-chtml.js").stat().st_size > 100_000
    fonts = list((site / "assets" / "mathjax" / "output" / "chtml" / "fonts").rglob("*.woff"))
    assert len(fonts) >= 20
    assert not re.search(r"<script[^>]+src=\"https?://", "".join(p.read_text() for p in pages))


# Math written as ASCII in a page's prose, where MathJax would typeset it: a power
# ("x^2", "q^-1", "0.9934^200"), a subscript ("F_c", "K_ob"), an absolute value or norm
# ("|S|", "|Delta T|"), a Greek letter or a root spelt out, "pi" as a word, "<=", ">=",
# "+-" and "I2t".
_ASCII_MATH = re.compile(
    r"\^"
    r"|\b[A-Za-z]{1,3}_\{?[A-Za-z0-9]"
    r"|\|[^|\s][^|]{0,30}\|"
    r"|\b(?:Delta|omega|sigma|mu|epsilon|lambda|sqrt)\b"
    r"|\bpi\b"
    r"|<=|>="
    r"|\+-"
    r"|\bI2t\b"
)
# Pages whose prose is not the pages' own Markdown: their text is the code's (the
# docstrings, which help() and the terminal show as written; the schema's descriptions and
# rules). A file of the repository included as it is (models/README.md, the rig page) writes
# its math as the pages do.
_ASCII_MATH_EXEMPT = {
    "reference/api/index.html": "the docstrings, as help() shows them",
    "reference/configuration/index.html": "the schema's descriptions and rules",
}


def _prose(page_html: str) -> str:
    """The article's text outside code, preformatted blocks and the math MathJax typesets."""
    found = re.search(r"<article\b.*?</article>", page_html, re.DOTALL)
    body = found.group() if found else page_html
    body = re.sub(r"<(script|style|pre|code)\b.*?</\1>", " ", body, flags=re.DOTALL)
    return html.unescape(_TAG.sub(" ", _ARITHMATEX.sub(" ", body)))


def _ascii_math(text: str) -> list[str]:
    """Each piece of ASCII math in ``text``, with a little of its sentence around it."""
    return [
        " ".join(text[max(0, m.start() - 30) : m.end() + 30].split())
        for m in _ASCII_MATH.finditer(text)
    ]


def test_ascii_math_is_found_in_prose_and_not_in_code_or_typeset_math():
    page = (
        "<article><p>set to F_c + F_s exp(-(v/v_s)^2), F_r sin(2 pi q / pitch), |S| at h f0,"
        " min 1/|Delta T|, |u| &lt;= 1, +-10 V, an I2t fold-back</p>"
        '<p><code>harmonics = [1] # 1 &lt;= h</code> <span class="arithmatex">\\(|S|^2\\)'
        "</span></p><pre><code>x_y = a ^ b</code></pre>"
        "<p>the peak error, X/Y/Z, 2 to 4 %, e = y - r, x.mass x1.2</p></article>"
    )
    found = [m.group() for m in _ASCII_MATH.finditer(_prose(page))]
    assert found == "F_c,F_s,v_s,^,F_r,pi,|S|,|Delta T|,|u|,<=,+-,I2t".split(",")


@pytest.mark.slow
def test_the_built_pages_prose_holds_no_ascii_math(site):
    """The pages' own prose writes its math for MathJax (``$...$``), so that it is typeset:
    no power, subscript, absolute value, Greek letter or inequality in ASCII outside code
    and the typeset math. The exempt pages' text is still as it was written."""
    found = {}
    for page in sorted(site.rglob("*.html")):
        where = page.relative_to(site).as_posix()
        left = _ascii_math(_prose(page.read_text(encoding="utf-8")))
        if where in _ASCII_MATH_EXEMPT:
            assert left, f"{where} has no ASCII math left: take it out of _ASCII_MATH_EXEMPT"
        elif left:
            found[where] = left
    assert not found, "ASCII math in the prose:\n" + "\n".join(
        f"{where}: {piece}" for where, pieces in found.items() for piece in pieces
    )


def _rendered(page: Path, profile: Path) -> subprocess.CompletedProcess:
    """``page`` opened in headless Chromium from the file alone, its DOM after the scripts."""
    return subprocess.run(
        [
            "chromium",
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={profile}",
            "--virtual-time-budget=15000",
            "--dump-dom",
            page.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("chromium") is None, reason="no headless Chromium")
@pytest.mark.parametrize(
    "page",
    [
        "explanation/nmss",
        "explanation/departures",
        "guides/analysis",
        "guides/sweeps",
        "explanation/rig",
    ],
)
def test_the_math_renders_in_a_browser_offline(site, tmp_path, page):
    """Pages with the most math (display equations, math in lists and in tables) in
    headless Chromium, from the files alone: MathJax typesets every one of their equations,
    and no source text of them is left."""
    source = (site / page / "index.html").read_text(encoding="utf-8")
    done = _rendered(site / page / "index.html", tmp_path / "profile")
    dom = done.stdout
    equations = source.count('class="arithmatex"')
    assert equations >= 10
    assert dom.count("<mjx-container") == equations, done.stderr[-2000:]
    text = _TAG.sub(" ", re.sub(r"<(mjx-container|script|style)\b.*?</\1>", "", dom, flags=re.S))
    assert "\\(" not in text and "\\[" not in text, f"{page}: math left as source"


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("chromium") is None, reason="no headless Chromium")
@pytest.mark.parametrize("page", ["explanation/baselines", "reference/configuration"])
def test_every_table_scrolls_inside_its_frame_rather_than_being_cut(site, tmp_path, page):
    """The widest tables' pages in headless Chromium: each table sits in the theme's scroll
    frame (a table wider than the text scrolls there instead of being cut at the right)."""
    dom = _rendered(site / page / "index.html", tmp_path / "profile").stdout
    tables = dom.count("<table")
    assert tables >= 1
    wrapped = len(
        re.findall(r'class="md-typeset__scrollwrap"><div class="md-typeset__table"><table', dom)
    )
    assert wrapped == tables, (
        f"{page}: {tables - wrapped} of {tables} tables outside a scroll frame"
    )


def test_the_python_guides_plug_in_rc_example_runs_and_learns():
    """The guide's plug-in RC example (docs/guides/python.md), run as written: the memory
    learns the periodic disturbance (the last period's RMS error under 1e-4, where the PID
    alone leaves 1.7e-3), and the loop analysis takes the controller."""
    page = ROOT / "docs" / "guides" / "python.md"
    [code] = [c for kind, c in _blocks(page) if "PlugInRepetitiveController" in c]
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    rms, gain_margin_db = (float(x) for x in done.stdout.split())
    assert rms < 1e-4 and gain_margin_db > 6.0
