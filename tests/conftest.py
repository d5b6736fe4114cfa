"""Test configuration: property-based tests are derandomized and keep no example database, so
that every run, here or in CI, tests the same examples; the design cache
(:mod:`gantry_sim.design.cache`) is a temporary directory of the session, shared by the
session's workers (pytest-xdist), so the suite never reads or writes the user's cache (the
variable is inherited by the commands tests start)."""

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

# The session's cache: made by the main process, which the workers it starts inherit it from
# (the cache is safe for concurrent writers: tests/test_gantry_sim/test_design_cache.py).
_SHARED = "GANTRY_TESTS_DESIGN_CACHE"
_WORKER = bool(os.environ.get("PYTEST_XDIST_WORKER")) and bool(os.environ.get(_SHARED))
_DESIGN_CACHE = (
    os.environ[_SHARED] if _WORKER else tempfile.mkdtemp(prefix="gantry-rc-tests-design-cache-")
)
os.environ[_SHARED] = os.environ["GANTRY_CACHE_DIR"] = _DESIGN_CACHE


def pytest_unconfigure(config):
    if not _WORKER:
        shutil.rmtree(_DESIGN_CACHE, ignore_errors=True)
