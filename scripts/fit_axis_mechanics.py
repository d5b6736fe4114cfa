"""Fit the physical parameters of the gantry's MJCF axes to the rig's axis models.

Each axis is a carriage on a slide joint driven by a velocity servo (force = kf * act -
kv * v, act the drive input in volts after an optional first-order lag standing for the
drive's delay), carrying a small tree of bodies on slide joints with stiffness and damping
along the same direction (gantry_sim.identification.axis_mechanics). The fits
(gantry_sim.identification.mechanics_fit) match the continuous response from drive volts to
measured metres to the reference model (the rig's X model, the student project's Y and Z:
models/README.md) and print the figures that models/gantry.xml uses. Usage:
    python scripts/fit_axis_mechanics.py [x|y|z]             the continuous fit
    python scripts/fit_axis_mechanics.py --refine [x|y|z]    the MJCF axis as simulated

The servo drives (models/gantry-servo.xml, gantry_sim.rig.servo) replace the servo's
``kf * act - kv * v`` by a PI velocity loop on the axis's drive line, fitted with the bounds
of a physical axis (gantry_sim.identification.mechanics_fit.fit_servo); the MJCF is written
from gantry.xml and the figures by gantry_sim.identification.servo_mjcf. Usage:
    python scripts/fit_axis_mechanics.py --servo [x|y|z]       the continuous fit
    python scripts/fit_axis_mechanics.py --servo --refine [x|y|z]   the MJCF axis as simulated
    python scripts/fit_axis_mechanics.py --servo --write FIGURES.json   gantry-servo.xml
"""

import sys
from pathlib import Path

import mujoco

from gantry_sim.identification.axis_mechanics import TOPOLOGY
from gantry_sim.identification.mechanics_fit import Figure, fit, fit_servo, refine_figures
from gantry_sim.identification.servo_mjcf import write_servo

MODELS = Path(__file__).resolve().parents[1] / "models"  # the checkout's, which --write edits


def joint_figures(m, name: str) -> list[Figure]:
    """The mass (where TOPOLOGY does not fix it), stiffness and damping of each joint of axis
    ``name`` but its carriage, on the compiled model ``m`` (each joint named as its body)."""
    fixed = {b.name for b in TOPOLOGY[name].bodies if b.mass is not None}
    out = []
    for j in range(m.njnt):
        jn = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or ""
        if not jn.startswith(name + "_") or jn.endswith("_carriage"):
            continue
        body, dof = m.jnt_bodyid[j], m.jnt_dofadr[j]
        if jn not in fixed:
            out.append(
                Figure(
                    f"{jn} mass",
                    lambda b=body: m.body_mass[b],
                    lambda v, b=body: m.body_mass.__setitem__(b, v),
                )
            )
        out.append(
            Figure(
                f"{jn} stiffness",
                lambda j=j: m.jnt_stiffness[j],
                lambda v, j=j: m.jnt_stiffness.__setitem__(j, v),
            )
        )
        out.append(
            Figure(
                f"{jn} damping",
                lambda d=dof: m.dof_damping[d],
                lambda v, d=dof: m.dof_damping.__setitem__(d, v),
            )
        )
    return out


def refine(name: str) -> str:
    """Adjust gantry.xml's axis (the ideal-damper drives, 1 ms) to match its model."""
    from gantry_sim.rig.physics import SCENE, GantryPhysics

    ph = GantryPhysics(SCENE)
    m = ph.model
    act = ph.actuator_index(name)
    params = [
        Figure(
            "kv (biasprm[2], negated)",
            lambda: -m.actuator_biasprm[act, 2],
            lambda v: m.actuator_biasprm.__setitem__((act, 2), -v),
        ),
        Figure(
            "kf (gainprm[0])",
            lambda: m.actuator_gainprm[act, 0],
            lambda v: m.actuator_gainprm.__setitem__((act, 0), v),
        ),
    ]
    if m.actuator_dyntype[act] != 0:
        params.append(
            Figure(
                "lag (dynprm[0])",
                lambda: m.actuator_dynprm[act, 0],
                lambda v: m.actuator_dynprm.__setitem__((act, 0), v),
            )
        )
    return refine_figures(name, ph, params + joint_figures(m, name), max_nfev=400)


def refine_servo(name: str) -> str:
    """Adjust gantry-servo.xml's axis (0.5 ms) to match its model, each figure within a factor
    1.5 of the continuous fit."""
    import numpy as np

    from gantry_sim.rig.physics import SERVO_SCENE, GantryPhysics

    ph = GantryPhysics(SERVO_SCENE)
    m = ph.model
    p, i = ph.actuator_indices(name)
    kvc = m.actuator_gainprm[p, 0] / -m.actuator_biasprm[p, 2]

    def set_kv(v):
        m.actuator_biasprm[p, 2] = -v
        m.actuator_gainprm[p, 0] = v * kvc

    def set_ki(v):
        m.actuator_biasprm[i, 1] = -v
        m.actuator_gainprm[i, 0] = v * kvc

    params = [
        Figure("kv", lambda: -m.actuator_biasprm[p, 2], set_kv),
        Figure("ki", lambda: -m.actuator_biasprm[i, 1], set_ki),
        *joint_figures(m, name),
    ]
    bound = np.full(len(params), np.log(1.5))
    return refine_figures(name, ph, params, " (servo)", max_nfev=200, bounds=(-bound, bound))


def main(args: list[str]) -> None:
    if args and args[0] == "--servo":
        args = args[1:]
        if args and args[0] == "--write":
            out = write_servo(args[1], MODELS / "gantry.xml", MODELS / "gantry-servo.xml")
            print(f"wrote {out}")
        elif args and args[0] == "--refine":
            for name in args[1:] or ["x", "y", "z"]:
                print(refine_servo(name))
        else:
            for name in args or ["x", "y", "z"]:
                print(fit_servo(name).report())
    elif args and args[0] == "--refine":
        for name in args[1:] or ["x", "y", "z"]:
            print(refine(name))
    else:
        for name in args or ["x", "y", "z"]:
            print(fit(name).report())


if __name__ == "__main__":
    main(sys.argv[1:])
