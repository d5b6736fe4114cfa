"""The physics-rate work in C: :class:`gantry_sim.rig.physics.GantryPhysics` steps through the
optional extension ``gantry_sim.rig._cphysics`` where the install built it.

A control period is then one call into C, which runs its physics steps with the rig's
physics-rate forces (force ripple, Stribeck level) before each step and the servo drives' work
(force statistics and limit flags, anti-windup, I^2 t fold-back) after it, calling MuJoCo's
own ``mj_step``. It gives the bits of the Python reference, ``GantryPhysics``'s own loop
(``tests/test_gantry_sim/test_native_physics.py``), which runs where the extension is not
built or :data:`PHYSICS_VARIABLE` says ``python``.

The C code reads no MuJoCo struct and includes no MuJoCo header, so it cannot disagree with
the MuJoCo it runs against about a struct's layout: it is handed ``mj_step`` from the very
``libmujoco`` the Python bindings loaded, the model's and data's addresses as opaque
pointers, and the addresses of the float64 arrays the bindings expose. :func:`mj_step_address`
finds that library, and refuses one whose version is not the bindings'.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # imported where used: the backend check needs no MuJoCo
    import mujoco

try:
    from . import _cphysics
except ImportError:  # no C compiler at install: the Python reference steps the physics
    _cphysics = None

__all__ = [
    "AT_LIMIT_COLUMN",
    "FOLDED_COLUMN",
    "HEAT_COLUMN",
    "PHYSICS_BACKENDS",
    "PHYSICS_VARIABLE",
    "STATE_COLUMNS",
    "STATS_COLUMNS",
    "MuJoCoError",
    "NativePhysicsError",
    "mj_step_address",
    "physics_backend",
]

PHYSICS_VARIABLE = "GANTRY_PHYSICS"
PHYSICS_BACKENDS = ("native", "python")
# Per servo drive, the C stepper's state: heat (N^2 s above the continuous rating), folded
# (1.0 or 0.0), then its statistics (steps, sum of F^2, peak |F|, steps at the limit, peak I^2 t
# use) and whether the last call reached the force limit.
STATE_COLUMNS = 8
HEAT_COLUMN, FOLDED_COLUMN, AT_LIMIT_COLUMN = 0, 1, 7
STATS_COLUMNS = slice(2, 7)  # the columns of a DriveWindow (gantry_sim.rig.servo)
if _cphysics is not None and _cphysics.STATE_COLUMNS != STATE_COLUMNS:
    raise ImportError(
        f"gantry_sim.rig._cphysics has {_cphysics.STATE_COLUMNS} state columns, this module "
        f"{STATE_COLUMNS}: rebuild the package"
    )


MuJoCoError = _cphysics.MuJoCoError if _cphysics is not None else RuntimeError


class NativePhysicsError(RuntimeError):
    """The native physics cannot run against this MuJoCo (its library not found, or of
    another version than the Python bindings')."""


def physics_backend() -> str:
    """The physics-rate loop a :class:`~gantry_sim.rig.physics.GantryPhysics` built now
    uses: ``"native"`` where the C extension is built and :data:`PHYSICS_VARIABLE` does not
    say ``"python"``, else ``"python"``. ``GANTRY_PHYSICS=native`` without the extension is
    an error, not a quiet fallback."""
    asked = os.environ.get(PHYSICS_VARIABLE, "")
    if asked not in ("", *PHYSICS_BACKENDS):
        shown = repr(asked) if len(asked) <= 40 else f"{asked[:40]!r}... ({len(asked)} characters)"
        raise ValueError(
            f"{PHYSICS_VARIABLE}={shown} is not a physics backend; use one of "
            f"{', '.join(PHYSICS_BACKENDS)} (or leave it unset)"
        )
    if asked == "python":
        return "python"
    if _cphysics is None:
        if asked == "native":
            raise NativePhysicsError(
                f"{PHYSICS_VARIABLE}=native, but the C extension gantry_sim.rig._cphysics was "
                "not built (no C compiler at install); unset it to use the Python physics"
            )
        return "python"
    return "native"


_ADDRESS: dict[str, int] = {}
_HANDLERS: dict[str, tuple] = {}
_READOUT: dict[str, tuple] = {}
# What an open-loop sequence recomputes after each step, as GantryPhysics.open_loop does
_READOUT_SYMBOLS = ("mj_kinematics", "mj_tendon", "mj_sensorPos")
# MuJoCo's thread-local log handler, which its own bindings install to catch mju_error: the
# stepper installs one for each call, so that an error in mj_step raises instead of ending the
# process (absent from a library: no catch, as before)
_LOG_SYMBOLS = ("_mjPRIVATE_setTlsLogHandler", "_mjPRIVATE_getGlobalLogHandler")


def log_handler_addresses() -> tuple:
    """The addresses of MuJoCo's ``_mjPRIVATE_setTlsLogHandler`` and
    ``_mjPRIVATE_getGlobalLogHandler`` in the library :func:`mj_step_address` found, or
    (None, None) where it does not export them."""
    import mujoco

    mj_step_address()
    return _HANDLERS[mujoco.mj_versionString()]


def mj_step_address(expected_version: str | None = None) -> int:
    """The address of ``mj_step`` in the ``libmujoco`` the Python bindings loaded.

    ``expected_version``: the version that library must report (default: the bindings',
    ``mujoco.mj_versionString()``). A library of another version, or none loaded beside the
    bindings, raises :class:`NativePhysicsError` naming both."""
    import mujoco

    expected = mujoco.mj_versionString() if expected_version is None else expected_version
    if expected in _ADDRESS:
        return _ADDRESS[expected]
    here = Path(mujoco.__file__).parent
    candidates = sorted(here.glob("libmujoco.so*")) + sorted(here.glob("libmujoco*.dylib"))
    lib = None
    for path in candidates:
        try:  # only the instance already loaded: never a second copy of MuJoCo
            lib = ctypes.CDLL(str(path), mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
            break
        except OSError:
            continue
    if lib is None:
        raise NativePhysicsError(
            f"no libmujoco loaded by the Python bindings was found in {here}; set "
            f"{PHYSICS_VARIABLE}=python to use the Python physics"
        )
    lib.mj_versionString.restype = ctypes.c_char_p
    found = lib.mj_versionString().decode()
    if found != expected:
        raise NativePhysicsError(
            f"the native physics needs MuJoCo {expected}, but the loaded library {path.name} "
            f"is MuJoCo {found}; reinstall mujoco, or set {PHYSICS_VARIABLE}=python"
        )
    address = ctypes.cast(lib.mj_step, ctypes.c_void_p).value
    handlers = []
    for name in _LOG_SYMBOLS:
        try:
            handlers.append(ctypes.cast(getattr(lib, name), ctypes.c_void_p).value)
        except AttributeError:
            handlers.append(None)
    _READOUT[expected] = tuple(
        ctypes.cast(getattr(lib, name), ctypes.c_void_p).value for name in _READOUT_SYMBOLS
    )
    _ADDRESS[expected] = address
    _HANDLERS[expected] = tuple(handlers) if all(handlers) else (None, None)
    return address


def stepper(model: mujoco.MjModel, data: mujoco.MjData, state, keep: tuple):
    """A ``_cphysics.Stepper`` for ``model`` and ``data``: its drives' state in ``state`` (a
    C-contiguous float64 array, one row of ``STATE_COLUMNS`` per drive), ``keep`` the
    objects it must keep alive besides the arrays it writes."""
    import mujoco

    arrays = {
        "qpos": data.qpos,
        "qvel": data.qvel,
        "qfrc_applied": data.qfrc_applied,
        "dof_frictionloss": model.dof_frictionloss,
        "actuator_force": data.actuator_force,
        "tendon_actfrcrange": model.tendon_actfrcrange,
        "act": data.act,
        "state": state,
    }
    for name, a in (arrays | {"ctrl": data.ctrl, "sensordata": data.sensordata}).items():
        if a.dtype != "float64" or not a.flags["C_CONTIGUOUS"]:
            raise NativePhysicsError(f"{name} must be a C-contiguous float64 array; got {a.dtype}")
    addresses = {name: (a.ctypes.data if a.size else 0) for name, a in arrays.items()}
    set_log, get_log = log_handler_addresses()
    sizes = (
        data.qpos.size,
        data.qvel.size,
        data.actuator_force.size,
        model.tendon_actfrcrange.shape[0],
        data.act.size,
        state.shape[0],
    )
    out = _cphysics.Stepper(
        mj_step=mj_step_address(),
        model=model._address,
        data=data._address,
        keep=(model, data, *arrays.values(), *keep),
        sizes=sizes,
        set_log_handler=set_log,
        get_log_handler=get_log,
        **addresses,
    )
    # open_loop's drive inputs and readings: views into data, which the stepper keeps alive
    ctrl, readings = data.ctrl, data.sensordata
    out.set_open_loop(
        _READOUT[mujoco.mj_versionString()],
        ctrl.ctypes.data if ctrl.size else 0,
        ctrl.size,
        readings.ctypes.data if readings.size else 0,
        readings.size,
    )
    return out
