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
