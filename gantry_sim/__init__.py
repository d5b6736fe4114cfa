"""The simulated gantry rig, its case studies and the ``gantry-sim`` command line."""
