"""Judging motion-capture poses before they reach the velocity estimator and the controller.

A mocap stream carries faults a controller must never see: a frame without the vehicle,
another body's pose, NaN/Inf, a quaternion that is not unit norm (a corrupted pose, never
silently normalised), stamps out of order or repeated, and jumps no vehicle can make (a
swapped marker set). Every pose is judged here, in the world frame it is published in
(ENU, after :func:`~quadsafe_ros.geometry.frames.mocap_to_enu`), and either accepted or
rejected with one of :data:`REJECT_REASONS` and a detail line naming the fault:

- ``untracked``: the frame has no pose of the body (:func:`select_body`);
- ``other_body``: a pose of another body in a multi-body frame (:func:`select_body`);
- ``non_finite``: NaN/Inf in the position, the quaternion or the stamp;
- ``non_unit_quaternion``: | ||q|| - 1 | above ``quaternion_tol``;
- ``out_of_order``: a stamp not after the last accepted one;
- ``teleport``: apparent speed since the last accepted pose above ``max_speed``, unless
  that pose is more than ``reacquire_after`` old: then the pose is accepted as a
  re-acquired track (:attr:`AcceptedPose.reacquired_after` says after how long) and the
  caller restarts whatever filters the stream.

Pure: no clock, no logging, no transport; the mocap bridge node wires it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.frames import QUATERNION_TOL, mocap_to_enu
from quadsafe_ros.values import Array, is_number

__all__ = [
    "REJECT_REASONS",
    "UP_AXES",
    "AcceptedPose",
    "PoseFilter",
    "PoseFilterParams",
    "RejectedPose",
    "select_body",
]

REJECT_REASONS = ("untracked", "other_body", "non_finite", "non_unit_quaternion", "out_of_order", "teleport")
UP_AXES = ("z_up", "y_up")


@dataclass(frozen=True)
class PoseFilterParams:
    """Limits of a plausible pose stream, and the source's world frame (``up_axis``)."""

    max_speed: float = 5.0  # m/s: faster apparent motion is a teleport
    reacquire_after: float = 0.5  # s: a pose after this long without one starts a new track
    quaternion_tol: float = QUATERNION_TOL
    up_axis: str = "z_up"  # 'z_up' (ENU) or 'y_up' (Motive's default)

    def __post_init__(self) -> None:
        for name in ("max_speed", "reacquire_after", "quaternion_tol"):
            v = getattr(self, name)
            # +inf is allowed: it switches that check off (a node parameter may say .inf).
            if not (is_number(v) and float(v) > 0.0):
                raise ParameterError(f"pose_filter.{name}", f"must be a number > 0, got {v!r}")
        if self.up_axis not in UP_AXES:
            raise ParameterError("pose_filter.up_axis", f"must be one of {list(UP_AXES)}, got {self.up_axis!r}")


@dataclass(frozen=True)
class AcceptedPose:
    """A pose that passed: stamp t (s), p (3,) and R (3,3) body -> world in ENU."""

    t: float
    p: Array
    R: Array
    reacquired_after: float | None = None  # s since the last accepted pose when the track was re-acquired


@dataclass(frozen=True)
class RejectedPose:
    """A pose that did not pass: ``reason`` one of :data:`REJECT_REASONS`, ``detail`` for the log."""

    reason: str
    detail: str


def select_body(names: Sequence[str], body: str, t: float) -> tuple[list[int], list[RejectedPose]]:
    """The indices of ``body``'s poses in a frame of named poses, and the rejections of the rest.

    One ``other_body`` per pose of another body, then ``untracked`` when the frame (stamped
    ``t``) holds no pose of ``body``.
    """
    picked = [i for i, name in enumerate(names) if name == body]
    rejected = [RejectedPose("other_body", f"pose of {name!r}") for name in names if name != body]
    if not picked:
        rejected.append(RejectedPose("untracked", f"frame at {t:.6f} s has no pose of {body!r}"))
    return picked, rejected


class PoseFilter:
    """The stream's judge: remembers the last accepted pose (see the module docstring)."""

    def __init__(self, config: PoseFilterParams | None = None) -> None:
        self.config = config or PoseFilterParams()
        self._last: tuple[float, Array] | None = None

    def reset(self) -> None:
        """Forget the last accepted pose: the next finite, unit pose is accepted."""
        self._last = None

    def judge(self, t: float, p: ArrayLike, q: ArrayLike, body: str = "") -> AcceptedPose | RejectedPose:
        """Accept or reject the pose of ``body`` stamped ``t``: position p and quaternion q (x, y, z, w)
        in the source's world frame; an accepted pose becomes the reference for the next one."""
        cfg = self.config
        pa, qa = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
        if not (np.all(np.isfinite(pa)) and np.all(np.isfinite(qa)) and np.isfinite(t)):
            return RejectedPose("non_finite", f"NaN/Inf in the pose of {body!r} at {t}")
        try:
            p_enu, R = mocap_to_enu(pa, qa, cfg.up_axis, tol=cfg.quaternion_tol)
        except ParameterError as exc:
            return RejectedPose("non_unit_quaternion", str(exc))
        reacquired_after = None
        if self._last is not None:
            t_last, p_last = self._last
            dt = t - t_last
            if dt <= 0.0:
                return RejectedPose("out_of_order", f"stamp {t:.6f} s is not after {t_last:.6f} s")
            speed = float(np.linalg.norm(p_enu - p_last)) / dt
            if speed > cfg.max_speed:
                if dt <= cfg.reacquire_after:
                    return RejectedPose(
                        "teleport", f"{speed:.2f} m/s over {dt * 1e3:.1f} ms > max_speed {cfg.max_speed:g} m/s"
                    )
                reacquired_after = dt
        self._last = (t, p_enu)
        return AcceptedPose(t, p_enu, R, reacquired_after)
