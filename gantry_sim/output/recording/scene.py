"""The rig in 3D (MuJoCo world frame, z up, m): every body's static geometry, the frame's
legs and rails (which the MJCF leaves out: they touch nothing), the conveyor's supports, an
X/Y/Z triad at the world origin, the carriages labelled; the absorbers (tuned masses inside
the carriages) are not drawn; the parts only while one is in use (logged at its arrival,
cleared when it is parked). Poses every :data:`SCENE_EVERY`-th control period."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import rerun as rr

from ...rig.mjcf import GANTRY
from .common import FRAME, SCENE, SCENE_EVERY

LABELS = {"x_carriage": "X carriage", "y_carriage": "Y carriage", "z_carriage": "Z carriage"}
# Where a carriage's label sits, from its first box's centre (m, in the body's frame), where
# not at that centre: the Y carriage rides on the middle of the X carriage's bridge, so both
# labels there would overlap and the viewer would hide one. X's goes to the bridge's end
# nearer the default camera, Y's above its carriage.
LABEL_OFFSETS = {"x_carriage": (0.0, -0.22, 0.03), "y_carriage": (0.0, 0.0, 0.06)}
TRIAD_M = 0.12  # the triad's arrows' length


def is_hidden(body: str) -> bool:
    """The absorbers: tuned masses that sit inside their carriage (drawn, they hide it)."""
    return "absorber" in body


def is_part(body: str) -> bool:
    return body.startswith("part_") and body[5:].isdigit()


def xyzw(quat_wxyz) -> np.ndarray:
    return np.asarray(quat_wxyz)[..., [1, 2, 3, 0]]


def _colors(geoms) -> list:
    return [(np.asarray(g["rgba"]) * 255).astype(np.uint8) for g in geoms]


def shapes(geoms: list[dict], label: str | None = None) -> list[tuple[str, object]]:
    """A body's boxes and cylinders as rerun archetypes, by sub-entity name; ``label`` names
    the body's first box."""
    out = []
    boxes = [g for g in geoms if g["kind"] == "box"]
    cylinders = [g for g in geoms if g["kind"] == "cylinder"]
    if boxes:
        labels = {} if label is None else {"labels": [label] + [""] * (len(boxes) - 1)}
        out.append(
            (
                "boxes",
                rr.Boxes3D(
                    half_sizes=[g["size"] for g in boxes],
                    centers=[g["pos"] for g in boxes],
                    quaternions=[xyzw(g["quat"]) for g in boxes],
                    colors=_colors(boxes),
                    fill_mode="solid",
                    **labels,
                ),
            )
        )
    if cylinders:
        out.append(
            (
                "cylinders",
                rr.Cylinders3D(
                    lengths=[2 * g["size"][1] for g in cylinders],
                    radii=[g["size"][0] for g in cylinders],
                    centers=[g["pos"] for g in cylinders],
                    quaternions=[xyzw(g["quat"]) for g in cylinders],
                    colors=_colors(cylinders),
                    fill_mode="solid",
                ),
            )
        )
    return out


def _x_travel() -> tuple[float, float] | None:
    """The X carriage's travel (m) from the MJCF (its joint's range), or None."""
    try:
        for joint in ET.parse(GANTRY).iter("joint"):
            if joint.get("name") == "x_carriage" and joint.get("range"):
                lo, hi = (float(v) for v in joint.get("range").split())
                return lo, hi
    except (OSError, ET.ParseError, ValueError):
        return None
    return None


def frame_boxes(carriage: dict, position, travel: tuple[float, float] | None) -> rr.Boxes3D:
    """The gantry's frame, which the MJCF leaves out (it touches nothing): two rails along X
    under the ends of the X carriage (a bridge across Y) over its travel, and four legs from
    the floor to the rails. ``carriage`` is the X carriage's box geometry, ``position`` its
    body's world position at home (axis at 0)."""
    hx, hy, hz = (float(v) for v in carriage["size"])
    cx, cy, cz = (float(v) for v in np.asarray(position) + np.asarray(carriage["pos"]))
    lo, hi = travel if travel is not None else (-0.3, 0.3)
    rail = (0.5 * (hi - lo) + hx + 0.03, 0.012, 0.01)
    rail_half_height = rail[-1]
    rail_x = cx + 0.5 * (lo + hi)
    rail_z = cz - hz - rail_half_height
    leg_h = 0.5 * (rail_z - rail_half_height)
    centers, halves = [], []
    for y in (cy - hy, cy + hy):
        centers.append((rail_x, y, rail_z))
        halves.append(rail)
        for x in (rail_x - rail[0] + 0.015, rail_x + rail[0] - 0.015):
            centers.append((x, y, leg_h))
            halves.append((0.015, 0.015, leg_h))
    return rr.Boxes3D(
        centers=centers, half_sizes=halves, colors=[(115, 120, 128, 255)], fill_mode="solid"
    )


def conveyor_supports(geometry: list[dict]) -> rr.Boxes3D | None:
    """Four legs from the floor to the conveyor's side frames, near their ends."""
    sides = [g for g in geometry if g["body"] == "world" and "conveyor_frame" in str(g.get("name"))]
    if not sides:
        return None
    centers, halves = [], []
    for g in sides:
        (px, py, pz), (sx, _, sz) = np.asarray(g["pos"], float), np.asarray(g["size"], float)
        h = 0.5 * (pz - sz)
        for x in (px - 0.9 * sx, px + 0.9 * sx):
            centers.append((x, py, h))
            halves.append((0.01, 0.01, h))
    return rr.Boxes3D(
        centers=centers, half_sizes=halves, colors=[(95, 100, 108, 255)], fill_mode="solid"
    )


def triad() -> rr.Arrows3D:
    """The world frame's X, Y and Z at its origin, labelled."""
    return rr.Arrows3D(
        origins=np.zeros((3, 3)),
        vectors=np.eye(3) * TRIAD_M,
        colors=[(220, 40, 40, 255), (40, 180, 40, 255), (40, 90, 230, 255)],
        labels=["X", "Y", "Z"],
        radii=0.003,
    )


class SceneLog:
    """The 3D scene of one recording: its static geometry at construction, then the poses
    and the parts shown and hidden chunk by chunk."""

    def __init__(self, rec, bodies: list[str], geometry: list[dict]) -> None:
        self._rec = rec
        self.bodies = bodies
        self._geometry = geometry
        self._part_shapes: dict[int, list[dict]] = {}  # a part's boxes, by body index
        self._parked: dict[int, np.ndarray] = {}  # body index -> a part's parked position
        self._frame_logged = False
        rec.log(SCENE, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(f"{SCENE}/world_frame", triad(), static=True)
        supports = conveyor_supports(geometry)
        if supports is not None:
            rec.log(f"{SCENE}/conveyor_supports", supports, static=True)
        by_body: dict[str, list[dict]] = {}
        for g in geometry:
            by_body.setdefault(g["body"], []).append(g)
        for body, geoms in by_body.items():
            if is_part(body):  # shown only while in use (logged at arrival)
                self._part_shapes[int(body[5:])] = [g for g in geoms if g["kind"] == "box"]
                continue
            if is_hidden(body):
                continue
            offset = LABEL_OFFSETS.get(body)
            box_label = None if offset is not None else LABELS.get(body)
            for sub, shape in shapes(geoms, box_label):
                rec.log(f"{SCENE}/{body}/{sub}", shape, static=True)
            boxes = [g for g in geoms if g["kind"] == "box"]
            if offset is not None and boxes and body in LABELS:
                rec.log(
                    f"{SCENE}/{body}/label",
                    rr.Points3D(
                        [np.asarray(boxes[0]["pos"], float) + offset],
                        labels=[LABELS[body]],
                        radii=0.004,
                        colors=[_colors(boxes[:1])[0]],
                        show_labels=True,
                    ),
                    static=True,
                )

    def poses(self, k0: int, t: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> None:
        """The bodies' poses every :data:`SCENE_EVERY`-th sample (of the whole run, ``k0`` the
        chunk's first); a parked part's not at all (it is not shown)."""
        self._log_frame(pos)
        k = k0 + np.arange(t.size)
        kept = np.flatnonzero(k % SCENE_EVERY == 0)
        if not kept.size:
            return
        t, pos, quat = t[kept], pos[kept], quat[kept]
        time = rr.TimeColumn("time", duration=t)
        for i, body in enumerate(self.bodies):
            if is_hidden(body):
                continue
            if is_part(body):
                parked = self._parked.setdefault(i, pos[0, i].copy())
                rows = np.flatnonzero(np.any(pos[:, i] != parked, axis=1))
                if not rows.size:
                    continue
                index = rr.TimeColumn("time", duration=t[rows])
            else:
                rows, index = slice(None), time
            self._rec.send_columns(
                f"{SCENE}/{body}",
                indexes=[index],
                columns=rr.Transform3D.columns(
                    translation=pos[rows, i], quaternion=xyzw(quat[rows, i])
                ),
            )

    def _log_frame(self, pos) -> None:
        if self._frame_logged:
            return
        self._frame_logged = True
        if "x_carriage" not in self.bodies:
            return
        i = self.bodies.index("x_carriage")
        boxes = [g for g in self._geometry if g["body"] == "x_carriage" and g["kind"] == "box"]
        if boxes:
            self._rec.log(
                f"{FRAME}/boxes", frame_boxes(boxes[0], pos[0, i], _x_travel()), static=True
            )

    def show_parts(self, changes: list[tuple[int, float, bool]]) -> None:
        """Each part's boxes (by body slot) from its arrival (logged at that time), cleared
        when it is parked (placed, missed): one call per part and kind of change."""
        for part in sorted({p for p, _, _ in changes}):
            geoms = self._part_shapes.get(part)
            if not geoms:
                continue
            path = f"{SCENE}/part_{part}/boxes"
            shows = [t for p, t, shown in changes if p == part and shown]
            hides = [t for p, t, shown in changes if p == part and not shown]
            k, m = len(geoms), len(shows)
            if m:
                columns = rr.Boxes3D.columns(
                    half_sizes=np.tile([g["size"] for g in geoms], (m, 1)),
                    centers=np.tile([g["pos"] for g in geoms], (m, 1)),
                    quaternions=np.tile([xyzw(g["quat"]) for g in geoms], (m, 1)),
                    colors=np.tile(_colors(geoms), (m, 1)),
                ).partition([k] * m)
                self._rec.send_columns(
                    path,
                    indexes=[rr.TimeColumn("time", duration=shows)],
                    columns=[*columns, *rr.Boxes3D.columns(fill_mode=["solid"] * m)],
                )
            if hides:
                self._rec.send_columns(
                    path,
                    indexes=[rr.TimeColumn("time", duration=hides)],
                    columns=rr.Clear.columns(is_recursive=[False] * len(hides)),
                )
