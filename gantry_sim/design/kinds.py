"""The controller kinds any gantry axis can take, built: ``build_controller(kind, axis)``
designs a controller of that kind for the axis, from its identified model by default.

The kinds, what each is, their options and their default feedforward are the catalogue's
(:mod:`gantry_sim.design.catalogue`); this module attaches each one's builder by name
(:data:`KINDS`). Every built-in kind takes the option ``feedforward``: ``"none"`` (the
default, but for ``pid-ff``), ``"velocity"`` (velocity and acceleration feedforward from the
identified model's low-frequency inverse) or ``"zpetc"`` (Tomizuka's zero-phase-error
tracking controller of the identified model), added to the command by
:class:`controllers.feedforward.FeedforwardController`; the environment gives it the
reference's preview from the task's plan. The weights, internal model and design models the
kinds are designed with are those of :mod:`gantry_sim.design.defaults`.

Any other kind is a plug-in (:func:`build_plugin`, :mod:`gantry_sim.design.plugins`): an
import path ``package.module:factory``, or the name an installed package registers under the
entry-point group ``gantry_sim.controllers``. The names of :mod:`.defaults`,
:mod:`.plugins` and :mod:`.names` that were defined here are importable from here still.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controllers import (
    Controller,
    DiscretePlant,
    InternalModel,
    Limits,
    PIDController,
    VariablePeriodNMSS,
    Weights,
)
from controllers.feedforward import FEEDFORWARD_KINDS, FeedforwardController, make_feedforward
from controllers.learning_rc import ReferenceRepetitiveController, lowpass_q
from controllers.threads import single_threaded

from ..rig.axis_models import reference_plant
from ..rig.mjcf import AXES
from .cache import cached_minimal_controller, cached_nmss_controller
from .catalogue import (
    CATALOGUE,
    DEFAULT_FEEDFORWARD,
    DEFAULT_MODEL,
    FEEDFORWARD_NAMES,
    FEEDFORWARD_OPTION,
    MAX_BELT_HARMONICS,
    MODEL_KIND_NAMES,
    MODELS,
    PERIOD_MODES,
    ControllerKind,
    controller_kind,
)
from .defaults import (
    CONTROL_DT,
    DEFAULT_HARMONICS,
    OBSERVER_WEIGHTS,
    SAMPLES_PER_CYCLE,
    axis_weights,
    default_internal_model,
    design_model,
    drive_limits,
    minimal_weights,
    observer_state_weight,
)
from .names import PluginError, check_kind, is_builtin, shadowed_plugin
from .plugins import (
    ColdSwitchWarning,
    PluginController,
    PluginFault,
    as_controller,
    build_plugin,
    plugin_files,
    resolve_factory,
)

__all__ = [
    "CONTROL_DT",
    "DEFAULT_FEEDFORWARD",
    "DEFAULT_HARMONICS",
    "FEEDFORWARD_OPTION",
    "KINDS",
    "MAX_BELT_HARMONICS",
    "MODELS",
    "MODEL_KINDS",
    "OBSERVER_WEIGHTS",
    "PERIOD_MODES",
    "SAMPLES_PER_CYCLE",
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

if FEEDFORWARD_NAMES != FEEDFORWARD_KINDS:
    raise RuntimeError(
        f"the catalogue's feedforward names {FEEDFORWARD_NAMES} must be "
        f"controllers.feedforward's {FEEDFORWARD_KINDS}"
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


def _pid(axis, model, plant, limits, options):
    return pid_for(plant, limits=limits, **options)


# Each catalogued kind's builder(axis, model, plant, limits, options), by name.
_BUILDERS = {
    "nmss": lambda a, m, p, lim, o: _nmss(a, m, p, lim, "exact", o),
    "nmss-paper": lambda a, m, p, lim, o: _nmss(a, m, p, lim, "paper", o),
    "minimal": _minimal,
    "pid": _pid,
    "plugin-rc": _plugin,
    "pid-ff": _pid,
}
if set(_BUILDERS) != set(CATALOGUE):
    raise RuntimeError(
        f"the builders {sorted(_BUILDERS)} must be those of the catalogue's kinds "
        f"{sorted(CATALOGUE)}"
    )
KINDS: dict[str, ControllerKind] = {
    name: dataclasses.replace(kind, builder=_BUILDERS[name]) for name, kind in CATALOGUE.items()
}
"""The built-in kinds, by name: the catalogue's records with their builders."""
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
    """The options a built-in kind takes (its own and ``feedforward``), and those of them
    that are whole numbers. Raises ValueError for an unknown kind."""
    record = controller_kind(kind)
    return record.accepted, set(record.whole)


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
    record = KINDS[kind]
    known, integers = record.accepted, record.whole
    for key, value in options.items():
        if key not in known:
            raise ValueError(
                f"controller kind {kind!r} takes no option {key!r}; it takes: "
                f"{', '.join(sorted(known)) or 'none'}"
            )
        if key in integers and (isinstance(value, bool) or not isinstance(value, int)):
            raise ValueError(f"option {key} of {kind!r} must be a whole number; got {value!r}")
        if key in record.choices and value not in record.choices[key]:
            raise ValueError(
                f"option {key} of {kind!r} must be one of {', '.join(record.choices[key])}; "
                f"got {value!r}"
            )
        if key == FEEDFORWARD_OPTION and value not in FEEDFORWARD_KINDS:
            raise ValueError(
                f"option feedforward of {kind!r} must be one of {', '.join(FEEDFORWARD_KINDS)}; "
                f"got {value!r}"
            )
    plant = design_model(axis, model, directory=directory)
    options = dict(options)
    feedforward = options.pop(FEEDFORWARD_OPTION, record.default_feedforward)
    made = record.builder(axis, model, plant, drive_limits(axis), options)
    if feedforward != "none":
        made = FeedforwardController(made, make_feedforward(feedforward, plant))
    return _for_axis(made, axis)


def _for_axis(controller: Controller, axis: str) -> Controller:
    """``controller`` marked with the axis it is designed for: the environment refuses it on
    another (its model and drive limits are that axis's)."""
    controller.designed_for_axis = axis
    return controller
