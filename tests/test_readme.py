"""The Python examples of the guides and explanation pages run as printed (the tutorials'
code, which works on files in a scratch directory, is run by tests/test_docs.py)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs" / "guides").glob("*.md"))]
PAGES += sorted((ROOT / "docs" / "explanation").glob("*.md"))
BLOCKS = [
    (page.relative_to(ROOT).as_posix(), block)
    for page in PAGES
    for block in re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)
]


def test_the_guides_have_their_examples():
    assert len(BLOCKS) >= 3


@pytest.mark.parametrize(
    "i", range(len(BLOCKS)), ids=[f"{p}-{i}" for i, (p, _) in enumerate(BLOCKS)]
)
def test_a_guides_example_runs(i, capsys):
    page, block = BLOCKS[i]
    exec(compile(block, f"{page} python block {i}", "exec"), {"__name__": "docs"})
