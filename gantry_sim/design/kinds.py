"""The controllers of the gantry's axes: the weights and internal model the project designs
them with, and the controller kinds any axis can take.

``build_controller(kind, axis)`` designs a controller of that kind for the axis, from its
identified model by default:

- ``nmss``: the NMSS disturbance-observer repetitive controller, exact realization (default).
- ``nmss-paper``: the same, literal realization as printed.
- ``minimal``: the minimal-realization observer repetitive controller (paper sec. 5.1).
- ``pid``: PID with back-calculation anti-windup, crossover about 3 Hz.
- ``plugin-rc``: a plug-in repetitive controller around that PID, as the literature builds
  it: a period memory on the PID loop's reference through a learning filter that inverts the
  closed loop (its ZPETC), with a low-pass Q (:mod:`controllers.learning_rc`).
- ``pid-ff``: that PID with reference feedforward, ``feedforward = "zpetc"`` by default.

Every built-in kind takes the option ``feedforward``: ``"none"`` (the default, but for
``pid-ff``), ``"velocity"`` (velocity and acceleration feedforward from the identified
model's low-frequency inverse) or ``"zpetc"`` (Tomizuka's zero-phase-error tracking
controller of the identified model), added to the command by
:class:`controllers.feedforward.FeedforwardController`; the environment gives it the
reference's preview from the task's plan.

Any other kind is a plug-in (:func:`build_plugin`): an import path ``package.module:factory``,
or the name an installed package registers under the entry-point group
``gantry_sim.controllers``. The factory is called with keyword arguments ``axis`` (str),
``plant`` (the axis's design model, a :class:`controllers.DiscretePlant`), ``limits`` (the
drive's :class:`controllers.Limits`) and ``params`` (a dict, the scenario's options for the
axis) and returns a :class:`controllers.Controller`, or an object with its interface (``dt``,
``limits``, ``reset()``, ``step(measurement, reference)``, ``internals``, optionally
``track(measurement, reference, applied)``), which is checked.
"""

from __future__ import annotations

import functools
import importlib
import math
import signal
import sys
import warnings
from collections.abc import Sequence
from importlib.metadata import entry_points
from numbers import Real
from pathlib import Path

import numpy as np

from controllers import (
    Controller,
    ControllersError,
    DiscretePlant,
    InternalModel,
    Internals,
    Limits,
    PIDController,
    Snapshot,
    VariablePeriodNMSS,
    Weights,
)
from controllers.feedforward import FEEDFORWARD_KINDS, FeedforwardController, make_feedforward
from controllers.learning_rc import ReferenceRepetitiveController, lowpass_q
from controllers.threads import single_threaded

from ..identification.store import IDENTIFIED_DIR, load_identified
from ..interrupts import SignalInterrupt
from ..rig.axis_models import reference_plant
from ..rig.mjcf import AXES, drive_range
from ..rig.task import DEFAULT_HARMONICS, TaskSpec
from .cache import cached_minimal_controller, cached_nmss_controller
from .names import (
    DEFAULT_MODEL,
    ENTRY_POINT_GROUP,
    IMPORT_PATH_FORM,
    KIND_NAMES,
    MODEL_KIND_NAMES,
    MODELS,
    is_import_path,
    plugin_rule,
)

__all__ = [
    "CONTROL_DT",
    "DEFAULT_FEEDFORWARD",
    "DEFAULT_HARMONICS",
    "FEEDFORWARD_OPTION",
    "KINDS",
    "MODELS",
    "MODEL_KINDS",
    "OBSERVER_WEIGHTS",
    "ColdSwitchWarning",
    "PluginController",
    "PluginError",
    "PluginFault",
    "as_controller",
    "axis_nmss_controller",
    "axis_weights",
    "build_controller",
    "build_model_controller",
    "build_plugin",
    "check_kind",
    "default_controllers",
    "default_internal_model",
    "design_model",
    "drive_limits",
    "is_builtin",
    "kind_options",
    "minimal_weights",
    "observer_state_weight",
    "pid_for",
    "plugin_files",
    "reference_nmss_controller",
    "resolve_factory",
    "shadowed_plugin",
]

DEFAULT_HARMONIC_NUMBERS = tuple(range(1, DEFAULT_HARMONICS + 1))  # default_internal_model's
SAMPLES_PER_CYCLE = TaskSpec().samples_per_cycle  # the rig's 2 s cycle at 100 Hz: 200
CONTROL_DT = TaskSpec().control_dt  # s: the rig's control period


@functools.cache
def drive_limits(axis: str) -> Limits:
    """The drive limits of ``axis`` (V): its actuator's ctrlrange in the MJCF."""
    return Limits(*drive_range(axis))


# LQR weights of the gantry's axis controllers (positions in m, drive in V). The paper's
# weights do not transfer: read in metres they give a loop of spectral radius 0.9992 on the
# X axis; read in millimetres (past errors weighted 1e6 per m^2) they make the Y loop lose its
# robustness near the Nyquist frequency and amplify the 10 um sensor noise about tenfold.
# These weigh past errors by 1e3 per m^2. The disturbance observer weighs its measurement by
# an axis's own weight r and each harmonic h of its internal model by h^-p (DC and the first
# harmonic by 1): X and Z r = 1e-4, p = 0 (every mode alike); Y's identified model, which
# holds its 37 Hz flexible mode, r = 1e-3, p = 2: learning the higher harmonics more slowly,
# as a repetitive controller's Q filter does, keeps the loop off the critical point there
# (models/README.md gives the trade, measured by python scripts/observer_weights.py).
ERROR_WEIGHT = 1e3
# model -> axis -> (r, p). The rig's published models keep X's weights on every axis.
OBSERVER_WEIGHTS = {
    "identified": {"x": (1e-4, 0.0), "y": (1e-3, 2.0), "z": (1e-4, 0.0)},
    "reference": {"x": (1e-4, 0.0), "y": (1e-4, 0.0), "z": (1e-4, 0.0)},
}


def _observer_weights(axis: str, model: str) -> tuple[float, float]:
    if model not in OBSERVER_WEIGHTS:
        raise ValueError(f"model {model!r} is unknown; known: {', '.join(OBSERVER_WEIGHTS)}")
    if axis not in OBSERVER_WEIGHTS[model]:
        raise ValueError(f"axis {axis!r} is unknown; known: {', '.join(AXES)}")
    return OBSERVER_WEIGHTS[model][axis]


def observer_state_weight(rolloff: float, harmonics: Sequence[int], dc: bool = True):
    """The disturbance observer's state weight for a modal internal model of ``harmonics``
    (DC first when ``dc``) and a roll-off p = ``rolloff``: 1 (the identity) when p is 0,
    else the diagonal of 1 for DC and h^-p for each of harmonic h's two states."""
    if rolloff == 0.0:
        return 1.0
    diagonal = [1.0] * bool(dc) + [float(h) ** -rolloff for h in harmonics for _ in (0, 1)]
    return np.diag(diagonal)


def axis_weights(
    plant: DiscretePlant,
    axis: str,
    harmonics: Sequence[int] = DEFAULT_HARMONIC_NUMBERS,
    *,
    model: str = DEFAULT_MODEL,
) -> Weights:
    """LQR weights for ``axis``'s ``model`` (``identified`` or ``reference``) and an internal
    model of DC and ``harmonics`` (modal): ``ERROR_WEIGHT`` on each past error, 1 on past
    inputs and on the command; the observer's :func:`observer_state_weight` and measurement
    weight, the axis's for that model (``OBSERVER_WEIGHTS``)."""
    r, rolloff = _observer_weights(axis, model)
    n, m = plant.n, len(plant.delayed_b)
    q = np.diag(np.concatenate((np.full(n, ERROR_WEIGHT), np.ones(m - 1))))
    return Weights(
        state_weight=q,
        input_weight=1.0,
        observer_state_weight=observer_state_weight(rolloff, harmonics),
        observer_input_weight=r,
    )


def minimal_weights(
    plant: DiscretePlant,
    axis: str,
    harmonics: Sequence[int] = DEFAULT_HARMONIC_NUMBERS,
    *,
    model: str = DEFAULT_MODEL,
) -> Weights:
    """Weights of the minimal-realization design with the same meaning as :func:`axis_weights`:
    ``ERROR_WEIGHT`` on the output (Q = q C_p' C_p, plus 1e-12 I for definiteness), 1 on the
    command, and the observer as in :func:`axis_weights` (its plant states weighed by 1)."""
    _, _, C = plant.canonical_matrices()
    q = ERROR_WEIGHT * (C.T @ C) + 1e-12 * np.eye(C.shape[1])
    # The minimal observer's state: the plant's, weighed by 1, then the internal model's.
    r, rolloff = _observer_weights(axis, model)
    shaped = observer_state_weight(rolloff, harmonics)
    if not np.isscalar(shaped):
        shaped = np.diag(np.concatenate((np.ones(C.shape[1]), np.diag(shaped))))
    return Weights(
        state_weight=q,
        input_weight=1.0,
        observer_state_weight=shaped,
        observer_input_weight=r,
    )


def default_internal_model(
    harmonics: int = DEFAULT_HARMONICS, period: int = SAMPLES_PER_CYCLE
) -> InternalModel:
    """DC and the first ``harmonics`` harmonics of the 2 s cycle, in the modal form."""
    return InternalModel(
        period=period, harmonics=tuple(range(1, harmonics + 1)), dc=True, realization="modal"
    )


def axis_nmss_controller(
    plant: DiscretePlant,
    axis: str,
    *,
    limits: Limits,
    harmonics: int = DEFAULT_HARMONICS,
    model: str = DEFAULT_MODEL,
    **options,
):
    """The gantry's NMSS repetitive controller for ``axis``'s model ``plant``: DC and
    ``harmonics`` harmonics of the cycle (modal), :func:`axis_weights`, the drive's
    ``limits``; read from the design cache (:mod:`gantry_sim.design.cache`) when it holds
    it."""
    internal_model = default_internal_model(harmonics)
    return cached_nmss_controller(
        plant,
        internal_model,
        weights=axis_weights(plant, axis, internal_model.harmonics, model=model),
        limits=limits,
        **options,
    )


def reference_nmss_controller(axis: str, **options):
    """An NMSS repetitive controller for ``axis`` designed from its reference model."""
    return axis_nmss_controller(
        reference_plant(axis), axis, limits=drive_limits(axis), model="reference", **options
    )


@single_threaded(scipy=False)
def default_controllers(**options) -> dict[str, Controller]:
    """One NMSS repetitive controller per axis, from the identified models (the default):
    the controllers never see the simulator's parameters."""
    return {
        a: _for_axis(axis_nmss_controller(design_model(a), a, limits=drive_limits(a), **options), a)
        for a in AXES
    }


PID_CROSSOVER_HZ = 3.0


def pid_for(plant: DiscretePlant, *, limits: Limits, **options) -> PIDController:
    """A PID for an integrating axis: by default kp = wc / Kv (velocity constant Kv from the
    model), ki = kp wc / 4, no derivative, wc = 2 pi 3 Hz; ``options`` override any gain."""
    w = 1e-4  # rad/sample: low enough that the integrator dominates
    kv = abs(plant.frequency_response(np.array([w]))[0]) * w / plant.dt
    wc = 2 * math.pi * PID_CROSSOVER_HZ
    kp = wc / kv
    gains = {"kp": kp, "ki": kp * wc / 4, **options}
    return PIDController(dt=plant.dt, limits=limits, **gains)


PERIOD_MODES = ("fixed", "belt")  # an NMSS's internal model: the task's period, or the belt's
# An NMSS following the belt is re-designed at each new period (0.08 s a design at 10 and 20
# harmonics, 1.2 s at 30, 10 s at 40, measured on this project's 2-core machine).
MAX_BELT_HARMONICS = 20


def _nmss(axis, model, plant, limits, variant, options):
    if options.pop("period", "fixed") == "belt":
        h = options.get("harmonics", DEFAULT_HARMONICS)
        if h > MAX_BELT_HARMONICS:
            raise ValueError(
                f"an NMSS following the belt (period = 'belt') takes at most "
                f"{MAX_BELT_HARMONICS} harmonics (it is re-designed at each new period); "
                f"got {h}"
            )
        harmonics = default_internal_model(options.pop("harmonics", DEFAULT_HARMONICS)).harmonics
        return VariablePeriodNMSS(
            plant,
            float(SAMPLES_PER_CYCLE),
            harmonics,
            weights=axis_weights(plant, axis, harmonics, model=model),
            variant=variant,
            limits=limits,
            **options,
        )
    return axis_nmss_controller(plant, axis, limits=limits, variant=variant, model=model, **options)


def _minimal(axis, model, plant, limits, options):
    internal_model = default_internal_model(options.pop("harmonics", DEFAULT_HARMONICS))
    return cached_minimal_controller(
        plant,
        internal_model,
        weights=minimal_weights(plant, axis, internal_model.harmonics, model=model),
        limits=limits,
        **options,
    )


PLUGIN_Q_CUTOFF_HZ = 10.0  # the plug-in RC's Q: 20 harmonics of the 2 s cycle


def _plugin(axis, model, plant, limits, options):
    inner = pid_for(plant, limits=limits)
    return ReferenceRepetitiveController(
        inner,
        plant,
        period=options.pop("period", SAMPLES_PER_CYCLE),
        gain=options.pop("gain", None),
        lead=options.pop("lead", 0),
        q_filter=lowpass_q(options.pop("cutoff_hz", PLUGIN_Q_CUTOFF_HZ), plant.dt),
    )


# The feedforward option, taken by every built-in kind, and its default per kind.
FEEDFORWARD_OPTION = "feedforward"
DEFAULT_FEEDFORWARD = {"pid-ff": "zpetc"}
_PID_OPTIONS = {"kp", "ki", "kd", "derivative_filter", "tracking_gain"}


# Each kind: (builder(axis, model, plant, limits, options), the options it takes, which are
# whole numbers).
KINDS = {
    "nmss": (
        lambda a, m, p, lim, o: _nmss(a, m, p, lim, "exact", o),
        {"harmonics", "period"},
        {"harmonics"},
    ),
    "nmss-paper": (
        lambda a, m, p, lim, o: _nmss(a, m, p, lim, "paper", o),
        {"harmonics"},
        {"harmonics"},
    ),
    "minimal": (_minimal, {"harmonics"}, {"harmonics"}),
    "pid": (lambda a, m, p, lim, o: pid_for(p, limits=lim, **o), _PID_OPTIONS, set()),
    "plugin-rc": (_plugin, {"gain", "lead", "period", "cutoff_hz"}, {"lead", "period"}),
    "pid-ff": (lambda a, m, p, lim, o: pid_for(p, limits=lim, **o), _PID_OPTIONS, set()),
}
if tuple(KINDS) != KIND_NAMES:
    raise RuntimeError(f"KINDS {tuple(KINDS)} must be named in design.names: {KIND_NAMES}")


MODEL_KINDS = MODEL_KIND_NAMES


@single_threaded(scipy=False)
def build_model_controller(
    kind: str,
    plant: DiscretePlant,
    internal_model: InternalModel,
    *,
    weights: Weights = Weights(),
    limits: Limits = Limits(),
    allow_unstable: bool = False,
) -> Controller:
    """A controller of one of :data:`MODEL_KINDS` designed from ``plant``, ``internal_model``
    and ``weights`` as given (no gantry defaults), through the design cache
    (:mod:`gantry_sim.design.cache`)."""
    if kind not in MODEL_KINDS:
        raise ValueError(
            f"controller kind {kind!r} is unknown for a model; known: {', '.join(MODEL_KINDS)}"
        )
    if kind == "minimal":
        return cached_minimal_controller(
            plant, internal_model, weights=weights, limits=limits, allow_unstable=allow_unstable
        )
    return cached_nmss_controller(
        plant,
        internal_model,
        weights=weights,
        limits=limits,
        variant="paper" if kind == "nmss-paper" else "exact",
        allow_unstable=allow_unstable,
    )


def kind_options(kind: str) -> tuple[set[str], set[str]]:
    """The options a kind takes, and those of them that are whole numbers."""
    if kind not in KINDS:
        raise ValueError(f"controller kind {kind!r} is unknown; known: {', '.join(KINDS)}")
    return KINDS[kind][1] | {FEEDFORWARD_OPTION}, KINDS[kind][2]


def design_model(axis: str, model: str = DEFAULT_MODEL, *, directory=None) -> DiscretePlant:
    """The model an axis's controllers are designed from: ``identified`` (the default, the
    shipped identified model) or ``reference`` (the rig's published model)."""
    if model == DEFAULT_MODEL:
        plant, _ = load_identified(axis, directory or IDENTIFIED_DIR)
        return plant
    if model == "reference":
        return reference_plant(axis)
    raise ValueError(f"model {model!r} is unknown; known: {', '.join(MODELS)}")


@single_threaded(scipy=False)
def build_controller(
    kind: str, axis: str, *, model: str = DEFAULT_MODEL, directory=None, **options
) -> Controller:
    """A controller of ``kind`` for ``axis``, designed from the axis's ``identified`` model
    (:mod:`gantry_sim.identification.store`, the default) or its ``reference`` model (the
    rig's published model, :data:`gantry_sim.rig.axis_models.AXIS_MODELS`), with the axis's
    drive limits (the MJCF's ctrlrange). ``options`` are the kind's (:func:`kind_options`);
    for a plug-in kind (:func:`build_plugin`) they are its ``params``."""
    if not is_builtin(kind):
        return build_plugin(kind, axis, model=model, directory=directory, params=options)
    known, integers = kind_options(kind)
    for key, value in options.items():
        if key not in known:
            raise ValueError(
                f"controller kind {kind!r} takes no option {key!r}; it takes: "
                f"{', '.join(sorted(known)) or 'none'}"
            )
        if key in integers and (isinstance(value, bool) or not isinstance(value, int)):
            raise ValueError(f"option {key} of {kind!r} must be a whole number; got {value!r}")
        if kind == "nmss" and key == "period" and value not in PERIOD_MODES:
            raise ValueError(
                f"option period of 'nmss' must be one of {', '.join(PERIOD_MODES)}; got {value!r}"
            )
        if key == FEEDFORWARD_OPTION and value not in FEEDFORWARD_KINDS:
            raise ValueError(
                f"option feedforward of {kind!r} must be one of {', '.join(FEEDFORWARD_KINDS)}; "
                f"got {value!r}"
            )
    plant = design_model(axis, model, directory=directory)
    options = dict(options)
    feedforward = options.pop(FEEDFORWARD_OPTION, DEFAULT_FEEDFORWARD.get(kind, "none"))
    made = KINDS[kind][0](axis, model, plant, drive_limits(axis), options)
    if feedforward != "none":
        made = FeedforwardController(made, make_feedforward(feedforward, plant))
    return _for_axis(made, axis)


def _for_axis(controller: Controller, axis: str) -> Controller:
    """``controller`` marked with the axis it is designed for: the environment refuses it on
    another (its model and drive limits are that axis's)."""
    controller.designed_for_axis = axis
    return controller


# --- Plug-ins ------------------------------------------------------------------------------


class PluginError(ValueError):
    """A plug-in controller kind cannot be found, imported or built, or what its factory
    returned is not a controller; the message names the kind and what is wrong."""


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


def is_builtin(kind: str) -> bool:
    """Whether ``kind`` is one of the built-in :data:`KINDS` (else it names a plug-in)."""
    return kind in KINDS


def check_kind(kind: str) -> str:
    """``kind`` if it is a built-in kind, has the form of an import path, or is the name of
    an installed plug-in (:data:`ENTRY_POINT_GROUP`); else a :class:`PluginError` saying
    what a kind may be. Imports nothing (:func:`resolve_factory` does)."""
    if not isinstance(kind, str):
        raise PluginError(f"a controller kind must be a string; got {kind!r}")
    if is_builtin(kind) or is_import_path(kind) or _entry_points(kind):
        return kind
    raise PluginError(_unknown(kind))


def shadowed_plugin(kind: str) -> str | None:
    """For a built-in ``kind`` that an installed package also registers under
    :data:`ENTRY_POINT_GROUP`: a note saying the built-in is used and naming the entry point
    (whose plug-in its import path reaches); else None."""
    if not is_builtin(kind):
        return None
    values = sorted({ep.value for ep in _entry_points(kind)})
    if not values:
        return None
    return (
        f"an installed package registers controller kind {kind!r} under {ENTRY_POINT_GROUP} "
        f"({', '.join(values)}): the built-in {kind!r} is used; give the plug-in's import path "
        "to use it"
    )


def _unknown(kind: str) -> str:
    return f"unknown kind {kind!r}; known: {', '.join(KINDS)}, {plugin_rule()}"


def _entry_points(name: str) -> list:
    return list(entry_points(group=ENTRY_POINT_GROUP, name=name))


def resolve_factory(kind: str):
    """The factory a plug-in kind names: the attribute ``factory`` of module
    ``package.module`` for an import path ``package.module:factory`` (imported), or the
    object an installed entry point of :data:`ENTRY_POINT_GROUP` loads. Raises
    :class:`PluginError` naming the path and the cause when the module cannot be imported,
    the attribute is missing or is not callable, or no (or more than one) entry point has the
    name."""
    if is_import_path(kind):
        return _import_factory(kind, kind)
    found = _entry_points(kind)
    if not found:
        raise PluginError(_unknown(kind))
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
        values = sorted({ep.value for ep in _entry_points(kind)})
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
