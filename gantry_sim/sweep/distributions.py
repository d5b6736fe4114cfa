"""How a sweep draws its parameters: the distributions (:class:`Distribution`), their
tables in ``[monte_carlo.parameters]`` and the checks of each against its parameter's
domain (its bounds, its extreme draws), before anything runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr, ndtri

from ..config.schema import (
    Bool,
    Field,
    Items,
    Number,
    SchemaError,
    Spec,
    Table,
    Tagged,
    key_path,
    one_kind,
    show,
)
from .parameters import PARAMETERS, Parameter

__all__ = ["TAIL", "TAIL_Z", "Distribution", "ParameterDistributions"]

TAIL = 1e-9  # the extreme draws checked of an unbounded distribution: these quantiles
TAIL_Z = float(-ndtri(TAIL))  # 5.998 standard deviations


@dataclass(frozen=True)
class Distribution:
    """How a parameter is drawn: ``uniform`` (low, high), ``normal`` (mean, std, truncated to
    [low, high] when given), ``lognormal`` (median, sigma of the logarithm) or ``choice``
    (values, equally likely). ``relative``: the draw multiplies the nominal value. Each draw
    takes exactly one number from the case's generator."""

    kind: str
    relative: bool = False
    low: float | None = None
    high: float | None = None
    mean: float = 0.0
    std: float = 1.0
    median: float = 1.0
    sigma: float = 0.0
    values: tuple[float, ...] = ()

    def support(self) -> tuple[float, float]:
        if self.kind == "uniform":
            return self.low, self.high
        if self.kind == "normal":
            lo = -math.inf if self.low is None else self.low
            hi = math.inf if self.high is None else self.high
            return lo, hi
        if self.kind == "lognormal":
            return 0.0, math.inf
        return min(self.values), max(self.values)

    def extremes(self) -> tuple[float, float]:
        """The lowest and highest draws to expect: the support's bounds where they are
        finite, else the quantiles :data:`TAIL` and 1 - :data:`TAIL` (a log-normal's, an
        unbounded normal's), computed as the draw computes them (so a log-normal that
        underflows to 0 or overflows to inf there says so)."""
        if self.kind == "lognormal":
            with np.errstate(over="ignore", under="ignore"):
                lo = float(self.median * np.exp(-self.sigma * TAIL_Z))
                hi = float(self.median * np.exp(self.sigma * TAIL_Z))
            return lo, hi
        lo, hi = self.support()
        if self.kind == "normal":
            with np.errstate(over="ignore"):
                if math.isinf(lo):
                    lo = float(np.float64(self.mean) - np.float64(self.std) * TAIL_Z)
                if math.isinf(hi):
                    hi = float(np.float64(self.mean) + np.float64(self.std) * TAIL_Z)
        return lo, hi

    def draw(self, rng: np.random.Generator) -> float:
        if self.kind == "uniform":
            return float(rng.uniform(self.low, self.high))
        if self.kind == "normal":
            lo, hi = self.support()
            a = ndtr((lo - self.mean) / self.std)
            b = ndtr((hi - self.mean) / self.std)
            u = a + (b - a) * rng.random()  # inverse CDF of the truncated normal
            return float(min(max(self.mean + self.std * ndtri(u), lo), hi))
        if self.kind == "lognormal":
            return float(self.median * math.exp(self.sigma * rng.standard_normal()))
        return float(self.values[int(rng.integers(len(self.values)))])


_RELATIVE = Field(Bool(), default=False)
_DISTRIBUTION = Tagged(
    {
        "uniform": Table(
            {
                "distribution": one_kind("uniform"),
                "low": Field(Number(), required=True),
                "high": Field(Number(), required=True),
                "relative": _RELATIVE,
            }
        ),
        "normal": Table(
            {
                "distribution": one_kind("normal"),
                "mean": Field(Number(), required=True),
                "std": Field(Number(minimum=0, exclusive=True), required=True),
                "low": Field(Number()),
                "high": Field(Number()),
                "relative": _RELATIVE,
            }
        ),
        "lognormal": Table(
            {
                "distribution": one_kind("lognormal"),
                "median": Field(Number(minimum=0, exclusive=True), required=True),
                "sigma": Field(Number(minimum=0, exclusive=True), required=True),
                "relative": _RELATIVE,
            }
        ),
        "choice": Table(
            {
                "distribution": one_kind("choice"),
                "values": Field(Items(Number(), min_items=1), required=True),
                "relative": _RELATIVE,
            }
        ),
    },
    tag="distribution",
)


@dataclass(frozen=True)
class ParameterDistributions(Spec):
    """``[monte_carlo.parameters]``: known parameter names, each a distribution table."""

    noun = "a table"

    def check(self, value, path):
        if not isinstance(value, dict):
            raise SchemaError(
                f"{key_path(path)} must be a table; got {show(value)}", key_path(path)
            )
        out = {}
        for name, body in value.items():
            where = (*path, name)
            if name not in PARAMETERS:
                raise SchemaError(
                    f"unknown parameter {key_path(where)}; known: {', '.join(PARAMETERS)}",
                    key_path(where),
                )
            d = _DISTRIBUTION.check(body, where)
            out[name] = _distribution(PARAMETERS[name], d, where)
        return out


def _distribution(p: Parameter, d: dict, where: tuple) -> Distribution:
    kind = d.pop("distribution")
    dist = Distribution(kind=kind, **d)
    w = key_path(where)
    if p.factor and not dist.relative:
        raise SchemaError(
            f"{w} must have relative = true: {p.name} scales {p.what}, so its draws are "
            "factors of the nominal values",
            w,
        )
    if kind in ("uniform", "normal") and dist.low is not None and dist.high is not None:
        if not dist.low < dist.high:
            raise SchemaError(
                f"{w}.low must be below {w}.high (bounds in order); got low = {show(dist.low)}, "
                f"high = {show(dist.high)}",
                f"{w}.low",
            )
    lo, hi = dist.support()
    what = "factor" if dist.relative else f"value ({p.units})"
    if kind != "lognormal" and not p.admits(lo):  # a log-normal draw is always > 0
        key = f"{w}.{'values' if kind == 'choice' else 'low'}"
        if kind == "normal" and dist.low is None:
            rule = (
                f"must be given: every {what} of {p.name} must be {p.domain}, and a normal "
                "distribution without a lower bound has no such bound"
            )
        else:
            rule = f"must be {p.domain}: every {what} of {p.name} must be; got {show(lo)}"
        raise SchemaError(f"{key} {rule}", key)
    _check_extremes(p, dist, w, what)
    if kind == "normal":
        mass = ndtr((hi - dist.mean) / dist.std) - ndtr((lo - dist.mean) / dist.std)
        if mass < 1e-12:
            raise SchemaError(
                f"{w}: the bounds [{show(lo)}, {show(hi)}] lie too far in the tails of the "
                f"normal distribution (mean {show(dist.mean)}, std {show(dist.std)}) to draw "
                "from",
                w,
            )
    return dist


def _check_extremes(p: Parameter, dist: Distribution, w: str, what: str) -> None:
    """The extreme draws (:meth:`Distribution.extremes`) must be finite numbers in the
    parameter's domain, as floats: a log-normal of a large sigma underflows to 0 and
    overflows to inf, and every case would fail."""
    lo, hi = dist.extremes()
    if math.isfinite(lo) and math.isfinite(hi) and p.admits(lo):
        return
    if dist.kind == "lognormal":
        how = (
            f"a lognormal distribution of median {show(dist.median)} and sigma "
            f"{show(dist.sigma)} draws from {lo:g} to {hi:g} at its quantiles {TAIL:g} and "
            f"1 - {TAIL:g} (the median times exp(-+{TAIL_Z:.4g} sigma), as floats)"
        )
        fix = "a smaller sigma" + (" or median" if dist.sigma * TAIL_Z < 700 else "")
    else:
        how = (
            f"a normal distribution of mean {show(dist.mean)} and std {show(dist.std)} draws "
            f"from {lo:g} to {hi:g} at its quantiles {TAIL:g} and 1 - {TAIL:g}"
        )
        fix = "bounds (low, high) or a smaller std"
    raise SchemaError(
        f"{w}: {how}; every {what} of {p.name} must be a finite number {p.domain}: {fix}",
        f"{w}.sigma" if dist.kind == "lognormal" else w,
    )
