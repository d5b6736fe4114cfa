"""Test configuration: property-based tests are derandomized and keep no example database, so
that every run, here or in CI, tests the same examples; the design cache
(:mod:`gantry_sim.design.cache`) is a temporary directory of the session, so the suite never
reads or writes the user's cache (the variable is inherited by the commands tests start)."""

import os
import shutil
import tempfile

from hypothesis import HealthCheck, settings

settings.register_profile(
    "project",
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("project")

_DESIGN_CACHE = tempfile.mkdtemp(prefix="gantry-rc-tests-design-cache-")
os.environ["GANTRY_CACHE_DIR"] = _DESIGN_CACHE


def pytest_unconfigure(config):
    shutil.rmtree(_DESIGN_CACHE, ignore_errors=True)
