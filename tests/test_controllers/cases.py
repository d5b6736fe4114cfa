"""Models the controller tests share: the paper's case studies (sources in the names)."""

from controllers import DiscretePlant, InternalModel, Limits

# Paper sec. 5.
CS2 = DiscretePlant(a=(-1.9, 1.15, -0.225), b=(1.0, -0.4, 0.03), dt=1.0)
CS2_DC = InternalModel(dc=True)
CS2_LIMITS = Limits(-2.5, 2.5)

# Paper sec. 4.1, b as printed (mm per volt).
CS1_MM = DiscretePlant(
    a=(-1.5314, 0.9717, -0.3821, -0.0056, -0.0557, 0.0036, -0.0005),
    b=(0.5174, -0.0108, 0.2863, 0.1053, -0.0816, 0.0081, -0.0006),
    dt=0.01,
)
CS1_M = DiscretePlant(a=CS1_MM.a, b=tuple(x * 1e-3 for x in CS1_MM.b), dt=0.01)
# Paper sec. 4.3: D = (1 - q^-1)(1 - 2 cos(2 pi / 200) q^-1 + q^-2).
CS1_D = InternalModel(period=200, harmonics=(1,), dc=True)
