"""A cache of designed controllers, so that a run whose designs are cached starts without
solving a Riccati equation or importing ``scipy.linalg``.

An NMSS or minimal-realization controller (:func:`cached_nmss_controller`,
:func:`cached_minimal_controller`) is looked up under a key that hashes everything its design
depends on: the plant model's coefficients, the internal model, the weights, the variant, the
limits, anti-windup and the other options, this project's version and the source of the
``controllers`` package, and the versions and builds of Python, numpy, scipy, python-control
and their BLAS libraries, and the CPU (whose instruction set selects the BLAS kernels). An
entry holds the design's matrices and the loop analysis (``controller.analysis``) as a numpy
``.npz`` file read without pickle; nothing read from the cache is executed. An entry is
checked (its key, a checksum of its arrays, their types, shapes and finiteness) and one that
is corrupt, truncated or does not match is a miss, designed afresh and written again. Entries
are written to a temporary file and renamed into place, so that concurrent processes (a
sweep's workers) read either a whole entry or none; a cache directory that cannot be created
or written (read-only, full) leaves the run as it would be without the cache.

A hit rebuilds the controller that the design would have built, to the last bit: the same
design matrices, the same kernel, the same analysis.

The directory is ``$GANTRY_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/gantry-rc``, else
``~/.cache/gantry-rc``; entries are in its ``designs`` subdirectory, and deleting it is
always safe. ``GANTRY_NO_CACHE=1`` turns the cache off (neither read nor written).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import importlib.util
import json
import math
import os
import platform
import sys
from collections.abc import Callable
from pathlib import Path
from tempfile import mkstemp

import numpy as np

import controllers
from controllers import (
    DiscretePlant,
    InternalModel,
    Limits,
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

__all__ = [
    "CACHE_DIR_ENV",
    "NO_CACHE_ENV",
    "cache_dir",
    "cached_minimal_controller",
    "cached_nmss_controller",
    "design_key",
]

CACHE_DIR_ENV = "GANTRY_CACHE_DIR"
NO_CACHE_ENV = "GANTRY_NO_CACHE"
# The layout of an entry; a change of it (or of anything the key hashes) makes old entries
# misses, never misread.
FORMAT = 2
_TRUE = ("1", "true", "yes", "on")
_FALSE = ("", "0", "false", "no", "off")
# The fields of a design that come from the caller, not from the cache.
_GIVEN = {"plant", "internal_model", "weights", "variant"}
_KINDS = {"nmss": NMSSDesign, "minimal": MinimalDesign}


def cache_enabled() -> bool:
    """Whether the cache is on: ``GANTRY_NO_CACHE`` unset or one of ``0``, ``false``, ``no``,
    ``off`` (or empty); ``1``, ``true``, ``yes``, ``on`` turn it off. Any other value is a
    ValueError naming the variable."""
    value = os.environ.get(NO_CACHE_ENV, "").strip().lower()
    if value in _TRUE:
        return False
    if value in _FALSE:
        return True
    raise ValueError(
        f"{NO_CACHE_ENV} must be 1 (no design cache) or 0 (the cache, the default); "
        f"got {os.environ[NO_CACHE_ENV]!r}"
    )


def cache_dir() -> Path | None:
    """The directory of the design cache's entries, or None when the cache is off
    (:func:`cache_enabled`). Not created here: the first entry written creates it."""
    if not cache_enabled():
        return None
    given = os.environ.get(CACHE_DIR_ENV, "")
    if given:
        root = Path(given).expanduser()
    else:
        xdg = os.environ.get("XDG_CACHE_HOME", "")
        # The XDG base directory rule: a relative path is to be ignored.
        base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
        root = base / "gantry-rc"
    return root / "designs"


# --- The key -------------------------------------------------------------------------------


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError:
        return b"(absent)"


def _package_dir(name: str) -> Path | None:
    """The directory of an importable package, found without importing it."""
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    if spec is None or spec.origin is None:
        return None
    return Path(spec.origin).parent


def _libraries(package: Path) -> list[str]:
    """The names and sizes of the shared libraries a wheel vendors beside ``package``
    (``numpy.libs``, ``scipy.libs``: their OpenBLAS, with a hash of its build in the name)."""
    libs = package.with_name(package.name + ".libs")
    try:
        return sorted(f"{p.name}:{p.stat().st_size}" for p in libs.iterdir())
    except OSError:
        return []


def _cpu() -> str:
    """What selects the BLAS kernels: the machine, the CPU model and its feature flags."""
    text = _read_bytes(Path("/proc/cpuinfo")).decode("utf-8", "replace")
    first = text.split("\n\n", 1)[0]
    keep = [
        line
        for line in first.splitlines()
        if line.split(":", 1)[0].strip()
        in ("vendor_id", "cpu family", "model", "model name", "flags", "Features", "CPU part")
    ]
    return "\n".join([platform.machine(), *keep])


@functools.cache
def environment_fingerprint() -> str:
    """A hash of what the designs' bits depend on besides their inputs: the version of this
    project and the source of the ``controllers`` package, Python, numpy, scipy and
    python-control (their version and build files, read without importing scipy or control)
    and the BLAS libraries they load, the CPU and the environment variables that change BLAS's
    choice of kernels."""
    from gantry_sim import __version__

    h = hashlib.sha256()

    def add(label: str, data: bytes | str) -> None:
        raw = data.encode() if isinstance(data, str) else data
        h.update(f"{label}:{len(raw)}:".encode())
        h.update(raw)

    add("format", str(FORMAT))
    add("gantry-rc", __version__)
    for path in sorted(Path(controllers.__file__).parent.glob("*.py")):
        add(f"controllers/{path.name}", _read_bytes(path))
    add("cache", _read_bytes(Path(__file__)))
    add("python", f"{sys.version} {sys.implementation.name} {sys.byteorder}")
    add("numpy", np.__version__)
    numpy_config = getattr(getattr(np, "__config__", None), "CONFIG", {})
    add("numpy-build", repr(numpy_config.get("Build Dependencies", {})))
    add("numpy-libs", "\n".join(_libraries(Path(np.__file__).parent)))
    for name, files in (
        ("scipy", ("version.py", "__config__.py")),
        ("control", ("_version.py", "__init__.py")),
        ("threadpoolctl", ()),
    ):
        where = _package_dir(name)
        if where is None:
            add(name, "(not installed)")
            continue
        for file in files:
            add(f"{name}/{file}", _read_bytes(where / file))
        add(f"{name}-libs", "\n".join(_libraries(where)))
    add("cpu", _cpu())
    for var in (
        "OPENBLAS_CORETYPE",
        "OPENBLAS_VERBOSE",
        "MKL_CBWR",
        "MKL_ENABLE_INSTRUCTIONS",
        "NPY_DISABLE_CPU_FEATURES",
    ):
        add(var, os.environ.get(var, "(unset)"))
    return h.hexdigest()


def _hex(x: float) -> str:
    return float(x).hex()


def _array_text(name: str, value) -> str:
    """A weight as text that tells any two different values apart: shape and the exact bits
    of each element."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"weight {name} is not an array of numbers: {exc}") from None
    return f"{name}{arr.shape}=" + ",".join(_hex(v) for v in arr.ravel())


def design_key(
    kind: str,
    plant: DiscretePlant,
    internal_model: InternalModel,
    weights: Weights,
    *,
    variant: str,
    limits: Limits,
    on_nonfinite: str,
    anti_windup: bool,
    allow_unstable: bool,
) -> str:
    """The cache key (64 hex digits) of a ``kind`` controller (``"nmss"`` or ``"minimal"``)
    designed from these inputs in this environment (:func:`environment_fingerprint`).

    Raises
    ------
    TypeError
        When an input is not of its type: such a design is not cached (the builder says
        what is wrong with it).
    """
    if kind not in _KINDS:
        raise TypeError(f"kind must be one of {', '.join(_KINDS)}; got {kind!r}")
    for name, value, cls in (
        ("plant", plant, DiscretePlant),
        ("internal_model", internal_model, InternalModel),
        ("weights", weights, Weights),
        ("limits", limits, Limits),
    ):
        if type(value) is not cls:
            raise TypeError(f"{name} must be a {cls.__name__}; got {type(value).__name__}")
    for name, value in (("anti_windup", anti_windup), ("allow_unstable", allow_unstable)):
        if not isinstance(value, bool):
            raise TypeError(f"{name} must be a bool; got {value!r}")
    if not isinstance(variant, str) or not isinstance(on_nonfinite, str):
        raise TypeError("variant and on_nonfinite must be strings")
    im = internal_model
    parts = [
        f"kind={kind}",
        f"variant={variant}",
        "a=" + ",".join(_hex(v) for v in plant.a),
        "b=" + ",".join(_hex(v) for v in plant.b),
        f"dt={_hex(plant.dt)}",
        f"input_delay={plant.input_delay}",
        f"period={im.period}",
        "harmonics=" + ",".join(str(h) for h in im.harmonics),
        f"dc={im.dc}",
        "frequencies=" + ",".join(_hex(w) for w in im.frequencies),
        f"realization={im.realization}",
        *(_array_text(f.name, getattr(weights, f.name)) for f in dataclasses.fields(weights)),
        f"limits={_hex(limits.lower)},{_hex(limits.upper)}",
        f"on_nonfinite={on_nonfinite}",
        f"anti_windup={anti_windup}",
        f"allow_unstable={allow_unstable}",
        f"environment={environment_fingerprint()}",
    ]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


# --- An entry ------------------------------------------------------------------------------


def _checksum(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape}:".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _design_arrays(design) -> dict[str, np.ndarray]:
    """The design's matrices by field name: every field but those the caller gives."""
    out = {}
    for f in dataclasses.fields(design):
        if f.name in _GIVEN:
            continue
        value = getattr(design, f.name)
        if not isinstance(value, np.ndarray):
            raise TypeError(f"design field {f.name} is a {type(value).__name__}, not an array")
        out[f.name] = value
    return out


def _entry_arrays(controller) -> dict[str, np.ndarray]:
    arrays = {f"design.{k}": v for k, v in _design_arrays(controller.design).items()}
    analysis = controller.analysis
    arrays["analysis.poles"] = np.asarray(analysis.poles)
    arrays["analysis.spectral_radius"] = np.asarray(analysis.spectral_radius, dtype=float)
    return arrays


def _expected_shapes(kind: str, plant: DiscretePlant, internal_model: InternalModel) -> dict:
    """The shape of each array of an entry, from the plant's and internal model's orders."""
    n, mb, nd = plant.n, len(plant.delayed_b), internal_model.order
    if kind == "nmss":
        s = n + mb - 1
        design = {
            "A_m": (s, s),
            "B_m": (s, 1),
            "C_m": (1, s),
            "state_feedback_gain": (1, s),
            "state_feedback_poles": (s,),
            "A_d": (nd, nd),
            "C_d": (1, nd),
            "observer_gain": (nd, 1),
            "observer_poles": (nd,),
            "measurement_row": (1, nd),
            "implemented_gain": (nd, 1),
        }
    else:
        r = max(n, mb)
        f = r + nd
        design = {
            "A_p": (r, r),
            "B_p": (r, 1),
            "C_p": (1, r),
            "state_feedback_gain": (1, r),
            "state_feedback_poles": (r,),
            "A_F": (f, f),
            "B_F": (f, 1),
            "C_F": (1, f),
            "C_d": (1, nd),
            "observer_gain": (f, 1),
            "observer_poles": (f,),
        }
    shapes = {f"design.{k}": v for k, v in design.items()}
    shapes["analysis.spectral_radius"] = ()
    return shapes


# An entry is an .npz of three members: ``index``, a JSON text (the format, the key, a
# checksum and each array's name, dtype and shape, in order), and ``float64`` and
# ``complex128``, the arrays of each dtype raveled and concatenated in that order (three
# members read faster than one per array).
_DTYPES = {"float64": np.float64, "complex128": np.complex128}


def _pack(key: str, arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The members of the entry of ``arrays`` under ``key``."""
    names = sorted(arrays)
    index, parts = [], {d: [] for d in _DTYPES}
    for name in names:
        a = np.asarray(arrays[name])
        dtype = a.dtype.name
        if dtype not in _DTYPES:
            raise TypeError(f"array {name} is of dtype {dtype}, not one of {', '.join(_DTYPES)}")
        index.append([name, dtype, list(a.shape)])
        parts[dtype].append(a.ravel())
    members = {
        d: np.concatenate(parts[d]) if parts[d] else np.zeros(0, dtype=t)
        for d, t in _DTYPES.items()
    }
    text = json.dumps(
        {"format": FORMAT, "key": key, "checksum": _checksum(arrays), "arrays": index}
    )
    return {"index": np.array(text), **members}


def _unpack(members: dict[str, np.ndarray], key: str) -> dict[str, np.ndarray] | None:
    """The arrays of an entry's members if they are whole and of ``key``, else None."""
    if set(members) != {"index", *_DTYPES}:
        return None
    index = members["index"]
    if index.dtype.kind != "U" or index.shape != ():
        return None
    try:
        meta = json.loads(str(index))
    except ValueError:
        return None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or meta.get("key") != key:
        return None
    offsets = dict.fromkeys(_DTYPES, 0)
    arrays = {}
    for d, t in _DTYPES.items():
        if members[d].dtype != t or members[d].ndim != 1:
            return None
    try:
        for name, dtype, shape in meta["arrays"]:
            size = math.prod(shape)
            if (
                dtype not in _DTYPES
                or not all(isinstance(n, int) and n >= 0 for n in shape)
                or name in arrays
            ):
                return None
            buffer = members[dtype]
            start = offsets[dtype]
            if start + size > buffer.size:
                return None
            arrays[name] = buffer[start : start + size].reshape(shape).copy()
            offsets[dtype] = start + size
    except (TypeError, ValueError, KeyError):
        return None
    if any(offsets[d] != members[d].size for d in _DTYPES):
        return None
    if meta.get("checksum") != _checksum(arrays):
        return None
    return arrays


def _read_entry(path: Path, key: str, kind: str, plant, internal_model) -> dict | None:
    """The arrays of the entry at ``path`` if it is whole and is the entry of ``key`` for
    this ``kind``, plant and internal model, else None (absent, unreadable, truncated,
    corrupt, of another key or format, or not of these orders)."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            members = {name: npz[name] for name in npz.files}
    except Exception:
        # Whatever a damaged file makes the zip or npy reader raise (BadZipFile, a header
        # that does not parse, an unknown compression method, ...): a miss.
        return None
    arrays = _unpack(members, key)
    if arrays is None:
        return None
    cls = _KINDS[kind]
    names = {f"design.{f.name}" for f in dataclasses.fields(cls) if f.name not in _GIVEN}
    if set(arrays) != names | {"analysis.poles", "analysis.spectral_radius"}:
        return None
    expected = _expected_shapes(kind, plant, internal_model)
    for name, value in arrays.items():
        if not np.all(np.isfinite(value)):
            return None
        want = expected.get(name)
        if want is not None and value.shape != want:
            return None
    if arrays["analysis.poles"].ndim != 1:
        return None
    return arrays


def _write_entry(directory: Path, path: Path, key: str, arrays: dict[str, np.ndarray]) -> None:
    """Write the entry atomically: into a temporary file of ``directory``, then renamed to
    ``path``. A failure to write (no such directory and none can be made, read-only, full)
    leaves no file behind and is not an error: the cache is only a cache."""
    members = _pack(key, arrays)
    tmp = None
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd, tmp = mkstemp(dir=directory, prefix=".tmp-", suffix=".npz")
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **members)
        os.replace(tmp, path)
        tmp = None
    except OSError:
        pass
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def _rebuild(kind: str, arrays: dict, plant, internal_model, weights, variant, options: dict):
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


def _cached(kind: str, build: Callable, plant, internal_model, weights, variant, options: dict):
    """The controller from the cache if there, else ``build()``'s, written to the cache."""
    directory = cache_dir()
    if directory is None:
        return build()
    try:
        key = design_key(kind, plant, internal_model, weights, variant=variant, **options)
    except TypeError:
        return build()  # an input of a wrong type: the builder says what is wrong
    path = directory / f"{kind}-{key}.npz"
    arrays = _read_entry(path, key, kind, plant, internal_model)
    if arrays is not None:
        try:
            return _rebuild(kind, arrays, plant, internal_model, weights, variant, options)
        except (ValueError, TypeError, ArithmeticError, controllers.ControllersError):
            pass  # an entry that does not make this controller: a miss, rewritten below
    controller = build()
    try:
        entry = _entry_arrays(controller)
        if all(np.all(np.isfinite(a)) for a in entry.values()):
            _write_entry(directory, path, key, entry)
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
