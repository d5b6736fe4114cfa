"""Fit the physical parameters of the gantry's MJCF axes to the rig's axis models.

Each axis is a carriage on a slide joint driven by a velocity servo (force = kf * act -
kv * v, act the drive input in volts after an optional first-order lag standing for the
drive's delay), carrying a small tree of bodies on slide joints with stiffness and damping
along the same direction. The measured position is that of one body (the sum of the joint
positions on its path). This script fits masses, stiffnesses, dampings and servo gains so
that the continuous response from drive volts to measured metres matches the reference model
(reference README sec. 2 for X, sec. 3 for Y and Z), and prints the figures that
models/gantry.xml uses. Usage: python scripts/fit_axis_mechanics.py [x|y|z]
"""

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


# Reference models (reference README secs. 2, 3), m per V.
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
    from gantry_sim.rig.physics import GantryPhysics

    ph = GantryPhysics()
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


if __name__ == "__main__":
    args = sys.argv[1:]
    if args and args[0] == "--refine":
        for name in args[1:] or ["x", "y", "z"]:
            refine(name)
    else:
        for name in args or ["x", "y", "z"]:
            fit(name)
