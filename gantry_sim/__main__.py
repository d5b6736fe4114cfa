"""``python -m gantry_sim``: the ``gantry-sim`` command."""

from .cli import entry

entry()
