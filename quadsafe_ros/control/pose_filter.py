"""Judging motion-capture poses before they reach the velocity estimator and the controller.

A mocap stream carries faults a controller must never see: a frame without the vehicle,
another body's pose, NaN/Inf, a quaternion that is not unit norm (a corrupted pose, never
silently normalised), stamps out of order or repeated, and jumps no vehicle can make (a
swapped marker set). Every pose is judged here, in the world frame it is published in
(ENU, after :func:`~quadsafe_ros.geometry.frames.mocap_to_enu` and the configured rigid
transform from the source's frame to the world, ``world_from_source``), and either accepted or
rejected with one of :data:`REJECT_REASONS` and a detail line naming the fault:

- ``untracked``: the frame has no pose of the body (:func:`select_body`);
- ``other_body``: a pose of another body in a multi-body frame (:func:`select_body`);
- ``wrong_frame``: the pose is in another frame than the stream's (``source_frame``, or the
  frame of the first accepted pose when ``source_frame`` is ''): a relabelled or mixed
  stream is never re-interpreted as the world;
- ``position_only``: a finite position with a NaN orientation, how motion_capture_tracking
  reports a body tracked by a single marker; counted apart from faults, never published as a
  pose (the controller needs the attitude), and never a reason to drop the frame's other bodies;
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
from quadsafe_ros.geometry.so3 import rotation_from_quaternion
from quadsafe_ros.values import Array, finite_array, is_number

__all__ = [
    "REJECT_REASONS",
    "UP_AXES",
    "AcceptedPose",
    "PoseFilter",
    "PoseFilterParams",
    "RejectedPose",
    "select_body",
]

REJECT_REASONS = (
    "untracked",
    "other_body",
    "wrong_frame",
    "position_only",
    "non_finite",
    "non_unit_quaternion",
    "out_of_order",
    "teleport",
)
UP_AXES = ("z_up", "y_up")


@dataclass(frozen=True)
class PoseFilterParams:
    """Limits of a plausible pose stream, and the source's world frame (``up_axis``)."""

    max_speed: float = 5.0  # m/s: faster apparent motion is a teleport
    reacquire_after: float = 0.5  # s: a pose after this long without one starts a new track
    quaternion_tol: float = QUATERNION_TOL
    up_axis: str = "z_up"  # 'z_up' (ENU) or 'y_up' (Motive's default)
    # The frame the source's poses are in ('' = whatever the first pose says, then only that).
    source_frame: str = ""
    # Rigid transform world <- source, applied after the up-axis change: translation (m) and
    # quaternion (x, y, z, w). The identity when the mocap's origin is the world's.
    world_from_source_translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    world_from_source_rotation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        for name in ("max_speed", "reacquire_after", "quaternion_tol"):
            v = getattr(self, name)
            # +inf is allowed: it switches that check off (a node parameter may say .inf).
            if not (is_number(v) and float(v) > 0.0):
                raise ParameterError(f"pose_filter.{name}", f"must be a number > 0, got {v!r}")
        if self.up_axis not in UP_AXES:
            raise ParameterError("pose_filter.up_axis", f"must be one of {list(UP_AXES)}, got {self.up_axis!r}")
        if not isinstance(self.source_frame, str):
            raise ParameterError("pose_filter.source_frame", f"must be a string, got {self.source_frame!r}")
        finite_array("pose_filter.world_from_source_translation", self.world_from_source_translation, (3,))
        q = finite_array("pose_filter.world_from_source_rotation", self.world_from_source_rotation, (4,))
        try:
            rotation_from_quaternion(q)
        except ValueError as exc:
            raise ParameterError(
                "pose_filter.world_from_source_rotation", f"{exc} (x, y, z, w) = {q.tolist()}"
            ) from None

    def world_from_source(self) -> tuple[Array, Array]:
        """(t, C): a source position p is p_world = C p + t, a source attitude R is C R."""
        t = np.asarray(self.world_from_source_translation, dtype=float)
        return t, rotation_from_quaternion(np.asarray(self.world_from_source_rotation, dtype=float))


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
        self._offset, self._C = self.config.world_from_source()
        self.frame: str = self.config.source_frame  # the stream's frame once known

    def reset(self) -> None:
        """Forget the last accepted pose: the next finite, unit pose is accepted."""
        self._last = None

    def judge(
        self, t: float, p: ArrayLike, q: ArrayLike, body: str = "", frame: str | None = None
    ) -> AcceptedPose | RejectedPose:
        """Accept or reject the pose of ``body`` stamped ``t``: position p and quaternion q (x, y, z, w)
        in the source's frame ``frame`` (None: the source carries no frame id, as NatNet); an
        accepted pose becomes the reference for the next one."""
        cfg = self.config
        pa, qa = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
        if frame is not None and self.frame and frame != self.frame:
            return RejectedPose("wrong_frame", f"pose of {body!r} in frame {frame!r}, the stream's is {self.frame!r}")
        if np.all(np.isfinite(pa)) and np.isfinite(t) and np.all(np.isnan(qa)):
            return RejectedPose("position_only", f"{body!r} at {t}: position without orientation (NaN quaternion)")
        if not (np.all(np.isfinite(pa)) and np.all(np.isfinite(qa)) and np.isfinite(t)):
            return RejectedPose("non_finite", f"NaN/Inf in the pose of {body!r} at {t}")
        try:
            p_src, R_src = mocap_to_enu(pa, qa, cfg.up_axis, tol=cfg.quaternion_tol)
        except ParameterError as exc:
            return RejectedPose("non_unit_quaternion", str(exc))
        p_enu, R = self._C @ p_src + self._offset, self._C @ R_src
        if frame is not None and not self.frame:
            self.frame = frame  # the first pose names the stream's frame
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
