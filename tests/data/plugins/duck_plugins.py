"""Plug-in factories for the tests: duck-typed controllers (not controllers.Controller
subclasses) around the gantry's PID, with and without track(), and broken ones."""

from gantry_sim.design.kinds import pid_for


class DuckPID:
    """The interface by duck typing: dt, limits, reset, step, internals (and track)."""

    def __init__(self, plant, limits, **gains):
        self._pid = pid_for(plant, limits=limits, **gains)
        self.dt = self._pid.dt
        self.limits = self._pid.limits
        self.steps = 0

    def reset(self):
        self.steps = 0
        self._pid.reset()

    def step(self, measurement, reference):
        self.steps += 1
        return self._pid.step(measurement, reference)

    @property
    def internals(self):
        return tuple(self._pid.internals)  # a plain tuple of the eight fields


class TrackingDuckPID(DuckPID):
    def track(self, measurement, reference, applied):
        self._pid.track(measurement, reference, applied)


def no_track(*, axis, plant, limits, params):
    return DuckPID(plant, limits, **params)


def with_track(*, axis, plant, limits, params):
    return TrackingDuckPID(plant, limits, **params)


class NoStep:
    dt = 0.01
    limits = None

    def reset(self):
        pass


def missing_step(*, axis, plant, limits, params):
    obj = NoStep()
    obj.limits = limits
    return obj


def wrong_dt(*, axis, plant, limits, params):
    duck = DuckPID(plant, limits)
    duck.dt = 0.02
    return duck


def wrong_limits(*, axis, plant, limits, params):
    duck = DuckPID(plant, limits)
    duck.limits = (-10.0, 10.0)
    return duck


def raises(*, axis, plant, limits, params):
    raise ValueError(f"no design for {axis} with {params}")


def seen(*, axis, plant, limits, params):
    """Records what it was called with, then builds a tracking PID."""
    SEEN.append({"axis": axis, "plant": plant, "limits": limits, "params": params})
    return TrackingDuckPID(plant, limits)


SEEN: list = []
not_callable = 42
