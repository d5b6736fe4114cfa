"""Identification of the simulated axes as on the rig: linearization of the MJCF
(:mod:`.linearize`), sine-stream frequency-response tests (:mod:`.sine_test`), transfer-function
fits (:mod:`.fit`) and the identified models' files, shipped in ``identified/`` (:mod:`.store`);
the MJCF's axes fitted to the rig's published models: the lumped axes (:mod:`.axis_mechanics`),
their fits (:mod:`.mechanics_fit`) and ``gantry-servo.xml`` written from the figures
(:mod:`.servo_mjcf`). Import the submodules; this package imports nothing on its own, so that
reading a model file does not load MuJoCo."""
