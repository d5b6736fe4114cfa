"""Frequency responses of a controller of many states (a large internal model's) at O(n) per
frequency, instead of a dense O(n^3) solve of (zI - A) x = B at each one.

:class:`LargeController` evaluates C(z) through the block-triangular structure of the
controller's state matrix; :class:`LargeLoopResponse` is L(z) = -C(z) G(z) with the plant's
own response. :mod:`controllers.analysis` uses them for its margins and, composed with the
plant, for the closed loop's responses (S, T, PS, CS), when the controller has more than
:data:`LARGE_LOOP` states and the fast evaluation agrees with a direct solve.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["LARGE_LOOP", "LargeController", "LargeLoopResponse", "is_large"]

# Controllers with more states than this are evaluated through LargeController rather than
# a dense solve at each frequency (about 15 s for python-control's 120-state loop of 50
# harmonics; minutes for 300 states at the analysis's tens of thousands of frequencies).
LARGE_LOOP = 64
# Strongly connected components of the controller's A up to this size are solved directly.
_DIRECT_BLOCK = 16
# Frequencies per chunk of a Cauchy matrix (a few MB at an observer of a few hundred states).
_CHUNK = 1024


def is_large(controller) -> bool:
    """Whether ``controller`` has more than :data:`LARGE_LOOP` states."""
    return controller.state_size > LARGE_LOOP


class LargeController:
    """C(z) of a controller of many states, at O(n) per frequency.

    The controller's state matrix A (as probed from its step, ``state_space()``) is split
    into the strongly connected components of its nonzero pattern, in an order where each
    depends only on earlier ones (block triangular, exactly: the e(k-i) history is a chain
    of 1x1 blocks), and the components grouped by level (those fed by no one, those fed only
    by the first level, ...): the components of a level do not feed each other. A level of
    at most 16 states is solved directly at each frequency; a larger one (the observer with
    the u(k-i) history; the minimal realization's modes) is diagonalized once,
    A_cc = V Lambda V^-1, and kept in those coordinates: (zI - A_cc)^-1 r(z) =
    V (V^-1 r(z)) / (z - lambda), where r(z) involves only the few states of earlier levels
    that feed it.

    The result is checked against a direct solve at a few frequencies (:meth:`verified`); a
    controller whose diagonalization is too ill-conditioned fails it.

    Parameters
    ----------
    controller : LinearController or PlugInRepetitiveController
        The controller, read from its compiled step (``state_space()``).

    Attributes
    ----------
    poles : ndarray of complex
        The controller's poles (the eigenvalues of its blocks).
    size : int
        Its number of states.
    """

    def __init__(self, controller) -> None:
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import connected_components

        A, B, C, D = controller.state_space()
        self.matrices = (A, B, C, D)
        n = A.shape[0]
        nz = A != 0.0
        count, labels = connected_components(csr_matrix(nz.T), connection="strong")
        # Component j feeds component i when some A[row of i, column of j] != 0.
        rows, cols = np.nonzero(nz)
        pairs = np.unique(labels[cols].astype(np.int64) * count + labels[rows])
        feeds = {(int(p // count), int(p % count)) for p in pairs if p // count != p % count}
        waiting = [0] * count
        after: list[list[int]] = [[] for _ in range(count)]
        for j, i in feeds:
            waiting[i] += 1
            after[j].append(i)
        # Levels: a component's is one more than the highest of those feeding it. The
        # components of one level do not feed each other, so each level is handled as one
        # block (block-diagonal inside: one diagonalization for all its small blocks).
        level = [0] * count
        ready = [c for c in range(count) if waiting[c] == 0]
        while ready:
            c = ready.pop()
            for i in after[c]:
                level[i] = max(level[i], level[c] + 1)
                waiting[i] -= 1
                if waiting[i] == 0:
                    ready.append(i)
        labels = np.asarray(level)[labels]
        count = int(labels.max()) + 1
        pairs = np.unique(labels[cols].astype(np.int64) * count + labels[rows])
        feeds = {(int(p // count), int(p % count)) for p in pairs if p // count != p % count}
        members = [np.flatnonzero(labels == c) for c in range(count)]
        # Each level: its state indices, how its coordinates map to its states (None: the
        # states themselves), its eigenvalues (diagonalized) or its block (direct), and its
        # inputs: (earlier level, that level's coupling matrix in coordinates).
        self.blocks: list[dict] = []  # level c is self.blocks[c]
        poles = []
        for c, idx in enumerate(members):
            block = A[np.ix_(idx, idx)]
            inputs = []
            for k in range(c):
                if (k, c) in feeds:
                    sub = A[np.ix_(idx, self.blocks[k]["idx"])]
                    basis = self.blocks[k]["basis"]
                    inputs.append((k, sub if basis is None else sub @ basis))
            entry = {"idx": idx, "b": B[idx, 0].astype(complex), "inputs": inputs}
            if idx.size > _DIRECT_BLOCK:
                lam, V = np.linalg.eig(block)
                Vinv = np.linalg.inv(V)
                entry.update(
                    basis=V, lam=lam, b=Vinv @ B[idx, 0], inputs=[(k, Vinv @ M) for k, M in inputs]
                )
            else:
                entry.update(basis=None, block=block.astype(complex))
                lam = np.linalg.eigvals(block) if idx.size > 1 else block[0]
            poles.append(np.atleast_1d(lam))
            out = C[0, idx]
            entry["out"] = out if entry["basis"] is None else out @ entry["basis"]
            self.blocks.append(entry)
        # A diagonalized block that feeds no later one contributes to C(z) only through
        # sum_i out_i (b_i + sum_j M_ij x_j(z)) / (z - lambda_i): one Cauchy matrix
        # 1 / (z - lambda_i) times a few weight columns, without forming its coordinates.
        fed = {k for entry in self.blocks for k, _ in entry["inputs"]}
        for k, entry in enumerate(self.blocks):
            if entry["basis"] is not None and k not in fed:
                out = entry["out"]
                columns = [out * entry["b"]] + [out[:, None] * M for _, M in entry["inputs"]]
                entry["weights"] = np.column_stack(columns)
        self.d = float(D[0, 0])
        self.poles = np.concatenate(poles).astype(complex)
        self.size = n

    def __call__(self, z: np.ndarray) -> np.ndarray:
        """C(z) at the points ``z`` (complex array)."""
        z = np.atleast_1d(np.asarray(z, dtype=complex))
        coords = []
        total = np.full(z.shape, self.d, dtype=complex)
        with np.errstate(all="ignore"):
            for entry in self.blocks:
                if "weights" in entry:
                    coords.append(None)  # fed to no later block
                    total += self._terminal(z, entry, coords)
                    continue
                rhs = np.broadcast_to(entry["b"], (z.size, entry["b"].size)).copy()
                for j, M in entry["inputs"]:
                    rhs += coords[j] @ M.T
                if entry["basis"] is not None:
                    x = rhs / (z[:, None] - entry["lam"][None, :])
                elif entry["idx"].size == 1:
                    x = rhs / (z[:, None] - entry["block"][0, 0])
                else:
                    k = entry["idx"].size
                    lhs = z[:, None, None] * np.eye(k) - entry["block"][None, :, :]
                    x = np.linalg.solve(lhs, rhs[:, :, None])[:, :, 0]
                coords.append(x)
                total += x @ entry["out"]
        return total

    @staticmethod
    def _terminal(z: np.ndarray, entry: dict, coords: list) -> np.ndarray:
        """A terminal diagonalized block's part of C(z), in chunks of frequencies."""
        part = np.empty(z.size, dtype=complex)
        for s in range(0, z.size, _CHUNK):
            zz = z[s : s + _CHUNK]
            sums = (1.0 / (zz[:, None] - entry["lam"][None, :])) @ entry["weights"]
            chunk = sums[:, 0].copy()
            col = 1
            for k, M in entry["inputs"]:
                width = M.shape[1]
                chunk += np.sum(coords[k][s : s + _CHUNK] * sums[:, col : col + width], axis=1)
                col += width
            part[s : s + _CHUNK] = chunk
        return part

    def verified(self, tol: float = 1e-8) -> bool:
        """Whether C(z) agrees with a direct solve of (zI - A) x = B, C x + D, within ``tol``
        (relative), at a few frequencies away from the poles."""
        A, B, C, D = self.matrices
        theta = np.linspace(0.0, math.pi, 9)[1:-1] + 0.5 * math.pi / 8 * 0.37
        z = np.exp(1j * theta)
        fast = self(z)
        eye = np.eye(self.size)
        for zk, fk in zip(z, fast, strict=True):
            try:
                slow = (C @ np.linalg.solve(zk * eye - A, B))[0, 0] + D[0, 0]
            except np.linalg.LinAlgError:
                continue
            if not abs(fk - slow) <= tol * max(abs(slow), 1.0):
                return False
        return True


class LargeLoopResponse:
    """L(e^{j w dt}) = -C(e^{j w dt}) G(e^{j w dt}) of a loop with a large controller: C from
    :class:`LargeController`, G the plant's own polynomial ratio.

    Parameters
    ----------
    plant : DiscretePlant
        The plant.
    controller : LinearController or PlugInRepetitiveController
        The controller.

    Attributes
    ----------
    poles : ndarray of complex
        The open loop's poles: the controller's, then the plant's.
    """

    def __init__(self, plant, controller) -> None:
        self.plant = plant
        self.controller = LargeController(controller)
        A_p, _, _ = plant.canonical_matrices()
        self.poles = np.concatenate((self.controller.poles, np.linalg.eigvals(A_p)))
        self.size = self.controller.size

    def __call__(self, w) -> np.ndarray:
        """L(e^{j w dt}) at the frequencies ``w`` (rad/s)."""
        theta = np.atleast_1d(np.asarray(w, dtype=float)) * self.plant.dt
        with np.errstate(all="ignore"):
            return -self.controller(np.exp(1j * theta)) * self.plant.frequency_response(theta)

    def verified(self, tol: float = 1e-8) -> bool:
        """:meth:`LargeController.verified`."""
        return self.controller.verified(tol)
