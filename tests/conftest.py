"""Test configuration: property-based tests are derandomized and keep no example database, so
that every run, here or in CI, tests the same examples."""

from hypothesis import HealthCheck, settings

settings.register_profile(
    "project",
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("project")
