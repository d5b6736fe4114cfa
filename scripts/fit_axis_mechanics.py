"""Fit the physical parameters of the gantry's MJCF axes to the rig's axis models.

Each axis is a carriage on a slide joint driven by a velocity servo (force = kf * act -
kv * v, act the drive input in volts after an optional first-order lag standing for the
drive's delay), carrying a small tree of bodies on slide joints with stiffness and damping
along the same direction. The measured position is that of one body (the sum of the joint
positions on its path). This script fits masses, stiffnesses, dampings and servo gains so
that the continuous response from drive volts to measured metres matches the reference model
(the rig's X model, the student project's Y and Z: models/README.md), and prints the figures that
models/gantry.xml uses. Usage: python scripts/fit_axis_mechanics.py [x|y|z]

The servo drives (models/gantry-servo.xml, gantry_sim.rig.servo) replace the servo's
``kf * act - kv * v`` by a PI velocity loop on the axis's drive line, F = kv (Kvc L(s) u - v)
+ ki (Kvc u / s - q), with Kvc the model's velocity constant (the loop's integral makes it the
axis's exact DC velocity gain), L the drive's lag (Y, Z), the force limited in MuJoCo. The
same bodies are fitted with the bounds of a physical axis: kv / (moving mass) <= 2 pi 300 Hz
(a velocity loop's bandwidth), no absorber heavier than its axis can carry (X 40 kg, Y 3 kg,
Z's quill 0.3 kg) or lighter than 0.5 kg (X), 0.2 kg (Y), 20 g (Z's quill), no structural
damper stiffer than the loop's kv, Z's carriage carrying the reflected inertia of its motor's
rotor (gantry_sim.rig.servo). Usage:
    python scripts/fit_axis_mechanics.py --servo [x|y|z]       the continuous fit
    python scripts/fit_axis_mechanics.py --servo --refine [x|y|z]   the MJCF axis as simulated
    python scripts/fit_axis_mechanics.py --servo --write FIGURES.json   gantry-servo.xml
"""

import re
import sys

import numpy as np
from scipy.optimize import least_squares


def zpk(z, p, k, w, delay=0.0):
    s = 1j * w
    num = np.prod([s - zi for zi in z], axis=0) if len(z) else np.ones_like(s)
    den = np.prod([s - pi for pi in p], axis=0)
    return k * num / den * np.exp(-s * delay)


def c(re, im):
    return [complex(re, im), complex(re, -im)]


# Reference models (models/README.md, "Where the numbers come from"), m per V.
X = dict(
    zeros=[-113.43, *c(-15.14, 145.17)],
    poles=[0.0, *c(-30.78, 101.49), *c(-113.95, 208.53), *c(-233.04, 748.27)],
    gain=1.3077e7,
    delay=0.0,
)
Y = dict(
    zeros=[-148.20, *c(-49.24, 526.52), *c(-42.06, 87.01)],
    poles=[0.0, *c(-78.54, 533.34), *c(-213.42, 151.47), *c(-43.31, 87.19)],
    delay=0.726e-3,
    velocity_constant=0.15,  # (m/s)/V, chosen: rig trajectories well under half the drive
)
Z = dict(
    zeros=[-473.51, -119.02],
    poles=[0.0, -989.06, *c(-266.22, 157.81)],
    delay=0.746e-3,
    velocity_constant=0.02,  # (m/s)/V, chosen likewise
)

# Topologies: body 0 is the carriage; (name, parent, fixed mass or None).
TOPOLOGY = {
    # Measured body (link) on a frame that also carries a tuned absorber: the absorber gives
    # the complex zeros, the frame spring and damper the real zero.
    "x": dict(
        bodies=[
            ("carriage", None, 20.0),
            ("frame", 0, None),
            ("bridge", 1, 15.0),
            ("absorber", 1, None),
        ],
        measured=2,
        model=X,
        lag=0.0,
    ),
    "y": dict(
        bodies=[
            ("carriage", None, 3.0),
            ("head", 0, 4.0),
            ("absorber_a", 1, None),
            ("absorber_b", 1, None),
        ],
        measured=1,
        model=Y,
        lag=Y["delay"],
    ),
    # The drive's force and velocity feedback act through a tendon q0 + beta q1 (the servo
    # reads the quill as well as the carriage): the lead of the Z model needs that.
    "z": dict(
        bodies=[("carriage", None, 1.5), ("quill", 0, None)],
        measured=1,
        model=Z,
        lag=Z["delay"],
        drive_tendon=True,
    ),
}


def reference(model, w):
    gain = model.get("gain")
    if gain is None:  # unit gain, then scaled to the chosen velocity constant
        g1 = zpk(model["zeros"], model["poles"], 1.0, np.array([1e-6]))[0] * 1j * 1e-6
        gain = model["velocity_constant"] / abs(g1)
    return zpk(model["zeros"], model["poles"], gain, w, model["delay"])


class Axis:
    def __init__(self, spec):
        self.spec = spec
        bodies = spec["bodies"]
        n = len(bodies)
        self.J = np.zeros((n, n))
        for i, (_, parent, _) in enumerate(bodies):
            self.J[i, i] = 1.0
            p = parent
            while p is not None:
                self.J[i, p] = 1.0
                p = bodies[p][1]
        self.out = self.J[spec["measured"]].copy()
        self.drive_tendon = spec.get("drive_tendon", False)
        self.free_mass = [i for i, (_, par, m) in enumerate(bodies) if m is None]

    def unpack(self, theta):
        v = np.exp(theta)
        kv, kf = v[0], v[1]
        n = len(self.spec["bodies"])
        masses = np.array([m if m is not None else 0.0 for _, _, m in self.spec["bodies"]])
        rest = list(v[2:])
        for i in self.free_mass:
            masses[i] = rest.pop(0)
        k = np.zeros(n)
        d = np.zeros(n)
        for i in range(1, n):
            k[i], d[i] = rest.pop(0), rest.pop(0)
        d[0] = kv
        out = self.out.copy()
        drive = np.zeros(n)
        drive[0] = 1.0
        if self.drive_tendon:  # the drive tendon's coefficient on joint 1 (any sign)
            drive[1] = np.log(rest.pop(0))
        return kv, kf, masses, k, d, out, drive

    def response(self, theta, w):
        kv, kf, masses, k, d, out, drive = self.unpack(theta)
        M = self.J.T @ np.diag(masses) @ self.J
        s = 1j * w
        d[0] = 0.0
        Cd = np.diag(d) + kv * np.outer(drive, drive)  # servo velocity feedback on the tendon
        A = M[None] * (s * s)[:, None, None] + Cd[None] * s[:, None, None] + np.diag(k)
        B = kf * drive
        x = np.linalg.solve(A, np.broadcast_to(B, (len(w), len(B)))[..., None])[..., 0]
        return (x @ out) / (1.0 + s * self.spec["lag"])


def fit(name, seed=0, trials=40):
    spec = TOPOLOGY[name]
    axis = Axis(spec)
    f = np.geomspace(0.3, 100, 150)
    w = 2 * np.pi * f
    G = reference(spec["model"], w)
    band = (f >= 0.5) & (f <= 40)
    weight = np.where(band, 1.0, 0.2)

    def residual(theta):
        q = axis.response(theta, w) / G
        return np.concatenate(
            [weight * 20 * np.log10(np.abs(q)), weight * np.angle(q, deg=True) / 5]
        )

    rng = np.random.default_rng(seed)
    vc = abs(G[0] * 1j * w[0])
    total = sum(m or 5.0 for _, _, m in spec["bodies"])
    best = None
    for _ in range(trials):
        kv = total * rng.uniform(500, 20000)
        theta = [kv, kv * vc]
        theta += [total * rng.uniform(0.05, 1.0) for _ in axis.free_mass]
        for _ in range(1, len(spec["bodies"])):
            om = rng.uniform(50, 1000)
            ks = total * om**2 * rng.uniform(0.1, 1.0)
            theta += [ks, ks / rng.uniform(50, 2000)]
        if axis.drive_tendon:
            theta.append(np.exp(rng.uniform(-2.0, 2.0)))
        # The servo's velocity gain is bounded to what a drive can give: kv/mass <= 3e4 1/s.
        lower = np.full(len(theta), -np.inf)
        upper = np.full(len(theta), np.inf)
        upper[0] = np.log(3e4 * total)
        upper[1] = upper[0]
        lower[2 : 2 + len(axis.free_mass)] = np.log(0.05)  # no body lighter than 50 g
        theta = np.clip(np.log(theta), lower + 1e-6, upper - 1e-6)
        with np.errstate(all="ignore"):
            try:
                sol = least_squares(
                    residual, theta, method="trf", max_nfev=3000, bounds=(lower, upper)
                )
            except (ValueError, np.linalg.LinAlgError):
                continue
        q = axis.response(sol.x, w) / G
        db = float(np.max(np.abs(20 * np.log10(np.abs(q[band])))))
        ph = float(np.max(np.abs(np.angle(q[band], deg=True))))
        if np.isfinite(db) and (best is None or max(db, ph / 5) < best[0]):
            best = (max(db, ph / 5), db, ph, sol.x)
    _, db, ph, theta = best
    kv, kf, masses, k, d, out, drive = axis.unpack(theta)
    print(f"axis {name}: fit over 0.5-40 Hz: {db:.3f} dB, {ph:.3f} deg")
    print(
        f"  servo: kv = {kv:.6g} N s/m, kf = {kf:.6g} N/V (velocity constant {kf / kv:.5g} (m/s)/V)"
        f", drive lag {spec['lag'] * 1e3:.3f} ms"
    )
    for i, (bname, parent, _) in enumerate(spec["bodies"]):
        print(
            f"  {bname}: mass {masses[i]:.6g} kg, stiffness {k[i]:.6g} N/m, "
            f"damping {d[i]:.6g} N s/m"
            + (f" (on {spec['bodies'][parent][0]})" if parent is not None else "")
        )
    print(f"  measured position: joint coefficients {np.round(out, 6).tolist()}")
    print(f"  drive tendon: joint coefficients {np.round(drive, 6).tolist()}")
    return axis, theta


def refine(name):
    """Adjust the MJCF axis's parameters so that the simulated axis matches its model."""
    import mujoco

    from gantry_sim.identification.linearize import axis_frequency_response
    from gantry_sim.rig.physics import SCENE, GantryPhysics

    ph = GantryPhysics(SCENE)  # gantry.xml's ideal-damper drives, which this mode refines
    m = ph.model
    obj = mujoco.mjtObj
    act = ph.actuator_index(name)
    measured = {"x": "x_bridge", "y": "y_head", "z": None}[name]
    joints = [
        j
        for j in range(m.njnt)
        if (mujoco.mj_id2name(m, obj.mjOBJ_JOINT, j) or "").startswith(name + "_")
        and not mujoco.mj_id2name(m, obj.mjOBJ_JOINT, j).endswith("_carriage")
    ]
    # (label, getter, setter) of each parameter, all scaled by exp(theta).
    params = [
        (
            "kv (biasprm[2], negated)",
            lambda: -m.actuator_biasprm[act, 2],
            lambda v: m.actuator_biasprm.__setitem__((act, 2), -v),
        ),
        (
            "kf (gainprm[0])",
            lambda: m.actuator_gainprm[act, 0],
            lambda v: m.actuator_gainprm.__setitem__((act, 0), v),
        ),
    ]
    if m.actuator_dyntype[act] != 0:
        params.append(
            (
                "lag (dynprm[0])",
                lambda: m.actuator_dynprm[act, 0],
                lambda v: m.actuator_dynprm.__setitem__((act, 0), v),
            )
        )
    for j in joints:
        jn = mujoco.mj_id2name(m, obj.mjOBJ_JOINT, j)
        body, dof = m.jnt_bodyid[j], m.jnt_dofadr[j]
        if jn != measured:
            params.append(
                (
                    f"{jn} mass",
                    lambda b=body: m.body_mass[b],
                    lambda v, b=body: m.body_mass.__setitem__(b, v),
                )
            )
        params.append(
            (
                f"{jn} stiffness",
                lambda j=j: m.jnt_stiffness[j],
                lambda v, j=j: m.jnt_stiffness.__setitem__(j, v),
            )
        )
        params.append(
            (
                f"{jn} damping",
                lambda d=dof: m.dof_damping[d],
                lambda v, d=dof: m.dof_damping.__setitem__(d, v),
            )
        )
    x0 = np.array([g() for _, g, _ in params])
    f = np.geomspace(0.5, 100.0, 70)
    from gantry_sim.rig.axis_models import AXIS_MODELS

    G = AXIS_MODELS[name].response(f)
    weight = np.where(f <= 40, 1.0, 0.4)

    def residual(theta):
        for (_, _, setter), v in zip(params, x0 * np.exp(theta), strict=True):
            setter(v)
        q = axis_frequency_response(name, f, ph) / G
        return np.concatenate(
            (weight * 20 * np.log10(np.abs(q)), weight * np.angle(q, deg=True) / 5)
        )

    sol = least_squares(residual, np.zeros(len(params)), method="trf", max_nfev=400, diff_step=1e-3)
    residual(sol.x)
    q = axis_frequency_response(name, f, ph) / G
    band = f <= 40
    print(
        f"axis {name} as simulated at {ph.timestep * 1e3:g} ms, 0.5-40 Hz: "
        f"{np.max(np.abs(20 * np.log10(np.abs(q[band])))):.3f} dB, "
        f"{np.max(np.abs(np.angle(q[band], deg=True))):.3f} deg"
    )
    for (label, getter, _), _v in zip(params, x0, strict=True):
        print(f"  {label}: {getter():.6g}")


# --- The servo drives (models/gantry-servo.xml) ------------------------------------------------

# Z's carriage: its motor's rotor inertia reflected through the ball screw, J (2 pi / lead)^2
# (gantry_sim.rig.servo: Yaskawa SGM7J-01A, 0.0395e-4 kg m^2, 5 mm lead): 6.24 kg.
SERVO_ARMATURE = {"x": 0.0, "y": 0.0, "z": 0.0395e-4 * (2 * np.pi / 0.005) ** 2}
SERVO_BANDWIDTH_HZ = 300.0  # kv / moving mass <= 2 pi this
# What the default physics step (SERVO_TIMESTEP) resolves. The velocity loop's time constant
# over the carriage alone (plus Z's rotor), m_c / kv, is at least SERVO_LOOP_TAU_S: two
# physics steps, so that the force the loop makes at each 10 ms command step is resolved.
# Its integral corner leaves the carriage-only loop at least critically damped, ki <= kv^2 /
# (4 m_c). Each flexible body's mode, sqrt(k / m), is at most SERVO_MODE_MAX_HZ, and its
# damping ratio d / (2 sqrt(k m)) at least SERVO_MODE_MIN_ZETA: no mode the step cannot resolve,
# none left undamped.
SERVO_TIMESTEP = 0.0005  # s: the servo scene's physics step (gantry-servo.xml's <option>)
SERVO_LOOP_TAU_S = 2 * SERVO_TIMESTEP
SERVO_MODE_MAX_HZ = 200.0
SERVO_MODE_MIN_ZETA = 0.02
SERVO_MASS_BOUNDS = {"x": (0.5, 40.0), "y": (0.2, 3.0), "z": (0.02, 0.3)}  # kg, free bodies
SERVO_STIFFNESS_MIN = {"x": 1.0, "y": 1.0, "z": 20.0}  # N/m: Z's quill held by a spring


class ServoAxis(Axis):
    """The axis with a PI velocity loop on its drive line:
    F = kv (Kvc L(s) u - v_d) + ki (Kvc u / s - x_d)."""

    def __init__(self, spec, kvc, armature):
        super().__init__(spec)
        self.kvc, self.armature = kvc, armature

    def unpack(self, theta):
        v = np.exp(theta)
        kv, ki = v[0], v[1]
        n = len(self.spec["bodies"])
        masses = np.array([m if m is not None else 0.0 for _, _, m in self.spec["bodies"]])
        rest = list(v[2:])
        for i in self.free_mass:
            masses[i] = rest.pop(0)
        k = np.zeros(n)
        d = np.zeros(n)
        for i in range(1, n):
            k[i], d[i] = rest.pop(0), rest.pop(0)
        drive = np.zeros(n)
        drive[0] = 1.0
        if self.drive_tendon:
            drive[1] = np.log(rest.pop(0))
        return kv, ki, masses, k, d, self.out.copy(), drive

    def response(self, theta, w):
        kv, ki, masses, k, d, out, drive = self.unpack(theta)
        M = self.J.T @ np.diag(masses) @ self.J
        M[0, 0] += self.armature
        s = 1j * w
        bb = np.outer(drive, drive)
        A = (
            M[None] * (s * s)[:, None, None]
            + (np.diag(d) + kv * bb)[None] * s[:, None, None]
            + (np.diag(k) + ki * bb)[None]
        )
        lag = 1.0 / (1.0 + s * self.spec["lag"])
        u = self.kvc * (kv * lag + ki / s)
        x = np.linalg.solve(A, (u[:, None] * drive[None])[..., None])[..., 0]
        return x @ out


def fit_servo(name, seed=0, trials=30):
    spec = TOPOLOGY[name]
    f = np.geomspace(0.3, 100, 150)
    w = 2 * np.pi * f
    G = reference(spec["model"], w)
    kvc = abs(G[0] * 1j * w[0])
    axis = ServoAxis(spec, kvc, SERVO_ARMATURE[name])
    band = (f >= 0.5) & (f <= 40)
    weight = np.where(band, 1.0, 0.2)
    total = sum(m or 5.0 for _, _, m in spec["bodies"]) + SERVO_ARMATURE[name]
    nfree = len(axis.free_mass)

    def residual(theta):
        q = axis.response(theta, w) / G
        d = axis.unpack(theta)[4]
        # no structural damper stiffer than the loop's kv (a penalty)
        over = np.maximum(0, np.log(np.maximum(d[1:], 1e-12)) - theta[0]) * 10
        kv, ki, masses, k = axis.unpack(theta)[:4]
        mc = masses[0] + axis.armature
        bounds = [max(0.0, np.log(ki) - np.log(kv * kv / (4 * mc))) * 10]  # PI: zeta >= 1
        for j in range(1, len(masses)):
            mode = 0.5 * np.log(k[j] / masses[j])
            bounds.append(max(0.0, mode - np.log(2 * np.pi * SERVO_MODE_MAX_HZ)) * 10)
            zeta = np.log(d[j]) - np.log(2 * np.sqrt(k[j] * masses[j]))
            bounds.append(max(0.0, np.log(SERVO_MODE_MIN_ZETA) - zeta) * 10)
        over = np.concatenate([over, bounds])
        return np.concatenate(
            [weight * 20 * np.log10(np.abs(q)), weight * np.angle(q, deg=True) / 5, over]
        )

    rng = np.random.default_rng(seed)
    best = None
    lo_m, hi_m = SERVO_MASS_BOUNDS[name]
    for _ in range(trials):
        om = rng.uniform(30, 300)
        kv = total * om * rng.uniform(0.5, 2)
        theta = [kv, kv * om * rng.uniform(0.2, 2)]
        theta += [rng.uniform(lo_m, hi_m) for _ in axis.free_mass]
        for _ in range(1, len(spec["bodies"])):
            o = rng.uniform(50, 1000)
            ks = total * o**2 * rng.uniform(0.05, 1.0)
            theta += [ks, ks / rng.uniform(50, 2000)]
        if axis.drive_tendon:
            theta.append(np.exp(rng.uniform(-2, 2)))
        lower = np.full(len(theta), -np.inf)
        upper = np.full(len(theta), np.inf)
        carriage = spec["bodies"][0][2] + SERVO_ARMATURE[name]
        upper[0] = min(
            np.log(2 * np.pi * SERVO_BANDWIDTH_HZ * total), np.log(carriage / SERVO_LOOP_TAU_S)
        )
        lower[2 : 2 + nfree] = np.log(lo_m)
        upper[2 : 2 + nfree] = np.log(hi_m)
        for j in range(1, len(spec["bodies"])):
            upper[2 + nfree + 2 * (j - 1)] = np.log(1e9)
            lower[2 + nfree + 2 * (j - 1)] = np.log(SERVO_STIFFNESS_MIN[name])
        theta = np.clip(np.log(theta), lower + 1e-6, upper - 1e-6)
        with np.errstate(all="ignore"):
            try:
                sol = least_squares(
                    residual, theta, method="trf", max_nfev=3000, bounds=(lower, upper)
                )
            except (ValueError, np.linalg.LinAlgError):
                continue
        q = axis.response(sol.x, w) / G
        db = float(np.max(np.abs(20 * np.log10(np.abs(q[band])))))
        ph = float(np.max(np.abs(np.angle(q[band], deg=True))))
        if np.isfinite(db) and (best is None or max(db, ph / 5) < best[0]):
            best = (max(db, ph / 5), db, ph, sol.x)
    _, db, ph, theta = best
    # The penalty keeps each structural damper within the loop's kv only softly: at most kv.
    theta = theta.copy()
    for j in range(1, len(spec["bodies"])):
        i = 2 + nfree + 2 * (j - 1) + 1
        theta[i] = min(theta[i], theta[0])
    q = axis.response(theta, w) / G
    db = float(np.max(np.abs(20 * np.log10(np.abs(q[band])))))
    ph = float(np.max(np.abs(np.angle(q[band], deg=True))))
    kv, ki, masses, k, d, _out, drive = axis.unpack(theta)
    moving = masses.sum() + axis.armature
    print(f"axis {name} (servo): fit over 0.5-40 Hz: {db:.3f} dB, {ph:.3f} deg")
    print(
        f"  velocity constant {kvc:.5g} (m/s)/V; kv = {kv:.6g} N s/m (kv / moving mass "
        f"{kv / moving:.4g} 1/s), ki = {ki:.6g} N/m (PI corner ki / kv {ki / kv:.4g} 1/s), "
        f"drive lag {spec['lag'] * 1e3:.3f} ms, armature {axis.armature:.4g} kg"
    )
    for i, (bname, parent, _) in enumerate(spec["bodies"]):
        print(
            f"  {bname}: mass {masses[i]:.6g} kg, stiffness {k[i]:.6g} N/m, "
            f"damping {d[i]:.6g} N s/m"
            + (f" (on {spec['bodies'][parent][0]})" if parent is not None else "")
        )
    print(f"  drive tendon: joint coefficients {np.round(drive, 6).tolist()}")
    return axis, theta


def refine_servo(name):
    """Adjust gantry-servo.xml's axis so that the simulated axis matches its model (1 ms)."""
    import mujoco

    from gantry_sim.identification.linearize import axis_frequency_response
    from gantry_sim.rig.axis_models import AXIS_MODELS
    from gantry_sim.rig.physics import SERVO_SCENE, GantryPhysics

    ph = GantryPhysics(SERVO_SCENE)
    m = ph.model
    obj = mujoco.mjtObj
    p, i = ph.actuator_indices(name)
    kvc = m.actuator_gainprm[p, 0] / -m.actuator_biasprm[p, 2]
    measured = {"x": "x_bridge", "y": "y_head", "z": None}[name]

    def set_kv(v):
        m.actuator_biasprm[p, 2] = -v
        m.actuator_gainprm[p, 0] = v * kvc

    def set_ki(v):
        m.actuator_biasprm[i, 1] = -v
        m.actuator_gainprm[i, 0] = v * kvc

    params = [
        ("kv", lambda: -m.actuator_biasprm[p, 2], set_kv),
        ("ki", lambda: -m.actuator_biasprm[i, 1], set_ki),
    ]
    for j in range(m.njnt):
        jn = mujoco.mj_id2name(m, obj.mjOBJ_JOINT, j) or ""
        if not jn.startswith(name + "_") or jn.endswith("_carriage"):
            continue
        body, dof = m.jnt_bodyid[j], m.jnt_dofadr[j]
        if jn != measured:
            params.append(
                (
                    f"{jn} mass",
                    lambda b=body: m.body_mass[b],
                    lambda v, b=body: m.body_mass.__setitem__(b, v),
                )
            )
        params.append(
            (
                f"{jn} stiffness",
                lambda j=j: m.jnt_stiffness[j],
                lambda v, j=j: m.jnt_stiffness.__setitem__(j, v),
            )
        )
        params.append(
            (
                f"{jn} damping",
                lambda d=dof: m.dof_damping[d],
                lambda v, d=dof: m.dof_damping.__setitem__(d, v),
            )
        )
    x0 = np.array([g() for _, g, _ in params])
    f = np.geomspace(0.5, 100.0, 70)
    G = AXIS_MODELS[name].response(f)
    weight = np.where(f <= 40, 1.0, 0.4)

    def residual(theta):
        for (_, _, setter), v in zip(params, x0 * np.exp(theta), strict=True):
            setter(v)
        q = axis_frequency_response(name, f, ph) / G
        return np.concatenate(
            (weight * 20 * np.log10(np.abs(q)), weight * np.angle(q, deg=True) / 5)
        )

    # Each parameter within a factor 1.5 of the continuous fit (its bounds kept).
    bound = np.full(len(params), np.log(1.5))
    sol = least_squares(
        residual,
        np.zeros(len(params)),
        method="trf",
        max_nfev=200,
        diff_step=1e-3,
        bounds=(-bound, bound),
    )
    residual(sol.x)
    q = axis_frequency_response(name, f, ph) / G
    band = f <= 40
    print(
        f"axis {name} (servo) as simulated at {ph.timestep * 1e3:g} ms, 0.5-40 Hz: "
        f"{np.max(np.abs(20 * np.log10(np.abs(q[band])))):.3f} dB, "
        f"{np.max(np.abs(np.angle(q[band], deg=True))):.3f} deg"
    )
    for label, getter, _ in params:
        print(f"  {label}: {getter():.6g}")


# gantry-servo.xml: gantry.xml with the servo's figures written in.


_SERVO_HEADER = """\
<!--
  The gantry of gantry.xml with servo drives (the default, [rig] drive = "servo"): each axis a
  servo amplifier in velocity mode, a PI velocity loop whose force is clamped to the motor's
  peak rating (gantry_sim.rig.servo). Written by scripts/fit_axis_mechanics.py (its servo
  write mode, see its docstring) from gantry.xml and models/servo-figures.json: edit those,
  not this file. Masses, stiffnesses, dampings and loop gains are fitted to the rig's axis
  models; models/README.md ("The servo drives") lists each with its source.
-->
"""
_ACTUATORS_NOTE = """\
    <!-- Servo amplifiers in velocity mode (gantry_sim.rig.servo): the command u (V) sets
         the velocity demand Kvc u; a PI velocity loop, the proportional part <axis>_drive,
         kv (Kvc u - v), after a first-order lag on Y and Z standing for the drive's delay,
         and the integral part <axis>_drive_i, ki (Kvc integral(u) - q), both on the axis's
         drive tendon, whose actuatorfrcrange clamps their sum to the peak force rating. -->
"""
_DRIVE_LINE = """\
    <fixed name="{a}_drive_line" actuatorfrclimited="true" actuatorfrcrange="-{peak:g} {peak:g}">
      <joint joint="{a}_carriage" coef="1"/>{quill}
    </fixed>
"""
_QUILL = """
      <joint joint="z_quill" coef="{coef:.6g}"/>"""
_PAIR = """\
    <general name="{a}_drive" tendon="{a}_drive_line" ctrlrange="-10 10"{dyn}
      gainprm="{gp:.6g}" biastype="affine" biasprm="0 0 -{kv:.6g}"/>
    <general name="{a}_drive_i" tendon="{a}_drive_line" ctrlrange="-10 10"
      dyntype="integrator" gainprm="{gi:.6g}" biastype="affine" biasprm="0 -{ki:.6g} 0"/>
"""


def servo_mjcf(gantry_xml: str, fig: dict, drives: dict) -> str:
    """gantry.xml's text with each axis's servo figures ``fig`` and peak forces ``drives``."""
    s = re.sub(r"\A<!--.*?-->\n", lambda m: _SERVO_HEADER, gantry_xml, count=1, flags=re.S)

    def body_mass(name, mass):
        nonlocal s
        pat = re.compile(rf'(<body name="{name}"[^>]*>\s*<inertial [^>]*mass=")([^"]+)(")')
        assert pat.search(s), name
        s = pat.sub(lambda m: m.group(1) + f"{mass:.6g}" + m.group(3), s, count=1)

    def joint(name, **attrs):
        nonlocal s
        m = re.search(rf'<joint name="{name}"[^>]*/>', s)
        assert m, name
        j = m.group(0)
        for k, v in attrs.items():
            if re.search(rf' {k}="[^"]*"', j):
                j = re.sub(rf' {k}="[^"]*"', f' {k}="{v}"', j)
            else:
                j = j[:-2] + f' {k}="{v}"/>'
        s = s[: m.start()] + j + s[m.end() :]

    for a, f in fig.items():
        for body, (mass, k, d) in f["bodies"].items():
            if mass is not None:
                body_mass(body, mass)
            joint(body, stiffness=f"{k:.6g}", damping=f"{d:.6g}")
        if f.get("armature"):
            joint(f"{a}_carriage", armature=f"{f['armature']:.6g}")
        if f.get("frictionloss") is not None:
            joint(f"{a}_carriage", frictionloss=f"{f['frictionloss']:.6g}")
    lines = "".join(
        _DRIVE_LINE.format(
            a=a,
            peak=drives[a],
            quill=_QUILL.format(coef=f["quill_coef"]) if f.get("quill_coef") else "",
        )
        for a, f in fig.items()
    )
    note = "    <!-- The drives' lines: Z's acts on the carriage and, weakly, the quill. -->\n"
    s = re.sub(r"    <!-- The Z drive.*?</fixed>\n", lambda m: note + lines, s, count=1, flags=re.S)
    pairs = "".join(
        _PAIR.format(
            a=a,
            dyn=(
                f' dyntype="filterexact" actearly="true" dynprm="{f["lag"]:.6g}"'
                if f["lag"]
                else ""
            ),
            gp=f["kv"] * f["kvc"],
            kv=f["kv"],
            gi=f["ki"] * f["kvc"],
            ki=f["ki"],
        )
        for a, f in fig.items()
    )
    block = "  <actuator>\n" + _ACTUATORS_NOTE + pairs + "  </actuator>\n"
    s = re.sub(r"  <actuator>.*?</actuator>\n", lambda m: block, s, count=1, flags=re.S)
    # The servo scene's own physics step and its note (gantry.xml keeps its 1 ms).
    s = re.sub(r"  <!-- 1 ms, implicitfast:.*?-->\n", lambda m: _STEP_NOTE, s, count=1, flags=re.S)
    assert 'timestep="0.001"' in s
    return s.replace('timestep="0.001"', f'timestep="{SERVO_TIMESTEP:g}"', 1)


_STEP_NOTE = """\
  <!-- 0.5 ms, implicitfast: the step resolves the velocity loops (each loop's time constant
       over its carriage is at least two steps) and the figures converge: a run at a 4 times
       finer step gives the same errors and motor forces within a few per cent (gantry-sim
       study convergence). No auto-reset: a diverging run must stop with an error, never
       restart silently. Sleep: bodies at rest (the parked parts) are skipped until moved,
       which changes no result (tested). -->
"""


def write_servo(figures_path):
    """Write models/gantry-servo.xml from models/gantry.xml and the figures (JSON: per axis
    kv, ki, kvc, lag, masses of the free bodies, springs (stiffness, damping) by joint, and
    Z's armature, frictionloss and quill_coef). The bridge and the head keep the 15 kg and
    4 kg they carry in all (models/README.md)."""
    import json
    from pathlib import Path

    from gantry_sim.rig.servo import DRIVES

    fig = json.loads(Path(figures_path).read_text())
    models = Path(__file__).resolve().parents[1] / "models"
    z_total = 1.5 + fig["z"]["masses"]["z_quill"]
    y_total = 3.0 + 4.0 + sum(fig["y"]["masses"].values())  # carriage, head with Z, absorbers
    out = {}
    for a in "xyz":
        f = fig[a]
        bodies = {}
        for b, (k, d) in f["springs"].items():
            mass = f["masses"].get(b)
            if b == "x_bridge":
                mass = 15.0 - y_total
            if b == "y_head":
                mass = 4.0 - z_total
            bodies[b] = (mass, k, d)
        out[a] = dict(
            kv=f["kv"],
            ki=f["ki"],
            kvc=f["kvc"],
            lag=f["lag"],
            bodies=bodies,
            armature=f.get("armature"),
            frictionloss=f.get("frictionloss"),
            quill_coef=f.get("quill_coef"),
        )
    text = servo_mjcf(
        (models / "gantry.xml").read_text(), out, {a: DRIVES[a].peak_force_n for a in "xyz"}
    )
    (models / "gantry-servo.xml").write_text(text)
    print(f"wrote {models / 'gantry-servo.xml'}")


if __name__ == "__main__":
    args = sys.argv[1:]
    if args and args[0] == "--servo":
        args = args[1:]
        if args and args[0] == "--write":
            write_servo(args[1])
        elif args and args[0] == "--refine":
            for name in args[1:] or ["x", "y", "z"]:
                refine_servo(name)
        else:
            for name in args or ["x", "y", "z"]:
                fit_servo(name)
    elif args and args[0] == "--refine":
        for name in args[1:] or ["x", "y", "z"]:
            refine(name)
    else:
        for name in args or ["x", "y", "z"]:
            fit(name)
