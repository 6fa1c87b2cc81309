"""Test-suite configuration shared by every test file.

Hypothesis: property tests explore random inputs while developing, but CI must
never fail for a reason that depends on the draw. With CI set (as `.ci/run`
runs), the "ci" profile derandomises the search (a fixed, reproducible set of
examples per test) and drops the per-example deadline (CI machines are shared;
timing is not a property we test).
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci",
    derandomize=True,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", deadline=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci" if os.environ.get("CI") else "dev"))


# Tests across processes on loopback (Cyclone DDS graphs, the CRTP radio peer, the NatNet
# stream) wait for events rather than sleeping, but a shared 2-core CI machine can still
# starve one past a deadline. They get up to two reruns (pytest-rerunfailures); reruns are
# reported in the summary ("R"), so an intermittent real bug stays visible.
_LOOPBACK_MODULES = {"test_crazyflie_link", "test_natnet"}


def pytest_collection_modifyitems(config, items):  # type: ignore[no-untyped-def]
    import pytest

    if not config.pluginmanager.hasplugin("rerunfailures"):
        return
    for item in items:
        if item.get_closest_marker("dds") or item.module.__name__ in _LOOPBACK_MODULES:
            item.add_marker(pytest.mark.flaky(reruns=2, reruns_delay=1))
