"""Shared test settings: a headless matplotlib backend and a bounded hypothesis profile."""

import os

import matplotlib
from hypothesis import HealthCheck, settings

matplotlib.use("Agg")  # in this process only: notebook kernels keep their inline backend

settings.register_profile(
    "ci", max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def local_ray():
    """A local Ray for the tests of the Ray worker mode and engine (skipped where Ray is not installed)."""
    ray = pytest.importorskip("ray", reason="Ray is the optional [cluster] extra")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False,
             object_store_memory=100 * 2**20)
    yield
    ray.shutdown()
