"""``gantry-sim analyze``: the frequency-domain analysis of each axis's loop as implemented.

Each axis's controller is built exactly as ``gantry-sim run`` builds it for the scenario
(:func:`gantry_sim.runs.gantry.plan_gantry` with the ``AXIS=KIND`` overrides, then the
scenario's settings for the axis), or as ``gantry-sim design`` builds it from a model file,
and analysed with :mod:`controllers.analysis` around two plants:

- the model it was designed from (``identified``, or the scenario's ``reference``), and
- for a gantry axis, the MJCF's own linearization of that axis as the loop sees it
  (:func:`gantry_sim.identification.linearize.axis_control_model`: ``mjd_transitionFD``
  over the physics steps of one control period, the drive held, the position read at the
  period's start), with the scenario's viscous friction.

The signs are those of :data:`controllers.analysis.SIGN_CONVENTIONS`; the document's
``conventions`` (:data:`CONVENTIONS`) carries them with the gantry's signals and the
quantities this analysis adds.

- :mod:`.report`: one loop's report (:func:`analyse_loop_report`) on its frequency grid
  (:func:`frequency_grid`);
- :mod:`.sources`: the loops of a gantry scenario, a transfer-function scenario or a model
  file (:func:`analyse_source`);
- :mod:`.document`: ``analysis.json`` and the figures (:func:`write_analysis`).
"""

from . import document, report, sources
from .document import *  # noqa: F403
from .report import *  # noqa: F403
from .sources import *  # noqa: F403

__all__ = [*report.__all__, *sources.__all__, *document.__all__]
