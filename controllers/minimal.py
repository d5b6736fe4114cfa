"""The minimal-realization observer-based repetitive controller of paper sec. 5.1 (baseline).

u(k) = -K_p x_p^(k) - mu^(k), with the predictor observer

    x_F^(k+1) = A_F x_F^(k) + B_F u_act(k) + L (e(k) - C_F x_F^(k)),

driven by the applied (saturated) input, the same saturation handling as the NMSS controller.
"""

from __future__ import annotations

from .base import Limits, LinearController
from .design import MinimalDesign
from .kernel import Clip, Difference, KernelSpec, Linear, Subtracted

__all__ = ["MinimalObserverRepetitiveController"]


class MinimalObserverRepetitiveController(LinearController):
    """Minimal-state feedback on an observer of the plant state and the disturbance.

    Parameters are those of :class:`controllers.nmss.NMSSRepetitiveController`, with a
    :class:`controllers.design.MinimalDesign`.
    """

    def __init__(
        self,
        design: MinimalDesign,
        *,
        limits: Limits = Limits(),
        on_nonfinite: str = "raise",
        anti_windup: bool = True,
    ) -> None:
        self.design = design
        self.anti_windup = bool(anti_windup)
        self._install(
            _kernel_spec(design, anti_windup=self.anti_windup),
            dt=design.plant.dt,
            limits=limits,
            on_nonfinite=on_nonfinite,
        )


def _kernel_spec(design: MinimalDesign, *, anti_windup: bool) -> KernelSpec:
    A_F, B_F, C_F = design.A_F, design.B_F.ravel(), design.C_F.ravel()
    L = design.observer_gain.ravel()
    K_p = design.state_feedback_gain.ravel()
    C_d = design.C_d.ravel()
    r = K_p.size
    size = A_F.shape[0]
    x = [f"x{i}" for i in range(size)]
    nx = [f"n{i}" for i in range(size)]
    drive = "ua" if anti_windup else "u"
    rows = [
        Linear("mu", zip(C_d, x[r:], strict=True)),
        Linear("ut", zip(-K_p, x[:r], strict=True)),
        Difference("u", "ut", "mu"),
        Clip("ua", "u", "lo", "hi"),
        Subtracted("inn", zip(C_F, x, strict=True), base="e"),
    ]
    for i in range(size):
        row = [(A_F[i, j], x[j]) for j in range(size)] + [(B_F[i], drive), (L[i], "inn")]
        rows.append(Linear(nx[i], row))
    return KernelSpec(
        state=tuple(x),
        rows=tuple(rows),
        next_state=tuple(nx),
        prediction=zip(C_F, nx, strict=True),
    )
