"""Plug-in controller kinds: loading a plug-in's factory (:func:`resolve_factory`), building
its controller for an axis (:func:`build_plugin`) and running it as the rig's controller
(:class:`PluginController`), every failure of user code named as such.

A plug-in kind is an import path ``package.module:factory``, or the name an installed package
registers under the entry-point group ``gantry_sim.controllers``
(:mod:`gantry_sim.design.names`). The factory is called with keyword arguments ``axis``
(str), ``plant`` (the axis's design model, a :class:`controllers.DiscretePlant`), ``limits``
(the drive's :class:`controllers.Limits`) and ``params`` (a dict, the scenario's options for
the axis) and returns a :class:`controllers.Controller`, or an object with its interface
(``dt``, ``limits``, ``reset()``, ``step(measurement, reference)``, ``internals``, optionally
``track(measurement, reference, applied)``), which is checked.
"""

from __future__ import annotations

import importlib
import math
import signal
import sys
import warnings
from numbers import Real
from pathlib import Path

import numpy as np

from controllers import Controller, ControllersError, Internals, Limits, Snapshot

from ..interrupts import SignalInterrupt
from ..rig.mjcf import AXES
from .catalogue import DEFAULT_MODEL
from .defaults import CONTROL_DT, design_model, drive_limits
from .names import (
    ENTRY_POINT_GROUP,
    IMPORT_PATH_FORM,
    PluginError,
    is_builtin,
    is_import_path,
    registered,
    unknown_kind,
)

__all__ = [
    "ColdSwitchWarning",
    "PluginController",
    "PluginError",
    "PluginFault",
    "as_controller",
    "build_plugin",
    "plugin_files",
    "resolve_factory",
    "user_fault",
]


class PluginFault(ControllersError):
    """A plug-in controller's own code failed while a run used it: a method (``reset``,
    ``step``, ``track``, ``internals``, ``set_period``) raised, called ``sys.exit``, or gave
    what the interface does not allow (a command that is not a finite real number, internals
    that disagree with it). The message names the kind, the axis, the method and the cause; a
    run ends on it as on any controller fault, with what it did so far."""


def user_fault(exc: BaseException) -> str | None:
    """What user code did wrong when it raised ``exc``, or None when ``exc`` is not user
    code's to answer for: a KeyboardInterrupt that a signal raised (SIGINT or SIGTERM under
    the command line's handler, or SIGINT under Python's default one), which stops the run as
    an interrupt."""
    if isinstance(exc, SystemExit):
        return f"called sys.exit({exc.code!r})"
    if isinstance(exc, KeyboardInterrupt):
        if isinstance(exc, SignalInterrupt):
            return None
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            return None  # Python's own Ctrl-C: no way to tell it from the code's
        return "raised KeyboardInterrupt (no signal was received)"
    if isinstance(exc, GeneratorExit):
        return "raised GeneratorExit"
    return f"raised {type(exc).__name__}: {exc}"


class ColdSwitchWarning(UserWarning):
    """A plug-in without ``track()`` was switched in: it starts cold, not bumpless."""


_INTERFACE = (
    "a controllers.Controller, or an object with dt (the control period, s), limits "
    "(controllers.Limits), reset(), step(measurement, reference) -> applied command, "
    "internals (controllers.Internals) and optionally track(measurement, reference, applied)"
)
_REQUIRED = ("dt", "limits", "reset", "step", "internals")
_METHODS = ("reset", "step")


def resolve_factory(kind: str):
    """The factory a plug-in kind names: the attribute ``factory`` of module
    ``package.module`` for an import path ``package.module:factory`` (imported), or the
    object an installed entry point of :data:`ENTRY_POINT_GROUP` loads. Raises
    :class:`PluginError` naming the path and the cause when the module cannot be imported,
    the attribute is missing or is not callable, or no (or more than one) entry point has the
    name."""
    if is_import_path(kind):
        return _import_factory(kind, kind)
    found = registered(kind)
    if not found:
        raise PluginError(unknown_kind(kind))
    values = sorted({ep.value for ep in found})
    if len(values) > 1:
        raise PluginError(
            f"controller kind {kind!r} is registered under {ENTRY_POINT_GROUP} more than once, "
            f"as {', '.join(values)}: uninstall one, or give the import path"
        )
    if not is_import_path(values[0]):
        raise PluginError(
            f"controller kind {kind!r}: its entry point {values[0]!r} is not an import path "
            f"{IMPORT_PATH_FORM}"
        )
    return _import_factory(values[0], f"{kind!r} (entry point {values[0]})")


def plugin_files(kind: str) -> list[Path]:
    """The source file of the module a plug-in kind names (imported by
    :func:`resolve_factory`), for the outputs' check against the run's inputs; none for a
    built-in kind or a module without a file."""
    if is_builtin(kind):
        return []
    path = kind if is_import_path(kind) else None
    if path is None:
        values = sorted({ep.value for ep in registered(kind)})
        path = values[0] if len(values) == 1 else None
    module = sys.modules.get(path.partition(":")[0]) if path else None
    file = getattr(module, "__file__", None)
    return [Path(file)] if isinstance(file, str) else []


def _import_factory(path: str, what: str):
    module_name, _, attribute = path.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        missing = f" (no module {exc.name!r})" if exc.name and exc.name != module_name else ""
        raise PluginError(
            f"controller {what}: cannot import module {module_name!r}{missing}: install the "
            "package that provides it or put it on PYTHONPATH"
        ) from exc
    except BaseException as exc:
        cause = user_fault(exc)
        if cause is None:
            raise
        raise PluginError(
            f"controller {what}: importing module {module_name!r} failed: it {cause}"
        ) from exc
    target = module
    for i, part in enumerate(attribute.split(".")):
        try:
            target = getattr(target, part)
        except AttributeError:
            where = ".".join([module_name, *attribute.split(".")[:i]])
            inner = f" ({where} has no {part!r})" if "." in attribute else ""
            raise PluginError(
                f"controller {what}: module {module_name!r} has no attribute {attribute!r}{inner}"
            ) from None
    if not callable(target):
        raise PluginError(
            f"controller {what}: {path} is a {type(target).__name__}, not a callable factory"
        )
    return target


def build_plugin(
    kind: str,
    axis: str,
    *,
    model: str = DEFAULT_MODEL,
    directory=None,
    params: dict | None = None,
) -> Controller:
    """A controller of plug-in ``kind`` for ``axis``: its factory (:func:`resolve_factory`)
    called as ``factory(axis=axis, plant=design_model(axis, model), limits=drive_limits(axis),
    params=params)``, its result checked against the interface (:func:`as_controller`).
    Raises :class:`PluginError` naming the kind for every failure, the factory's own
    exceptions included (chained)."""
    if axis not in AXES:
        raise ValueError(f"axis {axis!r} is unknown; known: {', '.join(AXES)}")
    factory = resolve_factory(kind)
    plant = design_model(axis, model, directory=directory)
    try:
        made = factory(axis=axis, plant=plant, limits=drive_limits(axis), params=dict(params or {}))
    except BaseException as exc:
        cause = user_fault(exc)
        if cause is None:
            raise
        raise PluginError(f"controller {kind!r} for axis {axis}: the factory {cause}") from exc
    try:
        return as_controller(made, kind=kind, axis=axis)
    except PluginError:
        raise
    except BaseException as exc:  # an attribute of the object that raised when read
        cause = user_fault(exc)
        if cause is None:
            raise
        raise PluginError(
            f"controller {kind!r} for axis {axis}: reading what the factory returned (a "
            f"{type(made).__name__}) {cause}"
        ) from exc


def as_controller(obj, *, kind: str, axis: str, dt: float = CONTROL_DT) -> Controller:
    """``obj`` as a controller of the rig: a :class:`controllers.Controller` as it is, an
    object with the interface (duck-typed) wrapped in a :class:`PluginController`. Raises
    :class:`PluginError` naming what is missing or wrong: an attribute or method, ``dt`` not
    the control period ``dt``, ``limits`` not a :class:`controllers.Limits`."""
    who = f"controller {kind!r} for axis {axis}: the factory returned a {type(obj).__name__}"
    if not isinstance(obj, Controller):
        names = set(dir(obj))
        missing = [n for n in _REQUIRED if n not in names]
        if missing:
            raise PluginError(
                f"{who}, which is not a controllers.Controller and lacks "
                f"{', '.join(missing)}; a controller is {_INTERFACE}"
            )
        not_callable = [n for n in _METHODS if not callable(getattr(obj, n))]
        if "track" in names and not callable(obj.track):
            not_callable.append("track")
        if not_callable:
            raise PluginError(f"{who} whose {', '.join(not_callable)} is not callable")
    value = getattr(obj, "dt", None)
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not abs(value - dt) <= 1e-12  # NaN is refused too
    ):
        raise PluginError(f"{who} with dt = {value!r}; it must be the control period, {dt} s")
    if not isinstance(obj.limits, Limits):
        raise PluginError(
            f"{who} whose limits is a {type(obj.limits).__name__}, not a controllers.Limits"
        )
    return PluginController(obj, kind=kind, axis=axis)


class PluginController(Controller):
    """A plug-in controller (a :class:`controllers.Controller` or a duck-typed object) as the
    rig's controller: each call goes to the object, and whatever the object's code does wrong
    ends in a :class:`PluginFault` naming the kind, the axis and the method. User code is
    untrusted: an exception of any type, ``sys.exit``, a KeyboardInterrupt it raises itself
    (not a signal's) all become the fault; a ``controllers.ControllersError`` keeps its type.

    The command: ``step(measurement, reference)`` returns the command sent to the drive, a
    finite real number (a bool, a string, None, a complex number or an array is refused).
    ``internals`` are read as :class:`controllers.Internals` (a tuple of its eight fields is
    accepted): real numbers, the flags ``saturated`` and ``fault`` bools, and after a step its
    ``applied`` must be the command ``step`` returned (the drive gets that command; internals
    that say otherwise are a fault). Without the object's ``track``, ``track`` does nothing,
    so a switch starts it cold (from its reset state), and warns (:class:`ColdSwitchWarning`)
    at the switch; ``snapshot`` and ``restore`` need the object's own; ``set_period`` is
    offered when the object has one."""

    def __init__(self, inner, *, kind: str, axis: str) -> None:
        self.inner = inner
        self.kind = kind
        self.axis = axis
        self.designed_for_axis = axis  # the environment refuses it on another axis
        self.dt = float(inner.dt)
        self.limits = inner.limits
        self.on_nonfinite = self._call("on_nonfinite", getattr, inner, "on_nonfinite", "raise")
        self.tracks = callable(self._call("track", getattr, inner, "track", None))
        self._followed = 0  # periods followed (not tracked) before the switch
        self._command: float | None = None  # what the last step returned
        if callable(self._call("set_period", getattr, inner, "set_period", None)):
            self.set_period = self._set_period

    def _fault(self, what: str, cause: str) -> PluginFault:
        return PluginFault(f"plug-in controller {self.kind!r} on axis {self.axis}: {what} {cause}")

    def _call(self, what: str, fn, *args):
        """``fn(*args)``, with what user code raises as a :class:`PluginFault`."""
        try:
            return fn(*args)
        except ControllersError:
            raise
        except BaseException as exc:
            cause = user_fault(exc)
            if cause is None:
                raise  # a signal: the run stops as interrupted
            raise self._fault(f"{what}", cause) from exc

    def reset(self) -> None:
        self._followed = 0
        self._command = None
        self._call("reset()", self.inner.reset)

    def step(self, measurement: float, reference: float) -> float:
        if self._followed:
            warnings.warn(
                f"axis {self.axis}: controller {self.kind!r} has no track(); it is switched "
                f"in cold (not bumpless) at t = {self._followed * self.dt:.2f} s",
                ColdSwitchWarning,
                stacklevel=2,
            )
            self._followed = 0
        self._command = None
        u = self._call("step()", self.inner.step, measurement, reference)
        if isinstance(u, bool) or not isinstance(u, Real):
            raise self._fault(
                "step()",
                f"returned {u!r} (a {type(u).__name__}); it must return the command, a real "
                "number (V)",
            )
        u = float(u)
        if not math.isfinite(u):
            raise self._fault("step()", f"returned {u}; the command must be finite")
        self._command = u
        return u

    def _set_period(self, period: float) -> None:
        self._call("set_period()", self.inner.set_period, period)

    @property
    def internals(self) -> Internals:
        values = self._call("internals", getattr, self.inner, "internals")
        fields = Internals._fields
        try:
            n = len(values)
        except TypeError:
            n = None
        if not isinstance(values, tuple) or n != len(fields):
            raise self._fault(
                "internals",
                f"are {values!r}; they must be a controllers.Internals (or its {len(fields)} "
                f"fields {', '.join(fields)})",
            )
        for name, x in zip(fields, values, strict=True):
            flag = name in ("saturated", "fault")
            if flag and not isinstance(x, (bool, np.bool_)):
                raise self._fault("internals", f"have {name} = {x!r}; it must be a bool")
            if not flag and (isinstance(x, (bool, np.bool_)) or not isinstance(x, Real)):
                raise self._fault("internals", f"have {name} = {x!r}; it must be a real number")
        i = values if isinstance(values, Internals) else Internals(*values)
        u = self._command
        if u is not None and not (abs(float(i.applied) - u) <= 1e-9 * max(1.0, abs(u))):
            raise self._fault(
                "internals",
                f"have applied = {i.applied!r} but step() returned {u!r}: internals.applied "
                "must be the command step() returns (the one the drive gets)",
            )
        return i

    def track(self, measurement: float, reference: float, applied: float) -> None:
        self._command = None
        if self.tracks:
            self._call("track()", self.inner.track, measurement, reference, applied)
        else:
            self._followed += 1

    def snapshot(self) -> Snapshot:
        if not callable(getattr(self.inner, "snapshot", None)):
            raise TypeError(f"controller {self.kind!r} has no snapshot()")
        return self._call("snapshot()", self.inner.snapshot)

    def restore(self, snapshot: Snapshot) -> None:
        if not callable(getattr(self.inner, "restore", None)):
            raise TypeError(f"controller {self.kind!r} has no restore()")
        self._call("restore()", self.inner.restore, snapshot)

    def __getattr__(self, name: str):
        # The object's other attributes (a design to describe, gains), read as they are.
        if name.startswith("_") or name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)
