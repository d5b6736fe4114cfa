"""A cache of designed controllers, so that a run whose designs are cached starts without
solving a Riccati equation or importing ``scipy.linalg``.

An NMSS or minimal-realization controller (:func:`cached_nmss_controller`,
:func:`cached_minimal_controller`) is looked up under a key (:mod:`.cache_key`) that hashes
everything its design depends on: the plant model's coefficients, the internal model, the
weights, the variant, the limits, anti-windup and the other options, this project's version
and the source of the ``controllers`` package, the versions and builds of Python, numpy,
scipy, python-control and their BLAS libraries, and the CPU (whose instruction set selects
the BLAS kernels). An entry (:mod:`.cache_entry`) holds the design's matrices and the loop
analysis (``controller.analysis``) as a numpy ``.npz`` file read without pickle; nothing read
from the cache is executed. An entry is checked (its key, a checksum of its arrays, their
types, shapes and finiteness) and one that is corrupt, truncated or does not match is a
miss, designed afresh and written again. Entries are written to a temporary file and renamed
into place, so that concurrent processes (a sweep's workers) read either a whole entry or
none; a cache directory that cannot be created or written (read-only, full) leaves the run
as it would be without the cache.

A hit rebuilds the controller that the design would have built, to the last bit: the same
design matrices, the same kernel, the same analysis. The NMSS that follows the belt's period
(:class:`controllers.VariablePeriodNMSS`, re-designed at run time) is not cached.

The directory is ``$GANTRY_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/gantry-rc``, else
``~/.cache/gantry-rc``; entries are in its ``designs`` subdirectory, and deleting it is
always safe. The cache is bounded (:func:`.cache_entry.prune`, at each write): past 128 MB or
2000 entries, the least recently used entries are removed. ``GANTRY_NO_CACHE=1`` turns the
cache off (neither read nor written).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

import controllers
from controllers import (
    DiscretePlant,
    InternalModel,
    Limits,
    LinearController,
    LoopAnalysis,
    MinimalDesign,
    MinimalObserverRepetitiveController,
    NMSSDesign,
    NMSSRepetitiveController,
    Weights,
    minimal_controller,
    nmss_controller,
)
from controllers.threads import single_threaded

from .cache_entry import entry_arrays, read_entry, write_entry
from .cache_key import design_key

__all__ = [
    "CACHE_DIR_ENV",
    "NO_CACHE_ENV",
    "cache_dir",
    "cache_enabled",
    "cached_minimal_controller",
    "cached_nmss_controller",
]

CACHE_DIR_ENV = "GANTRY_CACHE_DIR"
NO_CACHE_ENV = "GANTRY_NO_CACHE"
_TRUE = ("1", "true", "yes", "on")
_FALSE = ("", "0", "false", "no", "off")


def cache_enabled() -> bool:
    """Whether the cache is on: ``GANTRY_NO_CACHE`` unset or one of ``0``, ``false``, ``no``,
    ``off`` (or empty); ``1``, ``true``, ``yes``, ``on`` turn it off. Any other value is a
    ValueError naming the variable."""
    value = os.environ.get(NO_CACHE_ENV, "").strip().lower()
    if value in _TRUE:
        return False
    if value in _FALSE:
        return True
    given = os.environ[NO_CACHE_ENV]
    shown = repr(given) if len(given) <= 40 else f"{given[:40]!r}... ({len(given)} characters)"
    raise ValueError(
        f"{NO_CACHE_ENV} must be 1 (no design cache) or 0 (the cache, the default); got {shown}"
    )


def cache_dir() -> Path | None:
    """The directory of the design cache's entries, or None when the cache is off
    (:func:`cache_enabled`). Not created here: the first entry written creates it."""
    if not cache_enabled():
        return None
    given = os.environ.get(CACHE_DIR_ENV, "")
    try:
        if given:
            root = Path(given).expanduser()
        else:
            xdg = os.environ.get("XDG_CACHE_HOME", "")
            # The XDG base directory rule: a relative path is to be ignored.
            base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
            root = base / "gantry-rc"
    except RuntimeError as exc:  # no home directory to expand ~ or ~user into
        shown = f"{CACHE_DIR_ENV}={given!r}" if given else "the default (~/.cache/gantry-rc)"
        raise ValueError(
            f"the design cache's directory, {shown}, cannot be found ({exc}); set "
            f"{CACHE_DIR_ENV} to a directory, or {NO_CACHE_ENV}=1"
        ) from None
    return root / "designs"


def _rebuild(
    kind: str,
    arrays: dict[str, np.ndarray],
    plant: DiscretePlant,
    internal_model: InternalModel,
    weights: Weights,
    variant: str,
    options: dict,
) -> LinearController:
    """The controller of a cached entry: its design from the stored matrices and the given
    inputs, its kernel compiled from that design, its analysis the stored one."""
    fields = {k.removeprefix("design."): v for k, v in arrays.items() if k.startswith("design.")}
    if kind == "nmss":
        design = NMSSDesign(
            plant=plant, internal_model=internal_model, variant=variant, weights=weights, **fields
        )
        controller = NMSSRepetitiveController(
            design,
            limits=options["limits"],
            on_nonfinite=options["on_nonfinite"],
            anti_windup=options["anti_windup"],
        )
    else:
        design = MinimalDesign(
            plant=plant, internal_model=internal_model, weights=weights, **fields
        )
        controller = MinimalObserverRepetitiveController(
            design,
            limits=options["limits"],
            on_nonfinite=options["on_nonfinite"],
            anti_windup=options["anti_windup"],
        )
    poles = arrays["analysis.poles"]
    radius = float(arrays["analysis.spectral_radius"])
    if poles.shape[0] != len(plant.canonical_matrices()[0]) + controller.state_size:
        raise ValueError("the cached analysis is not of this loop")
    if radius != float(np.max(np.abs(poles))):
        raise ValueError("the cached spectral radius is not that of the cached poles")
    if radius >= 1.0 and not options["allow_unstable"]:
        raise ValueError("an unstable loop is never cached without allow_unstable")
    controller.analysis = LoopAnalysis(poles=poles, spectral_radius=radius)
    return controller


def _cached(
    kind: str,
    build: Callable[[], LinearController],
    plant: DiscretePlant,
    internal_model: InternalModel,
    weights: Weights,
    variant: str,
    options: dict,
) -> LinearController:
    """The controller from the cache if there, else ``build()``'s, written to the cache."""
    directory = cache_dir()
    if directory is None:
        return build()
    try:
        key = design_key(kind, plant, internal_model, weights, variant=variant, **options)
    except TypeError:
        return build()  # an input of a wrong type: the builder says what is wrong
    path = directory / f"{kind}-{key}.npz"
    arrays = read_entry(path, key, kind, plant, internal_model)
    if arrays is not None:
        try:
            return _rebuild(kind, arrays, plant, internal_model, weights, variant, options)
        except (ValueError, TypeError, ArithmeticError, controllers.ControllersError):
            pass  # an entry that does not make this controller: a miss, rewritten below
    controller = build()
    try:
        entry = entry_arrays(controller)
        if all(np.all(np.isfinite(a)) for a in entry.values()):
            write_entry(directory, path, key, entry)
    except (TypeError, ValueError):
        pass  # a design this cache cannot store as arrays of numbers: not cached
    return controller


@single_threaded(scipy=False)
def cached_nmss_controller(
    plant: DiscretePlant,
    internal_model: InternalModel,
    *,
    weights: Weights = Weights(),
    variant: str = "exact",
    limits: Limits = Limits(),
    on_nonfinite: str = "raise",
    anti_windup: bool = True,
    allow_unstable: bool = False,
    observer_poles=None,
    state_feedback=None,
) -> NMSSRepetitiveController:
    """:func:`controllers.nmss_controller` through the design cache: the same controller, to
    the last bit, read from the cache when it holds the design. A design with
    ``observer_poles`` or ``state_feedback`` is not cached.

    Parameters
    ----------
    plant, internal_model, weights, variant, limits, on_nonfinite, anti_windup, allow_unstable,
    observer_poles, state_feedback
        As for :func:`controllers.nmss_controller`.

    Returns
    -------
    NMSSRepetitiveController
        With ``analysis`` set, as the factory's.

    Raises
    ------
    controllers.DesignError, controllers.UnstableLoopError
        As :func:`controllers.nmss_controller` (an invalid or unstable design is never
        cached, so it is always designed, and refused, afresh).
    """
    options = dict(
        limits=limits,
        on_nonfinite=on_nonfinite,
        anti_windup=anti_windup,
        allow_unstable=allow_unstable,
    )

    def build():
        return nmss_controller(
            plant,
            internal_model,
            weights=weights,
            variant=variant,
            observer_poles=observer_poles,
            state_feedback=state_feedback,
            **options,
        )

    if observer_poles is not None or state_feedback is not None:
        return build()
    return _cached("nmss", build, plant, internal_model, weights, variant, options)


@single_threaded(scipy=False)
def cached_minimal_controller(
    plant: DiscretePlant,
    internal_model: InternalModel,
    *,
    weights: Weights = Weights(),
    limits: Limits = Limits(),
    on_nonfinite: str = "raise",
    anti_windup: bool = True,
    allow_unstable: bool = False,
    observer_poles=None,
) -> MinimalObserverRepetitiveController:
    """:func:`controllers.minimal_controller` through the design cache, as
    :func:`cached_nmss_controller` (a design with ``observer_poles`` is not cached).

    Parameters
    ----------
    plant, internal_model, weights, limits, on_nonfinite, anti_windup, allow_unstable,
    observer_poles
        As for :func:`controllers.minimal_controller`.

    Returns
    -------
    MinimalObserverRepetitiveController
        With ``analysis`` set, as the factory's.
    """
    options = dict(
        limits=limits,
        on_nonfinite=on_nonfinite,
        anti_windup=anti_windup,
        allow_unstable=allow_unstable,
    )

    def build():
        return minimal_controller(
            plant, internal_model, weights=weights, observer_poles=observer_poles, **options
        )

    if observer_poles is not None:
        return build()
    return _cached("minimal", build, plant, internal_model, weights, "exact", options)
