"""The loop as implemented, and its signs: the closed loop's poles and its state space with
the exogenous signals, the open loop as python-control sees it, and the plant's and the
controller's frequency responses.

:data:`SIGN_CONVENTIONS` states the signs that every function of :mod:`controllers.analysis`
follows.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..base import LinearController
from ..large_loop import LargeController, is_large
from ..plant import DiscretePlant
from ..plugin_rc import PlugInRepetitiveController
from ..threads import single_threaded

__all__ = [
    "SIGN_CONVENTIONS",
    "ClosedLoop",
    "LoopAnalysis",
    "analyse_loop",
    "closed_loop",
    "closed_loop_matrix",
    "controller_response",
    "loop_to_control",
    "plant_response",
]

# The loop's signs, stated once: each symbol's definition as plain text, which a report of the
# analysis carries as it stands.
SIGN_CONVENTIONS = {
    "error": "e = y - r (the plant's output minus the reference), the controller's input; "
    "sensor noise or an output disturbance n adds to what it measures, e = y + n - r",
    "controller": "u = C(z) e; in the negative-feedback form u = K(z) (r - y), K = -C",
    "plant": "y = G(z) (u + d_i), d_i an input disturbance",
    "loop": "L = -C G: negative-feedback form, -1 is the critical point and 1 + L the return "
    "difference; the closed loop from r to y is L / (1 + L) (control.feedback(L, 1))",
    "S": "1 / (1 + L), the sensitivity: n to e (and -r to e)",
    "T": "1 - S = L / (1 + L), the complementary sensitivity: n to the true output y, with a "
    "minus sign (y = -T n)",
    "PS": "G S, the process sensitivity: d_i to e",
    "CS": "C S = -K S, the control sensitivity: n to the command u",
}

Analysable = LinearController | PlugInRepetitiveController
PlantModel = DiscretePlant | tuple


@dataclass(frozen=True)
class LoopAnalysis:
    """Poles of the implemented closed loop.

    Attributes
    ----------
    poles : ndarray of complex, shape (n_plant + n_controller,)
        Eigenvalues of the closed-loop state matrix, sorted by decreasing magnitude.
    spectral_radius : float
        max |pole|; the loop is asymptotically stable when it is below 1.
    """

    poles: np.ndarray
    spectral_radius: float

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0


def closed_loop_matrix(plant: DiscretePlant, controller: Analysable) -> np.ndarray:
    """State matrix of [plant state; controller state] with the plant in the canonical form
    of eqs. (18)-(19) (input u, output e: the reference and disturbances are exogenous)."""
    A_p, B_p, C_p = plant.canonical_matrices()
    A_c, B_c, C_c, D_c = controller.state_space()
    return np.block([[A_p + B_p @ D_c @ C_p, B_p @ C_c], [B_c @ C_p, A_c]])


@single_threaded(scipy=False)
def analyse_loop(plant: DiscretePlant, controller: Analysable) -> LoopAnalysis:
    """Poles and spectral radius of ``controller`` closed around ``plant``."""
    poles = np.linalg.eigvals(closed_loop_matrix(plant, controller))
    poles = poles[np.argsort(-np.abs(poles), kind="stable")]
    return LoopAnalysis(poles=poles, spectral_radius=float(np.max(np.abs(poles))))


@single_threaded(scipy=False)
def loop_to_control(plant: DiscretePlant, controller: Analysable):
    """The open loop L(z) = -C(z) G(z) as a discrete python-control ``StateSpace``.

    Input ``r_minus_y`` (the error of the usual convention, r - y), output ``y``; the states
    are the controller's (:meth:`~controllers.base.LinearController.to_control`), then the
    plant's in the canonical form of eqs. (18)-(19). ``control.feedback(L, 1)`` is the closed
    loop from r to y; its state matrix is :func:`closed_loop_matrix` up to the order of the
    states.
    """
    import control

    A_p, B_p, C_p = plant.canonical_matrices()
    G = control.ss(A_p, B_p, C_p, np.zeros((1, 1)), plant.dt, inputs="u", outputs="y")
    L = control.series(-controller.to_control(), G)
    L.update_names(inputs=["r_minus_y"], outputs=["y"])
    return L


def _plant_matrices(plant: PlantModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of a plant: a DiscretePlant's canonical form (eqs. (18)-(19)), or a strictly
    proper state space given as the tuple (A, B, C) (input u, output y)."""
    if isinstance(plant, DiscretePlant):
        return plant.canonical_matrices()
    try:
        A, B, C = (np.atleast_2d(np.asarray(m, dtype=float)) for m in plant)
    except (TypeError, ValueError):
        raise TypeError(
            f"plant must be a DiscretePlant or a state space (A, B, C); got {plant!r}"
        ) from None
    n = A.shape[0]
    if A.shape != (n, n) or B.shape != (n, 1) or C.shape != (1, n):
        raise ValueError(
            f"plant (A, B, C) must be SISO with A square: got shapes {A.shape}, {B.shape}, "
            f"{C.shape}"
        )
    return A, B, C


@dataclass(frozen=True)
class ClosedLoop:
    """The implemented closed loop's state space with its exogenous inputs and outputs.

    State [plant; controller], x(k+1) = A x(k) + B_n n(k) + B_i d_i(k); the plant's output
    y = C_y x, the measured error e = C_y x + n (with r = 0: a reference enters as -n), the
    command u = C_u x + D_u n.

    Attributes
    ----------
    A : ndarray, shape (n, n)
        :func:`closed_loop_matrix` (for a DiscretePlant).
    B_n, B_i : ndarray, shape (n, 1)
        Inputs: sensor noise or output disturbance n, input disturbance d_i.
    C_y, C_u : ndarray, shape (1, n)
        Outputs: the plant's true output y, the command u.
    D_u : float
        The command's direct term from n.
    dt : float
        Sample time, s.

    A loop whose controller has more than 64 states (a large internal model's) is evaluated
    from the controller's and the plant's own responses (:class:`LargeController`, O(n) per
    frequency), S = 1 / (1 + L) with L = -C G, when that agrees with the resolvent at a few
    frequencies; otherwise, and for smaller controllers, from the resolvent of the closed
    loop, (zI - A)^-1 [B_n B_i] (a dense solve at each frequency).
    """

    A: np.ndarray
    B_n: np.ndarray
    B_i: np.ndarray
    C_y: np.ndarray
    C_u: np.ndarray
    D_u: float
    dt: float
    fast: tuple | None = dataclasses.field(default=None, repr=False, compare=False)

    def responses(self, omega: np.ndarray) -> dict[str, np.ndarray]:
        """S, T, PS and CS (complex) at normalized frequencies ``omega`` (rad/sample):
        finite wherever the loop is stable, the internal model's frequencies included
        (there S is zero up to rounding)."""
        omega = np.asarray(omega, dtype=float)
        if self.fast is not None:
            return _responses_from_parts(*self.fast, omega)
        return self.resolvent_responses(omega)

    def resolvent_responses(self, omega: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`responses` from the closed loop's resolvent (a dense solve at each
        frequency)."""
        omega = np.asarray(omega, dtype=float)
        X = resolvent(self.A, np.hstack((self.B_n, self.B_i)), np.exp(1j * omega))
        Xn, Xi = X[:, :, 0], X[:, :, 1]
        S = Xn @ self.C_y[0] + 1.0
        return {
            "S": S,
            "T": 1.0 - S,
            "PS": Xi @ self.C_y[0],
            "CS": Xn @ self.C_u[0] + self.D_u,
        }


def _responses_from_parts(
    controller: LargeController, plant: PlantModel, omega: np.ndarray
) -> dict[str, np.ndarray]:
    """S, T, PS, CS from C(z) and G(z): S = 1 / (1 + L), T = 1 / (1 + 1 / L), PS = G S,
    CS = 1 / (1 / C - G). Where C or G is infinite (a pole of the internal model or the
    plant's integrator on the grid) they are their limits there: S = 0, T = 1, and
    PS = 0, CS = -1 / G at a pole of C; PS = -1 / C, CS = 0 at a pole of G."""
    with np.errstate(all="ignore"):
        G = plant_response(plant, omega)
        C = controller(np.exp(1j * omega))
        L = -C * G
        S = 1.0 / (1.0 + L)
        T = 1.0 / (1.0 + 1.0 / L)
        PS = G * S
        CS = 1.0 / (1.0 / C - G)
        pole_c, pole_g = ~np.isfinite(C), ~np.isfinite(G)
        T[L == 0.0] = 0.0
        only_c, only_g = pole_c & ~pole_g, pole_g & ~pole_c
        PS[only_c], CS[only_c] = 0.0, -1.0 / G[only_c]
        PS[only_g], CS[only_g] = -1.0 / C[only_g], 0.0
        both = pole_c & pole_g
        PS[both], CS[both] = 0.0, 0.0
        pole = pole_c | pole_g
        S[pole], T[pole] = 0.0, 1.0
    return {"S": S, "T": T, "PS": PS, "CS": CS}


def closed_loop(plant: PlantModel, controller: Analysable) -> ClosedLoop:
    """The implemented closed loop with its exogenous inputs and outputs.

    Parameters
    ----------
    plant : DiscretePlant or tuple of ndarray
        The plant: a DiscretePlant (its canonical form, eqs. (18)-(19)), or a strictly
        proper SISO state space (A, B, C) with the controller's sample time.
    controller : LinearController or PlugInRepetitiveController
        The controller, read from its own compiled step (``state_space()``).

    Returns
    -------
    ClosedLoop
        State [plant; controller]; its ``A`` is :func:`closed_loop_matrix` for a
        DiscretePlant.
    """
    A_p, B_p, C_p = _plant_matrices(plant)
    A_c, B_c, C_c, D_c = controller.state_space()
    d = float(D_c[0, 0])
    n_c = A_c.shape[0]
    A = np.block([[A_p + B_p @ D_c @ C_p, B_p @ C_c], [B_c @ C_p, A_c]])
    loop = ClosedLoop(
        A=A,
        B_n=np.vstack((B_p * d, B_c)),
        B_i=np.vstack((B_p, np.zeros((n_c, 1)))),
        C_y=np.hstack((C_p, np.zeros((1, n_c)))),
        C_u=np.hstack((d * C_p, C_c)),
        D_u=d,
        dt=float(controller.dt),
    )
    if is_large(controller):
        fast = LargeController(controller)
        if fast.verified() and _parts_agree(loop, fast, plant):
            loop = dataclasses.replace(loop, fast=(fast, plant))
    return loop


def _parts_agree(loop: ClosedLoop, controller: LargeController, plant, tol: float = 1e-8) -> bool:
    """Whether S, PS and CS from C and G agree with the resolvent at a few frequencies away
    from the poles, within ``tol`` relative to max(|x|, 1) (S) and to the largest magnitude
    of each at those frequencies (PS, CS)."""
    theta = np.linspace(0.0, math.pi, 7)[1:-1] + 0.5 * math.pi / 6 * 0.41
    fast = _responses_from_parts(controller, plant, theta)
    slow = loop.resolvent_responses(theta)
    for key in ("S", "PS", "CS"):
        scale = np.maximum(np.abs(slow[key]), 1.0 if key == "S" else np.max(np.abs(slow[key])))
        if not np.all(np.abs(fast[key] - slow[key]) <= tol * scale):
            return False
    return True


def resolvent(A: np.ndarray, B: np.ndarray, z: np.ndarray, chunk: int = 256) -> np.ndarray:
    """(z I - A)^-1 B for each z: shape (len(z), n, k). A z at an eigenvalue of A gives inf."""
    n = A.shape[0]
    eye = np.eye(n)
    out = np.empty((z.size, n, B.shape[1]), dtype=complex)
    for i in range(0, z.size, chunk):
        zz = z[i : i + chunk]
        M = zz[:, None, None] * eye - A
        try:
            out[i : i + chunk] = np.linalg.solve(M, np.broadcast_to(B, (zz.size, *B.shape)))
        except np.linalg.LinAlgError:  # one of them exactly singular: one at a time
            for j, m in enumerate(M):
                try:
                    out[i + j] = np.linalg.solve(m, B)
                except np.linalg.LinAlgError:
                    out[i + j] = np.inf
    return out


def plant_response(plant: PlantModel, omega: np.ndarray) -> np.ndarray:
    """The plant's frequency response.

    Parameters
    ----------
    plant : DiscretePlant or tuple of ndarray
        A DiscretePlant or a state space (A, B, C).
    omega : array_like
        Normalized frequencies, rad/sample.

    Returns
    -------
    ndarray of complex
        G(e^{j omega}).
    """
    if isinstance(plant, DiscretePlant):
        return plant.frequency_response(omega)
    A, B, C = _plant_matrices(plant)
    return resolvent(A, B, np.exp(1j * np.asarray(omega, dtype=float)))[:, :, 0] @ C[0]


def controller_response(controller: Analysable, omega: np.ndarray) -> np.ndarray:
    """The controller's frequency response as implemented.

    Parameters
    ----------
    controller : LinearController or PlugInRepetitiveController
        The controller (u = C e, e = y - r).
    omega : array_like
        Normalized frequencies, rad/sample.

    Returns
    -------
    ndarray of complex
        C(e^{j omega}); very large or infinite at its poles on the unit circle (the
        internal model's frequencies).
    """
    z = np.exp(1j * np.asarray(omega, dtype=float))
    if is_large(controller):
        fast = LargeController(controller)
        if fast.verified():
            return fast(z)
    A, B, C, D = controller.state_space()
    with np.errstate(invalid="ignore", over="ignore"):
        X = resolvent(A, B, z)[:, :, 0]
        return X @ C[0] + D[0, 0]
