"""Built-in files (design models, scenarios, the paper's printed models) found by name, or a
path as given."""

from __future__ import annotations

from pathlib import Path

__all__ = ["DESIGN_DIR", "PAPER_DIR", "SCENARIO_DIR", "builtin_names", "resolve"]

SCENARIO_DIR = Path(__file__).with_name("scenarios")  # built-in scenarios, run by name
DESIGN_DIR = Path(__file__).with_name("designs")  # built-in design models, by name
PAPER_DIR = Path(__file__).parent.parent / "paper" / "data"  # the paper's printed models


def builtin_names(directory: Path) -> tuple[str, ...]:
    """Names of the TOML files in ``directory``, without the suffix."""
    return tuple(sorted(p.stem for p in directory.glob("*.toml")))


def resolve(name_or_path: str | Path, directory: Path, what: str, error: type[Exception]) -> Path:
    """``directory/<name>.toml`` for a built-in name, else the path; ``error`` names both."""
    path = Path(name_or_path)
    try:
        exists = path.exists()
    except OSError:  # a name too long: reading it will say so
        exists = True
    if path.suffix or exists:
        return path
    names = builtin_names(directory)
    if str(name_or_path) not in names:
        raise error(
            f"{name_or_path}: no such {what} file or built-in {what}; built-in: {', '.join(names)}"
        )
    return directory / f"{name_or_path}.toml"
