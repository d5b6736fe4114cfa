"""``python -m gantry_sim``: the ``gantry-sim`` command."""

from .interrupts import console_entry

console_entry()
