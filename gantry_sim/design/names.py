"""The names of the controller kinds and design models, importable without designing anything
(the command line's help lists them)."""

__all__ = ["KIND_NAMES", "MODELS", "MODEL_KIND_NAMES"]

# Kinds any gantry axis can take (gantry_sim.design.kinds.KINDS builds them).
KIND_NAMES = ("nmss", "nmss-paper", "minimal", "pid", "plugin-rc")
# Kinds for a model of eq. (1) with its own internal model and weights (a model file, a
# transfer-function scenario): the paper's two designs, and the NMSS one's literal realization.
MODEL_KIND_NAMES = ("nmss", "nmss-paper", "minimal")
# What an axis's controller is designed from.
MODELS = ("identified", "reference")
