"""The scene of :class:`GantryPhysics` beyond its axes: the conveyor belt, the payload on
the gripper, the parts (parked, placed, grasped, released) and, for the recordings, the
geometry and the poses of the moving bodies.

:class:`SceneAccess` is a part of :class:`gantry_sim.rig.physics.GantryPhysics`, which
sets up the ids its methods share: ``parts``, ``_belt``, ``_nominal_belt_speed``,
``_gripper_body``, ``_gripper_mass``, ``_gripper_site``, ``_arrival_site``, ``_bin_site``,
``_scene_ids``, ``_scene_list`` and ``_scratch``.
"""

from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["SceneAccess"]


class SceneAccess:
    """The scene's part of :class:`gantry_sim.rig.physics.GantryPhysics`."""

    # -- the conveyor ---------------------------------------------------------------------
    @property
    def nominal_belt_speed(self) -> float:
        """The conveyor belt's surface velocity (m/s) in the MJCF."""
        return self._nominal_belt_speed

    def set_belt_speed(self, speed: float) -> None:
        """The conveyor belt's surface velocity along X (m/s) from now on."""
        self.model.geom_surfacevel[self._belt, 0] = speed

    def belt_speed(self) -> float:
        return float(self.model.geom_surfacevel[self._belt, 0])

    # -- payload ---------------------------------------------------------------------------
    def set_payload(self, mass: float) -> None:
        """Add ``mass`` kg to the Z carriage (the gripper), not counterbalanced: its weight
        loads the Z drive and its inertia all three axes. 0 restores the model."""
        if not (np.isfinite(mass) and mass >= 0):
            raise ValueError(f"payload mass must be >= 0 kg; got {mass}")
        b = self._gripper_body
        base = self._gripper_mass
        self.model.body_mass[b] = base + mass
        # gravcomp = 1 balanced the carriage alone; the payload's weight stays unbalanced.
        self.model.body_gravcomp[b] = base / (base + mass)

    # -- scene, for recordings ------------------------------------------------------------
    def scene_geometry(self) -> list[dict]:
        """Every box and cylinder geom: its body, name, kind, size, local pose and colour.

        Sizes as MuJoCo gives them (half sizes; cylinder radius and half length); quaternions
        (w, x, y, z).
        """
        m = self.model
        obj = mujoco.mjtObj
        kinds = {
            int(mujoco.mjtGeom.mjGEOM_BOX): "box",
            int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
        }
        out = []
        for g in range(m.ngeom):
            kind = kinds.get(int(m.geom_type[g]))
            if kind is None:
                continue
            body = int(m.geom_bodyid[g])
            out.append(
                {
                    "body": mujoco.mj_id2name(m, obj.mjOBJ_BODY, body) or "world",
                    "name": mujoco.mj_id2name(m, obj.mjOBJ_GEOM, g) or f"geom_{g}",
                    "kind": kind,
                    "size": m.geom_size[g].copy(),
                    "pos": m.geom_pos[g].copy(),
                    "quat": m.geom_quat[g].copy(),
                    "rgba": m.geom_rgba[g].copy(),
                }
            )
        return out

    def scene_bodies(self) -> list[str]:
        """Names of the moving bodies that carry geometry, in the order of :meth:`scene_pose`."""
        return [
            mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, b) for b in self._scene_list
        ]

    @property
    def qpos(self) -> np.ndarray:
        """The generalized positions now (a live view; copy it to keep it): the whole scene's
        pose, as :meth:`scene_poses` reads it back."""
        return self.data.qpos

    def scene_poses(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions (K, n, 3) and quaternions (K, n, 4; w, x, y, z) of
        :meth:`scene_bodies`, for each of K recorded states ``qpos`` (K, nq)."""
        qpos = np.asarray(qpos, dtype=float)
        if qpos.ndim != 2 or qpos.shape[1] != self.model.nq:
            raise ValueError(f"qpos must be (K, {self.model.nq}); got shape {qpos.shape}")
        m, d, ids = self.model, self._scratch, self._scene_ids
        n = len(self._scene_list)
        pos, quat = np.empty((len(qpos), n, 3)), np.empty((len(qpos), n, 4))
        for k, q in enumerate(qpos):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            pos[k] = d.xpos[ids]
            quat[k] = d.xquat[ids]
        return pos, quat

    # -- gripper and parts --------------------------------------------------------------
    def gripper_position(self) -> np.ndarray:
        return self.data.site_xpos[self._gripper_site].copy()

    def arrival_position(self) -> np.ndarray:
        return self.model.site_pos[self._arrival_site].copy()

    def bin_position(self) -> np.ndarray:
        return self.model.site_pos[self._bin_site].copy()

    def part_position(self, i: int) -> np.ndarray:
        return self.data.xpos[self.parts[i]["body"]].copy()

    def _set_part_pose(self, i: int, pos, floating: bool) -> None:
        p = self.parts[i]
        self.data.qpos[p["qpos"] : p["qpos"] + 3] = pos
        self.data.qpos[p["qpos"] + 3 : p["qpos"] + 7] = (1.0, 0.0, 0.0, 0.0)
        self.data.qvel[p["dof"] : p["dof"] + 6] = 0.0
        self.model.body_gravcomp[p["body"]] = 1.0 if floating else 0.0

    def park(self, i: int) -> None:
        """Move part ``i`` out of the scene: floating beside the rig, touching nothing."""
        self.release(i)
        self._set_part_pose(i, self.parts[i]["parked"], floating=True)

    def place_at_arrival(self, i: int, offset: float = 0.0, speed: float = 0.0) -> None:
        """Put part ``i`` on the conveyor at the arrival spot (``offset`` m further along
        X), under gravity, moving along X at ``speed`` (m/s; 0: at rest)."""
        pos = self.arrival_position()
        if offset:
            pos[0] += offset
        self._set_part_pose(i, pos, floating=False)
        if speed:
            self.data.qvel[self.parts[i]["dof"]] = speed
        mujoco.mj_forward(self.model, self.data)

    def grasp(self, i: int) -> None:
        """Weld part ``i`` to the gripper where it is now (relative pose written first)."""
        p = self.parts[i]
        mujoco.mj_forward(self.model, self.data)
        g = self._gripper_body
        # eq_data of a weld: anchor (3), relpose position (3), relpose quaternion (4), torquescale.
        rel = self.data.xmat[g].reshape(3, 3).T @ (self.data.xpos[p["body"]] - self.data.xpos[g])
        quat = np.zeros(4)
        neg = np.zeros(4)
        mujoco.mju_negQuat(neg, self.data.xquat[g])
        mujoco.mju_mulQuat(quat, neg, self.data.xquat[p["body"]])
        self.model.eq_data[p["weld"], 0:3] = 0.0
        self.model.eq_data[p["weld"], 3:6] = rel
        self.model.eq_data[p["weld"], 6:10] = quat
        self.data.eq_active[p["weld"]] = 1

    def release(self, i: int) -> None:
        self.data.eq_active[self.parts[i]["weld"]] = 0
