"""The mocap pose filter: every rejection rule, and what an accepted stream guarantees."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.control.pose_filter import (
    REJECT_REASONS,
    AcceptedPose,
    PoseFilter,
    PoseFilterParams,
    RejectedPose,
    select_body,
)
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.frames import Y_UP_TO_ENU

IDENTITY = (0.0, 0.0, 0.0, 1.0)


def judge(
    f: PoseFilter, t: float, p: tuple[float, float, float], q: tuple[float, ...] = IDENTITY
) -> AcceptedPose | RejectedPose:
    return f.judge(t, np.asarray(p, dtype=float), np.asarray(q, dtype=float), "cf1")


def rejected(verdict: AcceptedPose | RejectedPose) -> RejectedPose:
    assert isinstance(verdict, RejectedPose), verdict
    assert verdict.reason in REJECT_REASONS
    return verdict


# ---------------------------------------------------------------------------- body selection


def test_other_bodies_are_rejected_and_the_body_is_picked() -> None:
    picked, rejected = select_body(["wand", "cf1", "cf2"], "cf1", 3.0)
    assert picked == [1]
    assert [(r.reason, r.detail) for r in rejected] == [
        ("other_body", "pose of 'wand'"),
        ("other_body", "pose of 'cf2'"),
    ]


def test_a_frame_without_the_body_is_untracked() -> None:
    picked, rejected = select_body(["wand"], "cf1", 3.25)
    assert picked == []
    assert [r.reason for r in rejected] == ["other_body", "untracked"]
    assert rejected[-1].detail == "frame at 3.250000 s has no pose of 'cf1'"
    assert select_body([], "cf1", 1.0)[1] == [RejectedPose("untracked", "frame at 1.000000 s has no pose of 'cf1'")]


# ---------------------------------------------------------------------------- one pose


@pytest.mark.parametrize(
    ("t", "p", "q"),
    [
        (1.0, (math.nan, 0.0, 1.0), IDENTITY),
        (1.0, (0.0, math.inf, 1.0), IDENTITY),
        (1.0, (0.0, 0.0, 1.0), (0.0, 0.0, math.nan, 1.0)),
        (math.nan, (0.0, 0.0, 1.0), IDENTITY),
        (math.inf, (0.0, 0.0, 1.0), IDENTITY),
    ],
)
def test_non_finite_poses_and_stamps_are_rejected(t: float, p: tuple[float, float, float], q: tuple) -> None:
    f = PoseFilter()
    verdict = rejected(judge(f, t, p, q))
    assert verdict.reason == "non_finite"
    assert "'cf1'" in verdict.detail
    assert isinstance(judge(f, 2.0, (0.0, 0.0, 1.0)), AcceptedPose)  # nothing was remembered


def test_a_non_unit_quaternion_is_rejected_never_normalised() -> None:
    f = PoseFilter(PoseFilterParams(quaternion_tol=1e-3))
    assert rejected(judge(f, 1.0, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.3))).reason == "non_unit_quaternion"
    assert rejected(judge(f, 1.0, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 0.0))).reason == "non_unit_quaternion"
    # Within the tolerance it passes; a looser tolerance lets a worse one through.
    assert isinstance(judge(f, 1.0, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0005)), AcceptedPose)
    assert isinstance(
        judge(PoseFilter(PoseFilterParams(quaternion_tol=0.5)), 1.0, (0, 0, 1), (0, 0, 0, 1.3)), AcceptedPose
    )


def test_accepted_pose_is_in_enu() -> None:
    q = (math.sin(0.25), 0.0, 0.0, math.cos(0.25))  # 0.5 rad about x
    z_up = judge(PoseFilter(), 1.0, (1.0, 1.5, -2.0), q)
    y_up = judge(PoseFilter(PoseFilterParams(up_axis="y_up")), 1.0, (1.0, 1.5, -2.0), q)
    assert isinstance(z_up, AcceptedPose) and isinstance(y_up, AcceptedPose)
    np.testing.assert_allclose(z_up.p, [1.0, 1.5, -2.0])
    np.testing.assert_allclose(y_up.p, [1.0, 2.0, 1.5])  # Y-up (x, y up, z) -> ENU (x, -z, y)
    C = Y_UP_TO_ENU
    np.testing.assert_allclose(y_up.R, C @ z_up.R @ C.T, atol=1e-12)
    assert z_up.reacquired_after is None and z_up.t == 1.0


# ---------------------------------------------------------------------------- the stream


def test_out_of_order_and_repeated_stamps_are_rejected() -> None:
    f = PoseFilter()
    assert isinstance(judge(f, 1.00, (0.0, 0.0, 1.0)), AcceptedPose)
    repeated = rejected(judge(f, 1.00, (0.0, 0.0, 1.0)))
    assert repeated.reason == "out_of_order"
    assert repeated.detail == "stamp 1.000000 s is not after 1.000000 s"
    assert rejected(judge(f, 0.99, (0.0, 0.0, 1.0))).reason == "out_of_order"
    assert isinstance(judge(f, 1.01, (0.0, 0.0, 1.0)), AcceptedPose)


def test_a_teleport_is_rejected_and_does_not_move_the_reference() -> None:
    f = PoseFilter(PoseFilterParams(max_speed=3.0))
    assert isinstance(judge(f, 1.00, (0.0, 0.0, 1.0)), AcceptedPose)
    jump = rejected(judge(f, 1.03, (0.5, 0.0, 1.0)))  # 0.5 m in 30 ms = 16.7 m/s
    assert jump.reason == "teleport"
    assert jump.detail == "16.67 m/s over 30.0 ms > max_speed 3 m/s"
    # Judged against the last *accepted* pose (1.00 s, x = 0): 0.01 m in 40 ms passes.
    assert isinstance(judge(f, 1.04, (0.01, 0.0, 1.0)), AcceptedPose)
    # Just under max_speed is plausible (2.9 m/s).
    assert isinstance(judge(f, 1.14, (0.30, 0.0, 1.0)), AcceptedPose)


def test_a_track_lost_for_long_is_reacquired() -> None:
    f = PoseFilter(PoseFilterParams(max_speed=5.0, reacquire_after=0.2))
    assert isinstance(judge(f, 1.0, (0.0, 0.0, 1.0)), AcceptedPose)
    again = judge(f, 1.4, (3.0, 0.0, 1.0))  # 7.5 m/s, but 0.4 s after the last pose
    assert isinstance(again, AcceptedPose)
    assert again.reacquired_after == pytest.approx(0.4)
    np.testing.assert_allclose(again.p, [3.0, 0.0, 1.0])
    # The new track is the reference now; a jump back right away is a teleport.
    assert rejected(judge(f, 1.41, (0.0, 0.0, 1.0))).reason == "teleport"
    # Within reacquire_after the same jump is a teleport.
    g = PoseFilter(PoseFilterParams(max_speed=5.0, reacquire_after=0.5))
    judge(g, 1.0, (0.0, 0.0, 1.0))
    assert rejected(judge(g, 1.4, (3.0, 0.0, 1.0))).reason == "teleport"


def test_reset_forgets_the_reference() -> None:
    f = PoseFilter()
    judge(f, 5.0, (0.0, 0.0, 1.0))
    f.reset()
    assert isinstance(judge(f, 1.0, (100.0, 0.0, 1.0)), AcceptedPose)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-0.05, 0.2),
            st.floats(-2.0, 2.0),
            st.floats(-2.0, 2.0),
            st.floats(-2.0, 2.0),
        ),
        min_size=1,
        max_size=40,
    )
)
def test_an_accepted_stream_is_ordered_and_plausible(steps: list[tuple[float, float, float, float]]) -> None:
    """Whatever arrives, consecutive accepted poses have increasing stamps and move no faster than
    max_speed, unless the second one re-acquired the track after more than reacquire_after."""
    cfg = PoseFilterParams(max_speed=4.0, reacquire_after=0.1)
    f = PoseFilter(cfg)
    t = 0.0
    accepted: list[AcceptedPose] = []
    for dt, x, y, z in steps:
        t += dt
        verdict = judge(f, t, (x, y, z))
        if isinstance(verdict, AcceptedPose):
            accepted.append(verdict)
        else:
            assert verdict.reason in ("out_of_order", "teleport")
    for a, b in itertools.pairwise(accepted):
        gap = b.t - a.t
        assert gap > 0.0
        speed = float(np.linalg.norm(b.p - a.p)) / gap
        if b.reacquired_after is None:
            assert speed <= cfg.max_speed
        else:
            assert b.reacquired_after == pytest.approx(gap) and gap > cfg.reacquire_after


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"max_speed": 0.0}, "max_speed"),
        ({"max_speed": math.nan}, "max_speed"),
        ({"reacquire_after": -1.0}, "reacquire_after"),
        ({"quaternion_tol": True}, "quaternion_tol"),
        ({"up_axis": "y"}, "up_axis"),
    ],
)
def test_config_is_validated(kwargs: dict, field: str) -> None:
    with pytest.raises(ParameterError, match=field):
        PoseFilterParams(**kwargs)


def test_infinite_max_speed_switches_the_teleport_check_off() -> None:
    f = PoseFilter(PoseFilterParams(max_speed=math.inf))
    judge(f, 1.0, (0.0, 0.0, 1.0))
    assert isinstance(judge(f, 1.001, (100.0, 0.0, 1.0)), AcceptedPose)
