"""The fleet's closest-approach verdict (validation/fleet_verdict.py): against a brute-force minimum."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.validation.fleet_verdict import closest_approach, format_approach

tracks = st.lists(st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(0, 2)), min_size=1, max_size=30)


@settings(max_examples=100, deadline=None)
@given(tracks, tracks, st.floats(0, 0.5))
def test_closest_approach_on_a_shared_clock_is_the_minimum_over_common_instants(
    pa: list[tuple[float, float, float]], pb: list[tuple[float, float, float]], clearance: float
) -> None:
    ta = np.arange(len(pa)) * 0.01
    tb = np.arange(len(pb)) * 0.01
    x = closest_approach("a", ta, pa, "b", tb, pb, clearance)
    n = min(len(pa), len(pb))
    d = np.abs(np.asarray(pa[:n]) - np.asarray(pb[:n]))
    assert x.samples == n
    assert x.distance_inf == pytest.approx(float(d.max(axis=1).min()), abs=1e-12)
    assert x.distance == pytest.approx(float(np.linalg.norm(np.asarray(pa[:n]) - pb[:n], axis=1).min()), abs=1e-12)
    assert x.apart == (x.distance_inf >= clearance)
    assert ("apart" if x.apart else "TOO CLOSE") in format_approach(x)


def test_closest_approach_without_common_instants_and_bad_tracks() -> None:
    x = closest_approach("a", [0.0, 1.0], [[0, 0, 0]] * 2, "b", [2.0, 3.0], [[0, 0, 0]] * 2)
    assert x.samples == 0 and not x.apart and "never recorded" in format_approach(x)
    with pytest.raises(ParameterError, match="a.odom"):
        closest_approach("a", [0.0, float("nan")], [[0, 0, 0]] * 2, "b", [0.0], [[0, 0, 0]])
    with pytest.raises(ParameterError, match="b.odom"):
        closest_approach("a", [0.0], [[0, 0, 0]], "b", [0.0, 1.0], [[0, 0, 0]])
