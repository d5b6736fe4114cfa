"""Which controllers the environment gives the reference's preview (takes_preview): a
feedforward controller, its subclasses and any controller that asks for one the same way; a
subclassed or wrapped feedforward controller runs as the plain one, bit for bit."""

from controllers import Controller
from controllers.feedforward import FeedforwardController
from gantry_sim.design.kinds import build_controller
from gantry_sim.rig.env import GantryEnv, takes_preview
from gantry_sim.rig.mjcf import AXES


class _Subclassed(FeedforwardController):
    """A feedforward controller subclassed as a user would, changing nothing."""


class _Wrapped(Controller):
    """A controller that wraps another and passes the preview on."""

    def __init__(self, inner):
        self.inner, self.dt, self.limits = inner, inner.dt, inner.limits
        self.on_nonfinite = inner.on_nonfinite
        self.preview = inner.preview

    def set_preview(self, future):
        self.inner.set_preview(future)

    def reset(self):
        self.inner.reset()

    def step(self, measurement, reference):
        return self.inner.step(measurement, reference)

    @property
    def internals(self):
        return self.inner.internals

    def track(self, measurement, reference, applied):
        self.inner.track(measurement, reference, applied)

    def snapshot(self):
        return self.inner.snapshot()

    def restore(self, snapshot):
        self.inner.restore(snapshot)


def _commands(x_controller, periods=150):
    controllers = {a: build_controller("nmss", a) for a in AXES}
    controllers["x"] = x_controller
    env = GantryEnv(controllers, seed=0)
    return [env.step().axes["x"].applied for _ in range(periods)]


def _zpetc():
    return build_controller("nmss", "x", feedforward="zpetc")


def test_a_subclassed_or_wrapped_feedforward_controller_gets_the_preview():
    plain = _zpetc()
    assert isinstance(plain, FeedforwardController)
    subclassed = _Subclassed(plain.inner, plain.feedforward)
    wrapped = _Wrapped(_zpetc())
    assert takes_preview(plain) and takes_preview(subclassed) and takes_preview(wrapped)
    reference = _commands(plain)
    assert _commands(subclassed) == reference
    assert _commands(wrapped) == reference
    # Without the preview, the feedforward sees a constant reference: other commands.
    blind = _Wrapped(_zpetc())
    blind.set_preview = None  # not callable: no preview
    assert not takes_preview(blind)
    assert _commands(blind) != reference


def test_a_controller_without_feedforward_takes_no_preview():
    nmss = build_controller("nmss", "x")
    assert not takes_preview(nmss)
    odd = _Wrapped(_zpetc())
    for bad in (True, -1, 2.0, None):
        odd.preview = bad
        assert not takes_preview(odd), bad
