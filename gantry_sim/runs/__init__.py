"""Runs of scenarios, as ``gantry-sim run`` does them: the controllers a scenario and its
overrides ask for (:mod:`.overrides`, :mod:`.gantry`), the run, and its summary; gantry
scenarios on the MuJoCo rig (:mod:`.gantry`), transfer-function scenarios on the plant of
eq. (1) (:mod:`.transfer_function`)."""
