"""The MJCF models of the gantry rig, shipped inside the package as ``gantry_sim.mjcf``
(see models/README.md; pyproject.toml maps this folder into the package)."""
