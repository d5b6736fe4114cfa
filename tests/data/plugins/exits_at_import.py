"""A plug-in module that calls sys.exit while it is imported."""

import sys

sys.exit(7)


def factory(*, axis, plant, limits, params):  # never reached
    raise AssertionError
