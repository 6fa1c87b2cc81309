"""sim_node with a roster: every vehicle of the roster simulated in this one node, on one /clock.

``sim_node --ros-args -p roster:=lab_pair`` (a roster file or a shipped roster name,
:mod:`quadsafe_ros.files.roster`) runs one :class:`~sim_node.node.SimNode` per vehicle, each
seeing a node of its own in ``/<vehicle>`` (:class:`~quadsafe_ros.transport.vehicle_view.VehicleView`:
topics ``/cf2/pose``, ``/cf2/odom``, ...; parameters ``cf2.seed`` defaulting to the node's
``seed`` plus the vehicle's index, so that no two draw the same noise; scenario ``ROSTER#cf2``),
while this node owns the one sim clock:

- ``/clock`` is published here, once per pose period, before the vehicles' poses of that
  instant (two sims each publishing /clock would make time jump for every node);
- the vehicles step together, a pose period at a time, so their pose instants coincide (a
  vehicle placed later starts on the fleet's grid: its stamps are fleet time);
- lockstep (``lockstep``, ``real_time_factor`` 0): the clock advances once every engaged
  vehicle (one whose commands flow) has the command answering its last pose; a vehicle
  still waiting for its trajectory or its first command just follows. A vehicle without its
  answer for ``lockstep_timeout_s`` runs free until commands come back (as one sim does),
  so one stopped controller does not freeze the others. Paced (``real_time_factor`` > 0):
  the clock follows wall time, waiting for answers in the same way.

``publish_clock``, ``lockstep``, ``real_time_factor`` and ``lockstep_timeout_s`` are the
fleet's (one value for the clock; ``publish_clock`` defaults to true here). Every vehicle
must have the same pose and physics rates (one grid). No math of its own: the vehicles are
SimNodes, the stepping is theirs; this module only decides when all step.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.files.roster import load_roster, resolve_roster, roster_reference
from quadsafe_ros.transport import Node, messages, qos
from quadsafe_ros.transport.vehicle_view import VehicleView, vehicle_views

__all__ = ["FLEET_PARAMETERS", "FleetSim"]

FLEET_PARAMETERS = ("publish_clock", "lockstep", "real_time_factor", "lockstep_timeout_s")
MAX_CATCH_UP_PERIODS = 10  # pose periods per tick when behind; beyond that the clock re-anchors (logged)
REANCHOR_LOG_S = 10.0  # wall seconds between two "behind wall time" warnings (a loaded machine re-anchors often)
CLOCK_QOS = qos.QosProfile("reliable", "volatile", 1)  # as one sim's /clock (sim_node/node.py)


class _Vehicle(Protocol):
    sim: Any
    pose_period: float
    dt: float

    def lockstep_waiting(self) -> bool: ...
    def fleet_state(self) -> tuple[bool, bool]: ...
    def advance_pose_period(self) -> None: ...


class FleetSim:
    """The roster's vehicles and their one clock (module docstring)."""

    def __init__(self, node: Node, roster: str, make_vehicle: Callable[[VehicleView, FleetSim], _Vehicle]) -> None:
        self.node = node
        path = resolve_roster(roster)
        self.roster = load_roster(path)
        names = self.roster.names
        fixed = {n: {"scenario": roster_reference(str(path), n)} for n in names}
        views = vehicle_views(
            node,
            names,
            shared=FLEET_PARAMETERS,
            shared_defaults={"publish_clock": True},
            fixed=fixed,
            derived={"seed": lambda seed, i: int(seed) + i},  # each vehicle its own noise draws
        )
        self.k = 0  # pose periods since the clock started
        self.pose_period = 0.0  # known once the first vehicle is built (time() is 0 before: k = 0)
        self._clock_started = False
        # before the vehicles: one placed at construction (start_at_trajectory false) starts the clock
        self.pub_clock = node.create_publisher(messages.CLOCK, "/clock", CLOCK_QOS)
        self._anchor_wall, self._anchor_k = time.monotonic(), 0
        self.vehicles: list[_Vehicle] = []
        for view in views:
            v = make_vehicle(view, self)
            if self.vehicles and (
                abs(v.pose_period - self.pose_period) > 1e-12 or abs(v.dt - self.vehicles[0].dt) > 1e-12
            ):
                raise QuadsafeError(
                    f"roster {self.roster.source}: {view.vehicle} has pose period {v.pose_period:g} s / physics step "
                    f"{v.dt:g} s, {names[0]} {self.pose_period:g} s / {self.vehicles[0].dt:g} s: the vehicles of one sim "
                    "share one time grid (set pose_rate and physics_rate alike)"
                )
            self.pose_period = v.pose_period
            self.vehicles.append(v)
        self.publish_clock: bool = node.get_parameter("publish_clock")
        self.lockstep: bool = node.get_parameter("lockstep")
        self.rtf: float = node.get_parameter("real_time_factor")
        if not self.publish_clock:
            raise QuadsafeError(
                "publish_clock: a roster's vehicles fly on the one sim clock this node publishes: set it true"
            )
        self._reanchors, self._reanchor_logged = 0, float("-inf")
        tick = self.vehicles[0].dt / (self.rtf if self.rtf > 0 else 1.0)
        node.create_timer(max(tick, 1e-3), self.on_tick)
        node.logger.info(
            f"roster {self.roster.name} ({Path(path).name}): {len(names)} vehicles ({', '.join(names)}) on one /clock, "
            f"pose period {self.pose_period:g} s, {'lockstep' if self.lockstep else 'free-running'}, "
            f"real-time factor {self.rtf:g}"
        )

    # ---------------------------------------------------------------- the vehicles' side

    def time(self) -> float:
        """Fleet sim time now (a pose instant); a vehicle placed now starts its stamps here."""
        if not self._clock_started:  # the first vehicle placed: time starts now
            self._clock_started = True
            self._anchor_wall, self._anchor_k = time.monotonic(), self.k
            self.pub_clock.publish(messages.clock_msg(self.node, self.k * self.pose_period))
        return self.k * self.pose_period

    def answered(self) -> None:
        """A vehicle got the command answering its pose: step when nobody waits any more (lockstep, as fast as possible)."""
        if self.rtf == 0.0 and not self._anyone_waiting():
            self._advance()

    # ---------------------------------------------------------------- stepping

    def _placed(self) -> list[_Vehicle]:
        return [v for v in self.vehicles if v.sim is not None]

    def _anyone_waiting(self) -> bool:
        return any(v.fleet_state()[0] for v in self._placed())

    def _advance(self) -> None:
        """One pose period for the whole fleet: /clock first, then each placed vehicle steps and publishes."""
        self.k += 1
        self._clock_started = True
        self.pub_clock.publish(messages.clock_msg(self.node, self.k * self.pose_period))
        for v in self._placed():
            v.advance_pose_period()

    def on_tick(self) -> None:
        placed = self._placed()
        if not placed:
            return  # time starts with the first vehicle placed (as one sim's does)
        waiting = [v.lockstep_waiting() for v in placed]  # every vehicle's timeout is looked at
        if any(waiting):
            return
        if self.lockstep and self.rtf == 0.0 and any(v.fleet_state()[1] for v in placed):
            self._advance()  # engaged, nothing awaited (a dropped pose): step on
            return
        pace = self.rtf if self.rtf > 0 else 1.0
        due = int((time.monotonic() - self._anchor_wall) * pace / self.pose_period) - (self.k - self._anchor_k)
        if due > MAX_CATCH_UP_PERIODS:
            self._reanchors += 1
            now = time.monotonic()
            if now - self._reanchor_logged >= REANCHOR_LOG_S:
                self._reanchor_logged = now
                self.node.logger.warning(
                    f"sim clock is {due} pose periods behind wall time: re-anchoring (time runs slower than "
                    f"real_time_factor {self.rtf:g}; {self._reanchors} times so far, logged every {REANCHOR_LOG_S:g} s)"
                )
            self._anchor_wall, self._anchor_k = now, self.k
            due = 1
        for _ in range(max(due, 0)):
            self._advance()
            if self._anyone_waiting():
                break
