"""The entries of the design cache (:mod:`gantry_sim.design.cache`): a controller's design
matrices and loop analysis as a numpy ``.npz`` file, written atomically, read without pickle
and checked before use.

An entry has three members: ``index``, a JSON text (the format, the key, a checksum of the
arrays and each array's name, dtype and shape, in order), and ``float64`` and ``complex128``,
the arrays of each dtype raveled and concatenated in that order (three members read faster
than one per array).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import math
import os
import stat
import time
from pathlib import Path
from tempfile import mkstemp

import numpy as np

from controllers import DiscretePlant, InternalModel, LinearController, MinimalDesign, NMSSDesign

__all__ = [
    "DESIGNS",
    "FORMAT",
    "GIVEN",
    "MAX_CACHE_BYTES",
    "MAX_CACHE_ENTRIES",
    "entry_arrays",
    "prune",
    "read_entry",
    "write_entry",
]

# The layout of an entry; a change of it (or of anything the key hashes) makes old entries
# misses, never misread.
FORMAT = 2
# The designs an entry can hold, by kind.
DESIGNS = {"nmss": NMSSDesign, "minimal": MinimalDesign}
# The fields of a design that come from the caller, not from the cache.
GIVEN = frozenset({"plant", "internal_model", "weights", "variant"})
_DTYPES = {"float64": np.float64, "complex128": np.complex128}
# bytes: the largest entry read (the largest design the limits allow holds a few MB)
MAX_ENTRY_BYTES = 64 << 20
# The cache's bounds: past either, the least recently used entries (by modification time,
# which a hit renews) are removed until it is within three quarters of both. A gantry
# design's entry is about 10 kB and every edit of the controllers package makes new keys.
MAX_CACHE_BYTES = 128 << 20
MAX_CACHE_ENTRIES = 2000
# s: a temporary file older than this is a writer's that died before renaming it
STALE_TMP_S = 3600.0


def _checksum(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape}:".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _design_arrays(design: NMSSDesign | MinimalDesign) -> dict[str, np.ndarray]:
    """The design's matrices by field name: every field but those the caller gives."""
    out = {}
    for f in dataclasses.fields(design):
        if f.name in GIVEN:
            continue
        value = getattr(design, f.name)
        if not isinstance(value, np.ndarray):
            raise TypeError(f"design field {f.name} is a {type(value).__name__}, not an array")
        out[f.name] = value
    return out


def entry_arrays(controller: LinearController) -> dict[str, np.ndarray]:
    """What an entry stores of ``controller``: its design's matrices and its analysis."""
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


def read_entry(
    path: Path, key: str, kind: str, plant: DiscretePlant, internal_model: InternalModel
) -> dict[str, np.ndarray] | None:
    """The arrays of the entry at ``path`` if it is whole and is the entry of ``key`` for
    this ``kind``, plant and internal model, else None (absent, unreadable, truncated,
    corrupt, of another key or format, or not of these orders)."""
    try:
        # Opened without blocking and read only if it is a regular file of a sane size: a
        # FIFO or a device in its place is a miss, not a hang.
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        try:
            info = os.fstat(fd)
            if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_ENTRY_BYTES:
                return None
            with os.fdopen(os.dup(fd), "rb") as f:
                data = f.read(MAX_ENTRY_BYTES + 1)
        finally:
            os.close(fd)
        if len(data) > MAX_ENTRY_BYTES:
            return None
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            members = {name: npz[name] for name in npz.files}
    except Exception:
        # Whatever a damaged file makes the zip or npy reader raise (BadZipFile, a header
        # that does not parse, an unknown compression method, ...): a miss.
        return None
    arrays = _unpack(members, key)
    if arrays is None:
        return None
    with contextlib.suppress(OSError):  # a hit: recently used (a read-only cache stays as is)
        os.utime(path)
    cls = DESIGNS[kind]
    names = {f"design.{f.name}" for f in dataclasses.fields(cls) if f.name not in GIVEN}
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


def write_entry(directory: Path, path: Path, key: str, arrays: dict[str, np.ndarray]) -> None:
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
    prune(directory, keep=path)


def prune(
    directory: Path,
    *,
    max_bytes: int = MAX_CACHE_BYTES,
    max_entries: int = MAX_CACHE_ENTRIES,
    keep: Path | None = None,
    now: float | None = None,
) -> list[Path]:
    """Bound the cache in ``directory``: when its entries (``*.npz``) exceed ``max_bytes`` or
    ``max_entries``, remove the least recently used (oldest modification time first; ``keep``,
    the entry just written, last) until both are within three quarters of the bound; remove
    temporary files older than :data:`STALE_TMP_S`. Returns what was removed. A file another
    process removed meanwhile, or one that cannot be removed, is passed over."""
    now = time.time() if now is None else now
    removed: list[Path] = []
    entries = []
    try:
        with os.scandir(directory) as it:
            for e in it:
                try:
                    info = e.stat(follow_symlinks=False)
                except OSError:
                    continue
                if not stat.S_ISREG(info.st_mode):
                    continue
                if e.name.startswith(".tmp-"):
                    if now - info.st_mtime > STALE_TMP_S:
                        with contextlib.suppress(OSError):
                            os.unlink(e.path)
                            removed.append(Path(e.path))
                elif e.name.endswith(".npz"):
                    last = keep is not None and e.path == str(keep)
                    entries.append((last, info.st_mtime, e.name, info.st_size, e.path))
    except OSError:
        return removed
    total = sum(size for _, _, _, size, _ in entries)
    if total <= max_bytes and len(entries) <= max_entries:
        return removed
    entries.sort()  # the one just written last, then the oldest first (ties by name)
    count = len(entries)
    for _, _, _, size, path in entries:
        if total <= 0.75 * max_bytes and count <= 0.75 * max_entries:
            break
        try:
            os.unlink(path)
        except OSError:
            continue
        removed.append(Path(path))
        total -= size
        count -= 1
    return removed
