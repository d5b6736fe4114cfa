"""The NMSS repetitive controller with an internal model that follows a period set at run time.

On a conveyor line the cycle period is set by the belt: 3 % faster, and a cycle of 200
samples has 194.17. :class:`VariablePeriodNMSS` keeps the internal model's frequencies at
w_h = 2 pi h / N rad/sample for the period N given to :meth:`VariablePeriodNMSS.set_period`
(N need not be a whole number in the modal form), and carries what the controller has
learned across the change.

Periods on a grid
-----------------
A period N is rounded to the geometric grid N0 (1 + q)^j, j = round(ln(N / N0) / ln(1 + q)),
with N0 the nominal period and q the quantum (default 1e-3): a grid point is within a factor
(1 + q)^(1/2) of the period asked for, so a harmonic's frequency is off by at most q / 2 of
itself (at q = 1e-3 and h = 10 of 200 samples, 1.6e-4 rad/sample: the mode's phase slips
one turn in about 40000 samples, far slower than the observer, whose slowest pole has
|z| = 0.982 on the gantry's X axis, a time constant of 56 samples). Each grid point has its
own design, made once by :func:`controllers.design.design_nmss` with an
:class:`controllers.internal_model.InternalModel` of frequencies 2 pi h / N (modal), checked
by :func:`controllers.analysis.analyse_loop` like :func:`controllers.factory.nmss_controller`
does, and its own generated kernel (an :class:`controllers.nmss.NMSSRepetitiveController`),
kept in a least-recently-used cache of ``max_cached`` grid points. The designs are therefore
deterministic (a grid point's design is the same whatever the path to it), and their cost is
bounded: one design per grid point visited, none while the period stays within a grid cell.

The state at a switch
---------------------
The controller's state (the kernel's, see :mod:`controllers.nmss`) is the plant history
e(k), ..., e(k-n+1), u(k-1), ..., u(k-m+1) followed by the observer's nd states
q(k+1) = A_d p^(k) + L inn(k) = p^-(k+1) - L e^(k+1), where p^-(k+1) = A_d p^(k) is the a
priori estimate of the next disturbance state, L the implemented observer gain and e^(k+1)
the model's prediction of the next error (``internals.predicted_error``). At a switch from
design "old" to design "new" between samples k and k+1:

- The plant history is unchanged: it is the same past in any design.
- The a priori estimate p^-(k+1) is kept as it is. In the modal realization the block of
  harmonic h holds p_h = r_h [cos phi_h, sin phi_h]: its contribution to mu^ is
  C_d,h p_h = r_h cos phi_h, its amplitude r_h and its phase phi_h, and A_d,h = R(w_h) (a
  rotation) advances the phase by w_h per sample. The period enters only the rotation angle,
  so the same vector means the same amplitude and phase in both designs: the identity is the
  map that keeps each mode's contribution to mu^ and its phase (and the DC block). The
  estimate is the a priori one because the step from k to k+1 happened at the old period: the
  old model predicted it, the new gain corrects it.
- The stored states are re-expressed with the new gain: q_new = p^-(k+1) - L_new e^(k+1) =
  q_old + (L_old - L_new) e^(k+1). The next step forms p^(k+1) = q_new + L_new e(k+1) =
  p^-(k+1) + L_new (e(k+1) - e^(k+1)): the old design would have given
  p^-(k+1) + L_old (e(k+1) - e^(k+1)). The estimate mu^ is therefore continuous up to
  C_d (L_new - L_old) times the innovation e(k+1) - e^(k+1), which is zero in a learned
  steady state without noise.
- The ``exact`` variant (see :class:`controllers.design.NMSSDesign`) reconstructs the past
  intermediate controls from the current estimate, u_act(k-i) + C_d A_d^-i p^(k): its row on
  p^ is g = sum_i Ku_i C_d A_d^-i, block h g_h = sum_i Ku_i [cos(i w_h), sin(i w_h)] with Ku
  the state-feedback gains on the past inputs (the same in every design: the LQR is on the
  plant's (A_m, B_m) alone). The new design rotates the estimate back at the new frequency
  over samples that happened at the old one, so the command at the switch sample moves by
  -(g_new - g_old) p^(k+1), at most sum_h r_h |g_new,h - g_old,h| <= sum_h r_h |dw_h| sum_i
  i |Ku_i| (dw_h = w_h,new - w_h,old), and by less over the m - 2 samples after it, as the
  samples of the old period leave the history. Its measurement row
  H = C_d sum_i b_i A_d^(1-i) likewise misreads the disturbance history for those samples,
  by at most sum_h r_h |dw_h| sum_i (i - 1) |b_i|: a small innovation the observer then
  corrects. On the gantry's X axis (|Ku_i| at most 0.014), after learning a disturbance of
  DC and 10 harmonics (2.3 V in all), a 3 % change moves the command by 5.1e-5 V (the bound:
  3.1e-4 V), against a swing of 2.7 V over the cycle and changes of up to 0.25 V from one
  sample to the next (tests/test_controllers/test_variable_period.py). Removing this error
  would take m - 1 transition kernels per switch, with the rows of the mixed powers
  A_old^-(i-j) A_new^-j of the samples j < i since it; not done. The ``paper`` variant has
  no such row (its history stores u~(k-i) itself) and switches without it.

Costs
-----
Measured on the gantry's X axis (7th order, DC and 10 harmonics, nd = 21, ``exact``), on
the development machine (2 cores shared with other work, Python 3.11), best of repeats:

==============================================  ===============================
operation                                       time
==============================================  ===============================
one step                                        5-6 us, as the fixed-period
                                                controller's (the same kernel)
``set_period``, the same value again            0.16 us
``set_period``, another value in the same cell  0.6-1 us
switch to a cached grid point (map the state)   10 us
switch to a new grid point                      13-14 ms (median; up to 30 ms on
                                                a loaded machine): design
                                                10.5 ms, kernel build 3.2 ms,
                                                loop check 1.2 ms
==============================================  ===============================

The per-step cost is the kernel's: between switches this controller steps with the generated
kernel of the grid point's :class:`controllers.nmss.NMSSRepetitiveController` through
:meth:`controllers.base.LinearController.step`, as the fixed-period controller does, and a
closed loop with it fuses like theirs (:func:`controllers.simulation.simulate_loop`).

Re-design on a grid rather than gain scheduling
-----------------------------------------------
Interpolating the observer gain between designs of neighbouring periods gives no design for
the period in between: the observer poles eig(A_d(N) - L H(N)) of an interpolated L are
nobody's choice and their stability is not guaranteed, and the ``exact`` variant's rows H
and g depend on A_d(N) through its powers, so they would have to be interpolated too, or
recomputed each period. The kernel inlines its coefficients: a gain that varies
continuously would need either a kernel per period (a re-design's cost, without the design)
or a generic matrix step at several times the per-step cost. A design per grid point is the
LQR design the fixed-period controller has, exactly, at a frequency error the quantum bounds;
its cost is paid once per grid point, and a belt whose speed stays within a range visits a
bounded number of them (+-3 % at q = 1e-3: 60).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from numbers import Integral, Real
from typing import NamedTuple

from .base import Internals, Limits, LinearController, Snapshot
from .design import VARIANTS, NMSSDesign, Weights
from .errors import ConfigurationError, ModelError
from .factory import nmss_controller
from .internal_model import InternalModel
from .nmss import NMSSRepetitiveController
from .plant import DiscretePlant

__all__ = ["PeriodCacheInfo", "VariablePeriodNMSS"]

# The longest period a variable-period controller takes (samples per cycle).
MAX_PERIOD_SAMPLES = 1e6


class PeriodCacheInfo(NamedTuple):
    """Counts of :attr:`VariablePeriodNMSS.cache_info`.

    Attributes
    ----------
    hits : int
        Switches to a grid point whose design was cached.
    misses : int
        Designs made (the nominal one included).
    maxsize : int
        Most grid points kept.
    currsize : int
        Grid points cached now.
    """

    hits: int
    misses: int
    maxsize: int
    currsize: int


class VariablePeriodNMSS(LinearController):
    """NMSS repetitive controller whose internal model follows the cycle period.

    The periodic modes are DC (optionally) and the harmonics h of a cycle of N samples,
    w_h = 2 pi h / N rad/sample, in the modal realization; N starts at ``nominal_period`` and
    is changed by :meth:`set_period`, which switches to the design of N's grid point and
    carries the state over (see :mod:`controllers.variable_period`).

    Parameters
    ----------
    plant : DiscretePlant
        The design model, eq. (1).
    nominal_period : float
        N0, samples per cycle at the start (need not be whole); more than twice the highest
        harmonic. The grid is N0 (1 + quantum)^j.
    harmonics : sequence of int
        Harmonic numbers h >= 1 of the cycle, distinct, at least one.
    dc : bool
        Include the DC mode.
    weights : Weights
        LQR weights of :func:`controllers.design.design_nmss`.
    variant : {"exact", "paper"}
        Realization, as for :class:`controllers.nmss.NMSSRepetitiveController`.
    realization : {"modal"}
        Internal-model realization; only the modal one, whose state keeps each mode's
        amplitude and phase under a change of frequency, is supported.
    limits : Limits
        Actuator limits.
    on_nonfinite : {"raise", "hold"}
        Policy on a non-finite measurement, as for
        :class:`controllers.base.LinearController`.
    anti_windup : bool
        Drive the observer with the applied command (the paper's step 4).
    quantum : float
        Relative spacing q of the period grid, 0 < q <= 0.1.
    max_cached : int
        Most grid points whose design and kernel are kept (least recently used dropped).
    allow_unstable : bool
        Accept a grid point whose loop, closed around ``plant``, is not asymptotically
        stable (otherwise :class:`controllers.errors.UnstableLoopError`).

    Raises
    ------
    ConfigurationError
        A parameter of the wrong type, or out of its range.
    ModelError
        ``nominal_period`` not above twice the highest harmonic.
    DesignError
        The nominal design fails (:func:`controllers.design.design_nmss`), or its loop is
        unstable (:class:`controllers.errors.UnstableLoopError`).

    Attributes
    ----------
    design : NMSSDesign
        The design of the period in use.
    analysis : controllers.analysis.LoopAnalysis
        Its loop around ``plant``.
    """

    def __init__(
        self,
        plant: DiscretePlant,
        nominal_period: float,
        harmonics: Sequence[int],
        *,
        dc: bool = True,
        weights: Weights = Weights(),
        variant: str = "exact",
        realization: str = "modal",
        limits: Limits = Limits(),
        on_nonfinite: str = "raise",
        anti_windup: bool = True,
        quantum: float = 1e-3,
        max_cached: int = 64,
        allow_unstable: bool = False,
    ) -> None:
        if not isinstance(plant, DiscretePlant):
            raise ConfigurationError(f"plant must be a DiscretePlant; got {plant!r}")
        if not isinstance(weights, Weights):
            raise ConfigurationError(f"weights must be a Weights; got {weights!r}")
        if not isinstance(variant, str) or variant not in VARIANTS:
            raise ConfigurationError(
                f"variant {variant!r} is unknown; known: {', '.join(VARIANTS)}"
            )
        if realization != "modal":
            raise ConfigurationError(
                f"realization must be 'modal'; got {realization!r}: only the modal form keeps "
                "each mode's amplitude and phase in its state when the period changes"
            )
        for name, flag in (
            ("dc", dc),
            ("anti_windup", anti_windup),
            ("allow_unstable", allow_unstable),
        ):
            if not isinstance(flag, bool):
                raise ConfigurationError(f"{name} must be a bool; got {flag!r}")
        self._harmonics = _checked_harmonics(harmonics)
        self._shortest = 2 * max(self._harmonics)
        self._nominal = self._checked_period("nominal_period", nominal_period)
        q = _real("quantum", quantum)
        if not 0.0 < q <= 0.1:
            raise ConfigurationError(
                f"quantum must satisfy 0 < quantum <= 0.1 (relative spacing of the period "
                f"grid); got quantum = {q}"
            )
        if isinstance(max_cached, bool) or not isinstance(max_cached, Integral):
            raise ConfigurationError(f"max_cached must be a whole number; got {max_cached!r}")
        if max_cached < 1:
            raise ConfigurationError(
                f"max_cached must be at least 1; got max_cached = {max_cached}"
            )
        self._quantum, self._log_step, self._max_cached = q, math.log1p(q), int(max_cached)
        self._plant, self._weights, self._variant, self._dc = plant, weights, variant, dc
        self._anti_windup, self._allow_unstable = anti_windup, allow_unstable
        self._limits_given, self._policy_given = limits, on_nonfinite
        self._cache: OrderedDict[int, NMSSRepetitiveController] = OrderedDict()
        self._hits = self._misses = 0
        first = self._controller_at(0)  # checks limits and on_nonfinite as the fixed one does
        self._adopt(first, 0)
        self._size = first.state_size
        self._nd = first.design.A_d.shape[0]
        self.dt = first.dt
        self.limits = first.limits
        self.saturation_lower, self.saturation_upper = first.limits.lower, first.limits.upper
        self.on_nonfinite = first.on_nonfinite
        self.reset()

    # -- the period -----------------------------------------------------------------------

    def set_period(self, samples: float) -> None:
        """Use the period ``samples`` (samples per cycle) from the next step on.

        The period is rounded to the grid N0 (1 + quantum)^j. If it rounds to the grid point
        in use, nothing changes. Otherwise the controller switches to that grid point's
        design (made on first use, then cached) and maps its state: the plant history kept,
        each mode's amplitude and phase kept, the observer's states re-expressed for the new
        gain (see :mod:`controllers.variable_period`).

        Parameters
        ----------
        samples : float
            Samples per cycle, finite, more than twice the highest harmonic (every harmonic
            below Nyquist). A bool or a string is refused.

        Raises
        ------
        ConfigurationError
            ``samples`` is not a real number, or not finite.
        ModelError
            ``samples``, or the grid point it rounds to, is not above twice the highest
            harmonic.
        DesignError
            The design of the new grid point fails, or its loop is unstable
            (:class:`controllers.errors.UnstableLoopError`). In every case the controller is
            left as it was.
        """
        if samples.__class__ is float and samples == self._requested:
            return  # the simulator's every-period call with an unchanged period
        period = self._checked_period("period", samples)
        j = round(math.log(period / self._nominal) / self._log_step)
        if j != self._j:
            self._switch(self._controller_at(j), j)
        self._requested = period

    @property
    def period(self) -> float:
        """The period in use, samples per cycle: the grid point the last request rounded to."""
        return self._period

    @property
    def nominal_period(self) -> float:
        """N0, the period at construction (grid point 0)."""
        return self._nominal

    @property
    def quantum(self) -> float:
        """The grid's relative spacing q."""
        return self._quantum

    @property
    def grid_index(self) -> int:
        """j of the period in use, N0 (1 + q)^j."""
        return self._j

    @property
    def harmonics(self) -> tuple[int, ...]:
        """The harmonic numbers of the internal model."""
        return self._harmonics

    @property
    def variant(self) -> str:
        """The realization, ``exact`` or ``paper``."""
        return self._variant

    @property
    def anti_windup(self) -> bool:
        """Whether the observer is driven by the applied command (the paper's step 4)."""
        return self._anti_windup

    @property
    def cached_periods(self) -> tuple[float, ...]:
        """The grid periods whose design is cached, in increasing order."""
        return tuple(self.grid_period(j) for j in sorted(self._cache))

    @property
    def cache_info(self) -> PeriodCacheInfo:
        """Design-cache hits and misses, its bound and its size."""
        return PeriodCacheInfo(self._hits, self._misses, self._max_cached, len(self._cache))

    def grid_period(self, j: int) -> float:
        """The period N0 (1 + q)^j of grid point ``j``."""
        if isinstance(j, bool) or not isinstance(j, Integral):
            raise ConfigurationError(f"grid index must be a whole number; got {j!r}")
        try:
            return self._nominal * (1.0 + self._quantum) ** int(j)
        except OverflowError:
            raise ConfigurationError(
                f"grid index {j} gives no finite period (N0 = {self._nominal}, quantum "
                f"{self._quantum})"
            ) from None

    # -- state ----------------------------------------------------------------------------

    def reset(self) -> None:
        """All past errors, inputs and estimates zero, and the nominal period in use again:
        a reset controller is the one constructed (its cache of designs kept), whatever
        periods an earlier run gave it."""
        if self._j != 0:
            self._adopt(self._controller_at(0), 0)
        super().reset()

    def snapshot(self) -> Snapshot:
        """The state, the last signals and the grid point in use."""
        return Snapshot(self._owner(), (*self._s, *self._internals, self._j))

    def restore(self, snapshot: Snapshot) -> None:
        """Return to a :meth:`snapshot` of this controller, its period included (the state is
        restored as it was, in its own grid point's coordinates: no mapping).

        Raises
        ------
        ConfigurationError
            A snapshot of another controller or malformed; the controller is as it was.
        """
        if not isinstance(snapshot, Snapshot) or snapshot.owner != self._owner():
            self._unpacked(snapshot)  # raises, naming what it got
        values = snapshot.values
        if not isinstance(values, tuple) or not values:
            raise ConfigurationError(
                f"snapshot values must be a tuple of {self._size} states, "
                f"{len(Internals._fields)} internals and the grid index; got {values!r}"
            )
        *values, j = values
        if isinstance(j, bool) or not isinstance(j, Integral):
            raise ConfigurationError(f"snapshot grid index must be a whole number; got {j!r}")
        s, internals = self._unpacked(Snapshot(snapshot.owner, tuple(values)))
        if j != self._j:
            self._adopt(self._controller_at(int(j)), int(j))
        self._s, self._internals = s, internals

    # -- internals ------------------------------------------------------------------------

    def _checked_period(self, name: str, samples) -> float:
        period = _real(name, samples)
        if not period > self._shortest:
            raise ModelError(
                f"{name} must exceed twice the highest harmonic, {self._shortest} samples, so "
                f"that harmonic {self._shortest // 2} is below Nyquist; got {name} = {period}"
            )
        if period > MAX_PERIOD_SAMPLES:
            raise ModelError(
                f"{name} must be at most {MAX_PERIOD_SAMPLES:g} samples (longer, the harmonics' "
                f"frequencies cannot be told from DC in double precision); got {name} = {period:g}"
            )
        return period

    def _controller_at(self, j: int) -> NMSSRepetitiveController:
        """The controller of grid point j, from the cache or designed (and cached)."""
        found = self._cache.get(j)
        if found is not None:
            self._cache.move_to_end(j)
            self._hits += 1
            return found
        period = self.grid_period(j)
        if not period > self._shortest:
            raise ModelError(
                f"the period rounds to the grid point {period!r} samples (quantum "
                f"{self._quantum}), not above twice the highest harmonic, {self._shortest} "
                "samples"
            )
        model = InternalModel(
            dc=self._dc,
            frequencies=tuple(2.0 * math.pi * h / period for h in self._harmonics),
            realization="modal",
        )
        made = nmss_controller(
            self._plant,
            model,
            weights=self._weights,
            variant=self._variant,
            limits=self._limits_given,
            on_nonfinite=self._policy_given,
            anti_windup=self._anti_windup,
            allow_unstable=self._allow_unstable,
            # K depends on the plant and weights alone: the first design's, solved once.
            state_feedback=getattr(self, "_first_design", None),
        )
        if not hasattr(self, "_first_design"):
            self._first_design = made.design
        self._misses += 1
        self._cache[j] = made
        while len(self._cache) > self._max_cached:
            self._cache.popitem(last=False)
        return made

    def _adopt(self, controller: NMSSRepetitiveController, j: int) -> None:
        """Step with ``controller``'s design and kernel from now on (the state untouched)."""
        self.design: NMSSDesign = controller.design
        self.analysis = controller.analysis
        self.kernel_spec = controller.kernel_spec
        self.kernel_source = controller.kernel_source
        self._kernel = controller.kernel
        self._j = j
        self._period = self._requested = self.grid_period(j)

    def _switch(self, controller: NMSSRepetitiveController, j: int) -> None:
        """Adopt ``controller`` and map the observer's states: q_new = q_old + (L_old -
        L_new) e^(k+1), which keeps the a priori estimate p^-(k+1) (module docstring)."""
        old = self.design.implemented_gain[:, 0].tolist()
        new = controller.design.implemented_gain[:, 0].tolist()
        pred = self._internals.predicted_error
        base = self._size - self._nd
        history, q = self._s[:base], self._s[base:]
        mapped = [qi + li * pred - ni * pred for qi, li, ni in zip(q, old, new, strict=True)]
        self._adopt(controller, j)
        self._s = history + mapped


def _real(name: str, value) -> float:
    """``value`` as a float if it is a finite real number; a bool, a string or any other type
    is refused (:class:`ConfigurationError` naming it)."""
    if value.__class__ is float:  # the common case, without the abstract-class checks
        if value - value == 0.0:
            return value
    elif isinstance(value, bool) or not isinstance(value, Real):
        raise ConfigurationError(f"{name} must be a real number; got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ConfigurationError(f"{name} must be finite; got {name} = {x}")
    return x


def _checked_harmonics(harmonics) -> tuple[int, ...]:
    if isinstance(harmonics, str | bytes) or not isinstance(harmonics, Sequence):
        raise ConfigurationError(
            f"harmonics must be a sequence of whole numbers; got {harmonics!r}"
        )
    out = []
    for h in harmonics:
        if isinstance(h, bool) or not isinstance(h, Integral):
            raise ConfigurationError(f"harmonics must be whole numbers; got harmonic {h!r}")
        if h < 1:
            raise ConfigurationError(f"harmonics must be >= 1; got harmonic {h}")
        out.append(int(h))
    if not out:
        raise ConfigurationError(
            "harmonics must hold at least one harmonic: without one the period plays no part"
        )
    if len(set(out)) != len(out):
        raise ConfigurationError(f"harmonics must not repeat; got {out}")
    return tuple(out)
