"""Straight-line Python kernels compiled from design matrices.

A linear controller's step (and a transfer-function plant's update) is a fixed sequence of
weighted sums. Rather than matrix products over mostly-zero, tiny arrays, each is written
once as Python source with the coefficients inlined and every zero term left out, then
compiled (the technique the standard library's ``dataclasses`` uses for ``__init__``). The
paper's shifting data vector becomes a renaming of locals: no allocation, no per-step
matrix work.

A :class:`KernelSpec` holds the pieces; :func:`compile_step` turns it into a one-step
function and :func:`compile_loop` fuses a controller and a plant into one closed-loop run.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["KernelSpec", "compile_loop", "compile_plant", "compile_step", "linear_expression"]

# Names every controller body defines: the command u, the applied command ua, the
# disturbance estimate mu, the intermediate control ut (u~ = u + mu).
_SIGNALS = "(e, u, ua, ut, mu, ua != u, fault, {pred})"


@dataclass(frozen=True)
class KernelSpec:
    """One sample of a linear state machine, as source lines.

    Attributes
    ----------
    state : tuple of str
        Names of the state variables, in the order of the state list.
    body : tuple of str
        Statements (no indentation) computing from the state, the input and the limits
        ``lo``/``hi``; for a controller the input is ``e`` and the body defines
        ``u, ua, mu, ut``; for a plant the inputs are ``u`` and ``mu`` and it defines ``y``.
    next_state : tuple of str
        Expressions of the next state, same length as ``state``.
    prediction : str
        Controller: expression of the model's prediction of the next error.
    """

    state: tuple[str, ...]
    body: tuple[str, ...]
    next_state: tuple[str, ...]
    prediction: str = "0.0"

    def __post_init__(self) -> None:
        if len(self.state) != len(self.next_state):
            raise ValueError(
                f"kernel has {len(self.state)} states but {len(self.next_state)} next-state "
                "expressions"
            )


def linear_expression(pairs) -> str:
    """Python source of sum(c * name) over (c, name) pairs, leaving out zero coefficients.

    Coefficients are written with ``repr`` of a Python float, which round-trips exactly.
    """
    terms = []
    for c, name in pairs:
        c = float(c)
        if c == 0.0:
            continue
        if c == 1.0:
            terms.append(name)
        elif c == -1.0:
            terms.append(f"-{name}")
        else:
            terms.append(f"{c!r}*{name}")
    return " + ".join(terms) if terms else "0.0"


def _tuple(names) -> str:
    return f"({', '.join(names)},)" if names else "()"


def _compile(source: str, name: str, filename: str, namespace: dict):
    exec(compile(source, filename, "exec"), namespace)
    return namespace[name]


def compile_step(spec: KernelSpec, internals_type, filename: str):
    """``kernel(s, e, lo, hi, fault) -> internals_type``: one controller sample.

    Updates the state list ``s`` in place. Returns the source and the function.
    """
    lines = ["def kernel(s, e, lo, hi, fault):"]
    if spec.state:
        lines.append(f"    {', '.join(spec.state)}, = s")
    lines += [f"    {line}" for line in spec.body]
    lines.append(f"    s[:] = {_tuple(spec.next_state)}")
    lines.append(f"    return _new(Internals, {_SIGNALS.format(pred=spec.prediction)})")
    source = "\n".join(lines) + "\n"
    namespace = {"_new": tuple.__new__, "Internals": internals_type}
    return source, _compile(source, "kernel", filename, namespace)


def compile_plant(spec: KernelSpec, lo: float, hi: float, filename: str):
    """``advance(s, u, mu) -> y``: one plant sample, input clipped to [lo, hi]."""
    lines = ["def advance(s, u, mu):", "    u = lo if u < lo else (hi if u > hi else u)"]
    if spec.state:
        lines.append(f"    {', '.join(spec.state)}, = s")
    lines += [f"    {line}" for line in spec.body]
    lines.append(f"    s[:] = {_tuple(spec.next_state)}")
    lines.append("    return y")
    source = "\n".join(lines) + "\n"
    return source, _compile(source, "advance", filename, {"lo": lo, "hi": hi})


def compile_loop(controller: KernelSpec, plant: KernelSpec, filename: str):
    """A closed loop of a controller kernel and a plant kernel, fused into one function.

    ``run(cs, ps, rs, ms, vs, lo, hi, plo, phi) -> (columns, last)``: from controller state
    list ``cs`` and plant state list ``ps`` (both updated in place), for each sample k it
    measures y(k) + vs[k], steps the controller with reference rs[k] and limits lo/hi,
    applies its command (clipped to plo/phi) plus disturbance ms[k] to the plant.
    ``columns`` holds the lists y, u, ua, ut, mu per sample and ``last`` the signals of the
    last sample; the run stops early if y becomes non-finite.
    The arithmetic is the same, term for term, as calling the two step kernels in turn.
    """
    assigned = [line.split("=", 1)[0].strip() for line in plant.body]
    ren = {name: f"P_{name}" for name in (*plant.state, *assigned, "y", "u", "mu")}
    pstate = tuple(ren[n] for n in plant.state)

    def prefixed(text: str) -> str:
        return re.sub(r"\b[A-Za-z_]\w*\b", lambda m: ren.get(m.group(0), m.group(0)), text)

    pbody = [prefixed(line) for line in plant.body]
    pnext = [prefixed(x) for x in plant.next_state]
    lines = ["def run(cs, ps, rs, ms, vs, lo, hi, plo, phi):", "    fault = False"]
    if controller.state:
        lines.append(f"    {', '.join(controller.state)}, = cs")
    lines.append(f"    {', '.join(pstate)}, = ps")
    cols = ("y", "u", "ua", "ut", "mu")
    lines += [f"    c_{c} = []" for c in cols]
    lines += [f"    keep_{c} = c_{c}.append" for c in cols]
    lines += [
        "    last = None",
        "    for r, m, v in zip(rs, ms, vs):",
        f"        e = {ren[plant.state[0]]} + v - r",
    ]
    lines += [f"        {line}" for line in controller.body]
    lines.append(f"        keep_y({ren[plant.state[0]]})")
    lines += [f"        keep_{c}({c})" for c in cols[1:]]
    if controller.state:
        lines.append(f"        {', '.join(controller.state)}, = {_tuple(controller.next_state)}")
    lines.append("        P_u = plo if ua < plo else (phi if ua > phi else ua)")
    lines.append("        P_mu = m")
    lines += [f"        {line}" for line in pbody]
    lines.append(f"        {', '.join(pstate)}, = {_tuple(pnext)}")
    lines.append("        if P_y - P_y != 0.0:")
    lines.append("            break")
    lines.append("    if c_u:")
    lines.append(f"        last = {_SIGNALS.format(pred=controller.prediction)}")
    if controller.state:
        lines.append(f"    cs[:] = {_tuple(controller.state)}")
    lines.append(f"    ps[:] = {_tuple(pstate)}")
    lines.append(f"    return ({', '.join('c_' + c for c in cols)}), last")
    source = "\n".join(lines) + "\n"
    return source, _compile(source, "run", filename, {})
