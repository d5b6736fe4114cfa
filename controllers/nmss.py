"""The NMSS disturbance-observer repetitive controller with anti-windup (paper secs. 2-3).

Each sample, the paper's five-step algorithm:

1. p^(k) = q^(k) + K_ob e(k);  mu^(k) = C_d p^(k)
2. u(k) = -K x(k) - mu^(k)
3. u_act(k) = sat(u(k))
4. q^(k+1) from eq. (15), driven by u_act(k) (the anti-windup mechanism)
5. send u_act(k)

Two realizations (see :class:`controllers.design.NMSSDesign`):

- ``paper``: literal. The data vector's past intermediate controls are u~(k-i) =
  u_act(k-i) + mu^(k-i) as estimated at k-i, and the observer measurement is (9) with
  C_m B_m = b1. The estimation error then re-enters the measurement through b2..bm, and the
  implemented loop's poles are not those of the separate designs (on case study 1, b in mm,
  it is unstable).
- ``exact``: the observer measurement is the whole numerator acting on the disturbance
  history, z(k+1) = e(k+1) + sum a_i e(k-i+1) - sum b_i u_act(k-i+1) = C_d M p(k), and the
  past intermediate controls are u_act(k-i) + C_d A_d^-i p^(k), from the current estimate.
  Then u~(k) + K x(k) and the observer error depend on the observer error alone, and the
  implemented loop's poles are exactly eig(A_m - B_m K) and eig(A_d - b1 K_ob C_d).
"""

from __future__ import annotations

import numpy as np

from .base import Limits, LinearController
from .design import NMSSDesign
from .kernel import Clip, Difference, Grouped, KernelSpec, Linear, Subtracted

__all__ = ["NMSSRepetitiveController"]


class NMSSRepetitiveController(LinearController):
    """NMSS state feedback plus periodic disturbance observer, with anti-windup.

    Parameters
    ----------
    design : NMSSDesign
        From :func:`controllers.design.design_nmss`; its ``variant`` selects the realization.
    limits : Limits
        Actuator limits applied in step 3.
    on_nonfinite : {"raise", "hold"}
        On a non-finite measurement or reference: raise ``NonFiniteMeasurementError`` (state
        unchanged), or hold the last applied command, advance the internal model with the
        model's own prediction of the error in place of the missing sample, and flag ``fault``.
    anti_windup : bool
        Drive the observer and the data vector with the applied command u_act (the paper's
        step 4). ``False`` drives them with the unsaturated command instead, which is the
        loop to compare with when measuring what the anti-windup does.
    """

    def __init__(
        self,
        design: NMSSDesign,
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

    @property
    def variant(self) -> str:
        return self.design.variant


def _kernel_spec(design: NMSSDesign, *, anti_windup: bool) -> KernelSpec:
    plant = design.plant
    a = plant.a
    b = plant.delayed_b
    n, mb = len(a), len(b)
    K = design.state_feedback_gain.ravel()
    Ke, Ku = K[:n], K[n:]
    A_d, C_d = design.A_d, design.C_d.ravel()
    H = design.measurement_row.ravel()
    L = design.implemented_gain.ravel()
    nd = A_d.shape[0]
    exact = design.variant == "exact"

    e_names = ["e"] + [f"e{i}" for i in range(1, n)]  # e(k), ..., e(k-n+1)
    u_names = [f"u{i}" for i in range(1, mb)]  # history slots k-1, ..., k-mb+1
    q_names = [f"q{j}" for j in range(nd)]
    p_names = [f"p{j}" for j in range(nd)]
    state = e_names[1:] + u_names + q_names

    # u~(k) = -K x^(k). For 'exact', x^'s past intermediate controls are
    # u_act(k-i) + C_d A_d^-i p^(k): their gains fold into one row on p^.
    g = np.zeros(nd)
    if exact:
        inv = np.linalg.inv(A_d)
        power = np.eye(nd)
        for i in range(1, mb):
            power = power @ inv
            g += Ku[i - 1] * (C_d @ power)
    ut_terms = [(-k, nm) for k, nm in zip(Ke, e_names, strict=True)]
    ut_terms += [(-k, nm) for k, nm in zip(Ku, u_names, strict=True)]
    ut_terms += [(-gj, nm) for gj, nm in zip(g, p_names, strict=True)]

    drive = "ua" if anti_windup else "u"
    # History slot k: the applied input ('exact'), or u~^(k) = u_act(k) + mu^(k) ('paper').
    history = Grouped([(1.0, drive)] if exact else [(1.0, drive), (1.0, "mu")])
    # c(k) = e(k+1) - z(k+1): known part of the observer measurement, eq. (9) / (15).
    c_terms = [(ai, nm) for ai, nm in zip(a, e_names, strict=True)]
    c_terms += [(-b[0], drive)] + [(-bi, nm) for bi, nm in zip(b[1:], u_names, strict=True)]

    rows = [Linear(f"p{j}", [(1.0, f"q{j}"), (L[j], "e")]) for j in range(nd)]
    rows += [
        Linear("mu", zip(C_d, p_names, strict=True)),
        Linear("ut", ut_terms),
        Difference("u", "ut", "mu"),
        Clip("ua", "u", "lo", "hi"),
        Linear("c", c_terms),
        Subtracted("inn", zip(H, p_names, strict=True), base="c"),
    ]
    next_q = [[(A_d[j, i], p_names[i]) for i in range(nd)] + [(L[j], "inn")] for j in range(nd)]
    next_u = [history, *u_names[: mb - 2]] if mb > 1 else []
    return KernelSpec(
        state=tuple(state),
        rows=tuple(rows),
        next_state=(*e_names[: n - 1], *next_u, *next_q),
        prediction=[(-1.0, "inn")],
    )
