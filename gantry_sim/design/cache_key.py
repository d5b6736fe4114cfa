"""The key of the design cache (:mod:`gantry_sim.design.cache`): a hash of a design's inputs
and of everything else its bits depend on (:func:`environment_fingerprint`)."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.util
import os
import platform
import sys
from pathlib import Path

import numpy as np

import controllers
from controllers import DiscretePlant, InternalModel, Limits, Weights

from .cache_entry import DESIGNS, FORMAT

__all__ = ["design_key", "environment_fingerprint"]

# This package's modules that make or read an entry: an edit of one is another key.
_CACHE_MODULES = ("cache.py", "cache_entry.py", "cache_key.py")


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
    for name in _CACHE_MODULES:
        add(f"gantry_sim/design/{name}", _read_bytes(Path(__file__).with_name(name)))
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
    if kind not in DESIGNS:
        raise TypeError(f"kind must be one of {', '.join(DESIGNS)}; got {kind!r}")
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
