"""Plug-in factories for the fault tests: a tracking PID (duck-typed) whose own code fails in
one method after a number of calls, by raising, by calling sys.exit or by raising
KeyboardInterrupt itself, and ones whose step() returns what is not a command."""

import sys

import numpy as np
from duck_plugins import TrackingDuckPID

from controllers import Internals

FAIL_AT = 50  # the call of the method that fails (0.5 s into the run for step)


class Misbehaving(TrackingDuckPID):
    def __init__(self, plant, limits, method, action):
        super().__init__(plant, limits)
        self.method, self.action, self.calls = method, action, 0

    def _maybe_fail(self, method):
        if method != self.method:
            return
        self.calls += 1
        if self.calls < (1 if method == "reset" else FAIL_AT):
            return
        if self.action == "exit":
            sys.exit(3)
        if self.action == "exit0":
            sys.exit(0)
        if self.action == "keyboard":
            raise KeyboardInterrupt
        raise OSError(28, "no space left in the plug-in's own log")

    def reset(self):
        self._maybe_fail("reset")
        super().reset()

    def step(self, measurement, reference):
        self._maybe_fail("step")
        return super().step(measurement, reference)

    def track(self, measurement, reference, applied):
        self._maybe_fail("track")
        super().track(measurement, reference, applied)

    @property
    def internals(self):
        self._maybe_fail("internals")
        return super().internals


def _factory(method, action):
    def factory(*, axis, plant, limits, params):
        return Misbehaving(plant, limits, method, action)

    return factory


step_raises = _factory("step", "raise")
track_raises = _factory("track", "raise")
reset_raises = _factory("reset", "raise")
internals_raises = _factory("internals", "raise")
step_exits = _factory("step", "exit")
step_exits_0 = _factory("step", "exit0")
step_keyboard = _factory("step", "keyboard")


def factory_exits(*, axis, plant, limits, params):
    sys.exit(4)


class Returns(TrackingDuckPID):
    """step() returns ``value`` while internals.applied says what the PID applied."""

    def __init__(self, plant, limits, value):
        super().__init__(plant, limits)
        self.value = value

    def step(self, measurement, reference):
        super().step(measurement, reference)
        return self.value


class ReportsFive(TrackingDuckPID):
    """step() returns 0.0 but internals.applied says 5.0 V."""

    def step(self, measurement, reference):
        super().step(measurement, reference)
        return 0.0

    @property
    def internals(self):
        return Internals(0.0, 5.0, 5.0, 5.0, 0.0, False, False, 0.0)


def reports_five(*, axis, plant, limits, params):
    return ReportsFive(plant, limits)


_RETURNS = {
    "string": "1.0",
    "none": None,
    "complex": 1 + 0j,
    "array": np.array([1.0]),
    "true": True,
    "nan": float("nan"),
}


def returns(*, axis, plant, limits, params):
    return Returns(plant, limits, _RETURNS[params["value"]])


def nan_dt(*, axis, plant, limits, params):
    duck = TrackingDuckPID(plant, limits)
    duck.dt = float("nan")
    return duck
