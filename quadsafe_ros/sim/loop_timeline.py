"""The event times of the loop as flown, exact in time: when a pose is taken, a command acts, the firmware ticks.

The sampled-loop simulator (:mod:`quadsafe_ros.sim.sampled_loop`) integrates the plant
from one event to the next under a constant input, so every instant at which something is
measured or an input changes is an integration node: the latency is exact (a command
computed at t_k acts from t_k + latency on, to the nanosecond), never rounded to a step.

Times are kept as integer nanoseconds while they are merged (so that, for example,
0.02 + 3 * 0.01 and 5 * 0.01 are one instant), and each event kind keeps the index of its
own grid (control instant j, pose i, record m, ...), -1 where the kind has no event.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from quadsafe_ros.parameters import LoopParams
from quadsafe_ros.values import Array

__all__: list[str] = []

_NS = 1e9


def grid(rate: float, t_end: float, offset: float = 0.0) -> Array:
    """offset + k / rate for k = 0, 1, ... up to t_end (inclusive to a nanosecond)."""
    if t_end < offset - 0.5 / _NS:
        return np.zeros(0)
    k = np.arange(math.floor((t_end - offset) * rate + 1e-9) + 1)
    return offset + k / rate  # type: ignore[no-any-return]


def _keys(t: Array) -> NDArray[np.int64]:
    return np.round(np.asarray(t) * _NS).astype(np.int64)


@dataclass(frozen=True)
class Timeline:
    """Merged event times ``t`` (E,) and, per kind, the index into that kind's grid (-1: none).

    Offboard: ``control`` (command j computed from the estimate at c_j), ``apply`` (command
    j takes effect), ``pose`` (pose i taken). Onboard: ``setpoint`` (setpoint j arrives at
    the vehicle), ``pose`` (pose i taken), ``arrive`` (pose i reaches the firmware's
    estimator), ``tick`` (firmware tick). Both: ``record`` (record m).
    """

    t: Array
    control_times: Array
    pose_times: Array
    record_times: Array
    control: list[int]
    apply: list[int]
    pose: list[int]
    arrive: list[int]
    setpoint: list[int]
    tick: list[int]
    record: list[int]

    @property
    def events(self) -> int:
        return int(self.t.shape[0])


def build_timeline(loop: LoopParams, t_final: float, record_times: Array) -> Timeline:
    """The events of ``loop`` on [0, t_final]; see the module docstring and :mod:`~quadsafe_ros.sim.sampled_loop`."""
    T = float(t_final)
    L = loop.latency
    control_times = grid(loop.control_rate, T)
    kinds: dict[str, Array] = {"record": record_times}
    if loop.mode == "offboard":
        # Commands that act within [0, T]; the one computed at 0 also acts before 0 + L.
        used = control_times[control_times + L <= T + 0.5 / _NS]
        control_times = used if used.size else control_times[:1]
        kinds["control"] = control_times
        kinds["apply"] = control_times + L
        pose_times = grid(loop.pose_rate, float(control_times[-1]))
    else:
        kinds["setpoint"] = control_times + L
        pose_times = grid(loop.pose_rate, T - L)
        kinds["arrive"] = pose_times + L
        kinds["tick"] = grid(loop.firmware_rate, T)
    kinds["pose"] = pose_times
    all_keys = np.unique(np.concatenate([_keys(v) for v in kinds.values()] + [_keys(np.array([0.0, T]))]))
    all_keys = all_keys[(all_keys >= 0) & (all_keys <= _keys(np.array([T]))[0])]
    index: dict[str, list[int]] = {}
    for name in ("control", "apply", "pose", "arrive", "setpoint", "tick", "record"):
        out = np.full(all_keys.shape[0], -1, dtype=np.int64)
        if name in kinds:
            keys = _keys(kinds[name])
            inside = (keys >= 0) & (keys <= all_keys[-1])
            out[np.searchsorted(all_keys, keys[inside])] = np.flatnonzero(inside)
        index[name] = out.tolist()
    return Timeline(
        t=all_keys / _NS,
        control_times=control_times,
        pose_times=pose_times,
        record_times=record_times,
        **index,
    )
