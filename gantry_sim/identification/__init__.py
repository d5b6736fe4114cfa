"""Identification of the simulated axes as on the rig: linearization of the MJCF
(:mod:`.linearize`), sine-stream frequency-response tests (:mod:`.sine_test`), transfer-function
fits (:mod:`.fit`) and the identified models' files, shipped in ``identified/`` (:mod:`.store`).
Import the submodules; this package imports nothing on its own, so that reading a model file
does not load MuJoCo."""
