"""The Crazyflie radio link: cflib, three command modes, and the flight supervisor in the path.

Modes (``mode``):

- ``onboard`` (default, stock firmware): on the first certified trajectory the certified
  gains are written into the firmware's Lee controller (``ctrlLee``, converted by
  :mod:`quadsafe_ros.crazyflie.firmware_gains`, read back and checked) and ``stabilizer.controller`` is set
  to 5; then full-state setpoints from differential flatness
  (:mod:`quadsafe_ros.crazyflie.setpoint_packing`) stream at ``rate_hz`` (100 Hz) with cflib's
  ``Commander.send_full_state_setpoint``. The mocap pose goes to the Crazyflie's
  estimator with ``Extpos.send_extpose`` as Crazyswarm2 does.
- ``pwm`` (modified firmware only, refuses to start without ``i_have_modified_firmware``):
  the controller node's motor command (``cmd_pwm``, M1..M4) is sent as the firmware's
  legacy power-distribution input (thrust and x-frame roll/pitch/yaw in PWM units, thesis
  5.3.3: ``motor_mixing.LEGACY_MIX``) in a generic-commander packet of type
  ``pwm_packet_type``: ``<BHhhh`` = (type, thrust, roll, pitch, yaw). Stock firmware has no
  such packet; the firmware must decode it and feed ``powerDistributionLegacy``.
- ``motor_power_set`` (bench tests only, refuses to start without ``bench_test``): the
  motor command goes through the ``motorPowerSet`` parameters (enable, m1..m4; about 15 ms
  per write, so ``motor_power_rate_hz`` 10 Hz), every motor capped so that the collective
  thrust stays below ``bench_thrust_fraction`` of the weight; a lift of more than
  ``bench_max_lift_m`` seen by the mocap stops the motors.

Arming and failsafes use the project's one state machine,
:class:`quadsafe_ros.control.supervisor.Supervisor`:

- WAITING: nothing is sent (motors stay off) until a certified trajectory is known **and**
  the controller node reports ARMED or TRACKING, i.e. its certified-initial-state gate
  (4.62) is in charge;
- ARMED: ``onboard``/``pwm`` fly a smooth rest-to-rest approach (``Polynomial.rest_to_rest``,
  C^4) from the pose at arming to p_d(0) as full-state setpoints, and hover there;
  ``motor_power_set`` forwards the (capped) command;
- TRACKING: from the controller's report ``stamp - trajectory_time`` on, trajectory time
  runs on this node's clock (same ROS clock);
- FAILSAFE (latched), on: stale mocap (no pose for ``pose_timeout_s``), a persistent stream
  of monitor VIOLATIONs (``failsafe_on_violation``; a single one is ignored and counted:
  :meth:`CrazyflieLink.on_monitor_status`), the controller reporting FAILSAFE / WAITING /
  READY, ABORTING / LANDED (the operator's abort: the action below), EMERGENCY (the
  operator's emergency: stop setpoints at once, whatever ``failsafe_action`` says) or
  falling silent (``status_timeout_s``), a stale motor command (pwm modes,
  ``command_timeout_s``), cflib's ``connection_lost``, radio silence (no packet from the
  vehicle for ``link_timeout_s``), radio link quality below ``link_quality_min``, a
  setpoint that cannot be packed, and shutdown (Ctrl-C / SIGTERM). The action
  (``failsafe_action``): ``land`` = ``notify_setpoint_stop`` then the high-level
  commander's ``land`` to ``land_height`` over ``land_duration_s``, then a stop setpoint
  (motors off); ``stop`` = stop setpoints (motors off at once: the vehicle falls). In
  ``motor_power_set`` the action is always motors off. With the radio lost nothing can be
  sent: the firmware's own watchdog levels the vehicle after 0.5 s without setpoints and
  stops the motors after 2 s (crazyflie-firmware supervisor).

Threads: cflib calls back from its own threads; those callbacks only store a value. All
decisions happen in :meth:`CrazyflieLink.step`, called by the node's timer.
"""

from __future__ import annotations

import contextlib
import math
import queue
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.supervisor import FlightMode, Supervisor, SupervisorParams
from quadsafe_ros.control.violation_claims import ViolationClaims
from quadsafe_ros.crazyflie.firmware_gains import LEE_CONTROLLER, lee_firmware_gains
from quadsafe_ros.crazyflie.pwm_packet import legacy_pwm_packet
from quadsafe_ros.crazyflie.setpoint_packing import FullStateSetpoint, full_state_setpoint
from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.geometry.so3 import euler_zyx_from_rotation, rotation_from_quaternion
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory
from quadsafe_ros.trajectories.reference import Polynomial

__all__ = ["MODES", "FAILSAFE_ACTIONS", "LinkParams", "LinkError", "Radio", "CflibRadio", "CrazyflieLink"]

MODES = ("onboard", "pwm", "motor_power_set")
FAILSAFE_ACTIONS = ("land", "stop")
_SMOOTHSTEP9_PEAK = 315.0 / 128.0  # max of S'(x) for the degree-9 smoothstep (at x = 1/2)


class LinkError(QuadsafeError):
    """The Crazyflie link could not be set up (no connection, a firmware without what a mode needs)."""


@dataclass(frozen=True)
class LinkParams:
    """Parameters of the link (the node declares each with this default)."""

    uri: str = "radio://0/80/2M/E7E7E7E7E7"
    mode: str = "onboard"
    rate_hz: float = 100.0
    pose_timeout_s: float = 0.2
    status_timeout_s: float = 0.5
    command_timeout_s: float = 0.1
    link_timeout_s: float = 0.5
    link_quality_min: float = 0.0
    failsafe_action: str = "land"
    land_height: float = 0.0
    land_duration_s: float = 2.5
    failsafe_on_violation: bool = True
    forward_pose: bool = True
    approach_speed: float = 0.25
    approach_min_s: float = 3.0
    position_error_limit: float = 100.0
    velocity_error_limit: float = 100.0
    i_have_modified_firmware: bool = False
    pwm_packet_type: int = 0xF0
    bench_test: bool = False
    bench_thrust_fraction: float = 0.5
    bench_max_lift_m: float = 0.05
    motor_power_rate_hz: float = 10.0
    connect_timeout_s: float = 20.0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ParameterError("mode", f"must be one of {list(MODES)}, got {self.mode!r}")
        if self.failsafe_action not in FAILSAFE_ACTIONS:
            raise ParameterError(
                "failsafe_action", f"must be one of {list(FAILSAFE_ACTIONS)}, got {self.failsafe_action!r}"
            )
        for name in (
            "rate_hz",
            "pose_timeout_s",
            "status_timeout_s",
            "command_timeout_s",
            "link_timeout_s",
            "land_duration_s",
            "approach_speed",
            "approach_min_s",
            "position_error_limit",
            "velocity_error_limit",
            "bench_max_lift_m",
            "motor_power_rate_hz",
            "connect_timeout_s",
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0):
                raise ParameterError(name, f"must be a finite number > 0, got {v!r}")
        if not (0.0 <= self.link_quality_min <= 100.0):
            raise ParameterError(
                "link_quality_min", f"must be a radio link quality in [0, 100] %, got {self.link_quality_min}"
            )
        if not (0.0 < self.bench_thrust_fraction < 1.0):
            raise ParameterError(
                "bench_thrust_fraction",
                f"must be in (0, 1) so the vehicle cannot lift off, got {self.bench_thrust_fraction}",
            )
        if not (isinstance(self.pwm_packet_type, int) and 12 <= self.pwm_packet_type <= 255):
            raise ParameterError(
                "pwm_packet_type", f"must be 12..255 (0..11 are stock packet types), got {self.pwm_packet_type!r}"
            )
        if self.mode == "pwm" and not self.i_have_modified_firmware:
            raise ParameterError(
                "i_have_modified_firmware",
                "mode 'pwm' needs a firmware patched to accept the legacy PWM packet (stock firmware has none); "
                "set i_have_modified_firmware:=true only if yours does, or use mode 'onboard'",
            )
        if self.mode == "motor_power_set" and not self.bench_test:
            raise ParameterError(
                "bench_test",
                "mode 'motor_power_set' is for bench tests only (parameter writes take ~15 ms: unsafe for flight); "
                "set bench_test:=true with the vehicle held down and the propellers clear",
            )


class Radio(Protocol):
    """What the link needs from the Crazyflie connection (:class:`CflibRadio` implements it with cflib)."""

    lost_reason: str | None
    last_rx: float
    link_quality: float | None

    def has_param(self, name: str) -> bool: ...
    def write_params(self, values: Mapping[str, float], timeout: float) -> dict[str, float]: ...
    def write_param_async(self, name: str, value: float) -> None: ...
    def send_full_state(self, sp: FullStateSetpoint) -> None: ...
    def send_stop(self) -> None: ...
    def notify_stop(self) -> None: ...
    def land(self, height: float, duration: float) -> None: ...
    def send_extpose(self, p: NDArray[np.float64], q: NDArray[np.float64]) -> None: ...
    def send_generic(self, payload: bytes) -> None: ...
    def close(self) -> None: ...


class CflibRadio:
    """A cflib ``Crazyflie`` on ``uri``: connection with full parameter download, and the sends the modes use.

    Packets go out from one sender thread (a FIFO queue), never from the caller: cflib 0.1.34
    deadlocks when a send fails inside ``Crazyflie.send_packet`` (it holds its send lock, runs
    the disconnect callbacks, and those join the latency-ping thread, which waits for that
    lock; seen with the udp:// driver). With the sender apart, the node keeps running and its
    radio-silence check still fires; ``close`` gives up on a stuck cflib after a timeout.
    """

    QUEUE = 64

    def __init__(self, uri: str, clock: Callable[[], float] = time.monotonic) -> None:
        try:
            import cflib.crtp
            from cflib.crazyflie import Crazyflie
        except ImportError as exc:
            raise LinkError(f"cflib is not installed ({exc}): pip install 'quadsafe-ros[hardware]'") from None
        cflib.crtp.init_drivers()
        self._clock = clock
        self.uri = uri
        self.lost_reason: str | None = None
        self.last_rx = clock()
        self.link_quality: float | None = None
        self.dropped = 0  # sends refused because the sender is stuck (queue full)
        self.send_errors: list[str] = []
        self.cf = Crazyflie(rw_cache=None)
        self._connected = threading.Event()
        self._failed: str | None = None
        self._queue: queue.Queue[Callable[[], None] | None] = queue.Queue(maxsize=self.QUEUE)
        self._sender = threading.Thread(target=self._send_loop, name="crazyflie-link-sender", daemon=True)
        self._sender.start()
        self.cf.fully_connected.add_callback(lambda uri: self._connected.set())
        self.cf.connection_failed.add_callback(self._on_failed)
        self.cf.connection_lost.add_callback(self._on_lost)
        self.cf.packet_received.add_callback(self._on_packet)
        self.cf.link_statistics.link_quality_updated.add_callback(self._on_quality)

    # cflib threads: store only
    def _on_failed(self, uri: str, msg: str) -> None:
        self._failed = msg
        self._connected.set()

    def _on_lost(self, uri: str, msg: str) -> None:
        self.lost_reason = str(msg).strip().splitlines()[0] if msg else "connection lost"

    def _on_packet(self, pk: Any) -> None:
        self.last_rx = self._clock()

    def _on_quality(self, quality: float) -> None:
        self.link_quality = float(quality)

    def _send_loop(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            try:
                job()
            except Exception as exc:
                self.send_errors.append(str(exc))

    def _submit(self, job: Callable[[], None]) -> None:
        try:
            self._queue.put_nowait(job)
        except queue.Full:
            self.dropped += 1

    def pending(self) -> int:
        """Packets queued for the sender thread and not yet handed to cflib."""
        return self._queue.qsize()

    def connect(self, timeout: float) -> None:
        self.cf.open_link(self.uri)
        if not self._connected.wait(timeout) or self._failed is not None:
            self.close()
            raise LinkError(f"cannot connect to {self.uri}: {self._failed or f'no full connection within {timeout} s'}")
        self.last_rx = self._clock()

    def has_param(self, name: str) -> bool:
        return self.cf.param.toc.get_element_by_complete_name(name) is not None

    def write_params(self, values: Mapping[str, float], timeout: float) -> dict[str, float]:
        """Write and wait for the vehicle's echo of each value; returns what it reports."""
        got: dict[str, float] = {}
        done = threading.Event()

        def updated(name: str, value: str) -> None:
            if name in values:
                got[name] = float(value)
                if len(got) == len(values):
                    done.set()

        self.cf.param.add_update_callback(cb=updated)
        try:
            for name, value in values.items():
                self.cf.param.set_value(name, value)
            if not done.wait(timeout):
                missing = sorted(set(values) - set(got))
                raise LinkError(f"the vehicle did not confirm {missing} within {timeout} s")
        finally:
            self.cf.param.all_update_callback.remove_callback(updated)
        return got

    def write_param_async(self, name: str, value: float) -> None:
        self.cf.param.set_value(name, value)  # queued by cflib's own parameter thread

    def send_full_state(self, sp: FullStateSetpoint) -> None:
        args = sp.cflib_args()
        self._submit(lambda: self.cf.commander.send_full_state_setpoint(*args))

    def send_stop(self) -> None:
        self._submit(self.cf.commander.send_stop_setpoint)

    def notify_stop(self) -> None:
        self._submit(self.cf.commander.send_notify_setpoint_stop)

    def land(self, height: float, duration: float) -> None:
        self._submit(lambda: self.cf.high_level_commander.land(height, duration))

    def send_extpose(self, p: NDArray[np.float64], q: NDArray[np.float64]) -> None:
        v = [float(x) for x in (*p[:3], *q[:4])]
        self._submit(lambda: self.cf.extpos.send_extpose(*v))

    def send_generic(self, payload: bytes) -> None:
        from cflib.crtp.crtpstack import CRTPPacket, CRTPPort

        pk = CRTPPacket()
        pk.port = CRTPPort.COMMANDER_GENERIC
        pk.channel = 0
        pk.data = payload
        self._submit(lambda: self.cf.send_packet(pk))

    def close(self, timeout: float = 2.0) -> None:
        """Flush the queued packets, then close the cflib link (both bounded by ``timeout``)."""
        with contextlib.suppress(queue.Full):
            self._queue.put(None, timeout=timeout)
        self._sender.join(timeout)
        closer = threading.Thread(target=self._close_link, name="crazyflie-link-close", daemon=True)
        closer.start()
        closer.join(timeout)

    def _close_link(self) -> None:
        with contextlib.suppress(Exception):
            self.cf.close_link()


class CrazyflieLink:
    """The link's logic: events in, one :meth:`step` per period out (see the module docstring)."""

    def __init__(
        self,
        config: LinkParams,
        vehicle: VehicleParams,
        radio: Radio,
        *,
        clock: Callable[[], float] = time.monotonic,
        log: Callable[[str, str], None] | None = None,
    ) -> None:
        self.config = config
        self.vehicle = vehicle
        self.radio = radio
        self.clock = clock
        self._log = log or (lambda level, text: None)
        self.supervisor = Supervisor(
            SupervisorParams(
                pose_timeout_s=config.pose_timeout_s,
                arm_hold_s=0.0,
                failsafe_on_violation=config.failsafe_on_violation,
                failsafe_descent_s=config.land_duration_s,
                require_go=False,  # the link arms only on the controller's ARMED, which took the operator's go
            )
        )
        self.claims = ViolationClaims()
        self.trajectory: DesiredTrajectory | None = None
        self.gains: ControlGains | None = None
        self.configured: dict[str, float] = {}
        self.counts = {
            "setpoints": 0,
            "extposes": 0,
            "pwm_packets": 0,
            "pwm_saturated": 0,
            "motor_writes": 0,
            "ignored_trajectories": 0,
        }
        self._pose: tuple[float, NDArray[np.float64], NDArray[np.float64]] | None = None
        self._first_z: float | None = None
        self._status: tuple[float, int] | None = None  # (receipt time, controller state)
        self._emergency = False  # the controller reported the operator's EMERGENCY: stop, never land
        self._pwm: tuple[float, NDArray[np.float64]] | None = None
        self._approach: tuple[float, Polynomial] | None = None
        self._failsafe_step = 0
        self._failsafe_t0: float | None = None
        self._failsafe_logged = False
        self._last_motor_write = -math.inf
        self._motor_values: tuple[int, ...] | None = None
        hover_pwm = vehicle.kappa_pwm * vehicle.mass * vehicle.gravity  # all four motors at one PWM (thesis 5.3.3)
        self.bench_pwm_cap = int(config.bench_thrust_fraction * hover_pwm)

    # ------------------------------------------------------------------ setup

    def configure(self, gains: ControlGains, L_p: float | None = None, L_v: float | None = None) -> dict[str, float]:
        """Mode-specific firmware set-up on the first certified trajectory; returns what the vehicle confirmed."""
        cfg = self.config
        if cfg.mode == "onboard":
            fw = lee_firmware_gains(
                gains,
                self.vehicle,
                position_error_limit=cfg.position_error_limit,
                velocity_error_limit=cfg.velocity_error_limit,
                L_p=L_p,
                L_v=L_v,
            )
            params = fw.parameters()
            missing = [n for n in params if not self.radio.has_param(n)]
            if missing:
                raise LinkError(
                    f"the firmware has no {missing[0]} (and {len(missing) - 1} more): it needs the Lee controller (ctrlLee)"
                )
            confirmed = self.radio.write_params(params, 5.0)
            for name, value in params.items():
                if not math.isclose(confirmed[name], value, rel_tol=1e-6, abs_tol=1e-12):
                    raise LinkError(f"{name}: the vehicle reports {confirmed[name]!r}, {value!r} was written")
            confirmed.update(self._estimator_and_commander({"stabilizer.controller": float(LEE_CONTROLLER)}))
            if int(confirmed["stabilizer.controller"]) != LEE_CONTROLLER:
                raise LinkError(
                    f"stabilizer.controller is {confirmed['stabilizer.controller']}, not {LEE_CONTROLLER} (Lee)"
                )
            self._log("info", f"ctrlLee written and confirmed ({len(params)} values), stabilizer.controller = 5")
        elif cfg.mode == "pwm":
            confirmed = self._estimator_and_commander({})
        elif cfg.mode == "motor_power_set":
            names = ["motorPowerSet.enable", *(f"motorPowerSet.m{i}" for i in range(1, 5))]
            if not all(self.radio.has_param(n) for n in names):
                raise LinkError("the firmware has no motorPowerSet parameter group")
            confirmed = self.radio.write_params(dict.fromkeys(names, 0.0), 5.0)
        else:
            confirmed = {}
        self.gains = gains
        self.configured = confirmed
        return confirmed

    def _estimator_and_commander(self, extra: dict[str, float]) -> dict[str, float]:
        """The Kalman estimator (it fuses extpose; without a positioning deck the firmware picks the
        complementary filter, which ignores it), reset; the high-level commander where it is a switch."""
        values = {"stabilizer.estimator": 2.0, **extra}
        if self.radio.has_param("commander.enHighLevel"):  # firmware before 2023 needs it for landing
            values["commander.enHighLevel"] = 1.0
        confirmed = self.radio.write_params(values, 5.0)
        if self.radio.has_param("kalman.resetEstimation"):
            confirmed.update(self.radio.write_params({"kalman.resetEstimation": 1.0}, 5.0))
            confirmed.update(self.radio.write_params({"kalman.resetEstimation": 0.0}, 5.0))
        return confirmed

    # ------------------------------------------------------------------ events (node thread)

    def on_trajectory(
        self,
        now: float,
        trajectory: DesiredTrajectory,
        gains: ControlGains,
        L_p: float | None = None,
        L_v: float | None = None,
    ) -> bool:
        """A validated, certified trajectory. Accepted only while WAITING (configures the firmware once)."""
        if self.supervisor.mode != FlightMode.WAITING:
            self.counts["ignored_trajectories"] += 1
            self._log("warning", f"ignoring a new trajectory while {self.supervisor.mode.name}")
            return False
        if self.gains is None or gains != self.gains:
            self.configure(gains, L_p, L_v)
        self.trajectory = trajectory
        self._maybe_arm(now)
        return True

    def on_pose(self, now: float, p: NDArray[np.float64], q: NDArray[np.float64]) -> None:
        """A validated mocap pose (ENU, quaternion x, y, z, w), received at ``now``."""
        self.supervisor.on_pose(now)
        self._pose = (now, np.asarray(p, dtype=float), np.asarray(q, dtype=float))
        if self._first_z is None:
            self._first_z = float(p[2])
        if self.config.forward_pose and self.config.mode != "motor_power_set" and self.radio.lost_reason is None:
            self.radio.send_extpose(self._pose[1], self._pose[2])
            self.counts["extposes"] += 1
        if (
            self.config.mode == "motor_power_set"
            and self.supervisor.mode != FlightMode.FAILSAFE
            and float(p[2]) - self._first_z > self.config.bench_max_lift_m
        ):
            self.failsafe(now, f"bench test: the vehicle rose {float(p[2]) - self._first_z:.3f} m (> bench_max_lift_m)")

    def on_controller_status(self, now: float, state: int, stamp: float, trajectory_time: float, detail: str) -> None:
        """The controller node's TrackingStatus (its supervisor's mode)."""
        self._status = (now, int(state))
        mode = self.supervisor.mode
        flying = mode in (FlightMode.ARMED, FlightMode.TRACKING, FlightMode.VIOLATION)
        if state == FlightMode.FAILSAFE:
            if flying:
                self.failsafe(now, f"controller failsafe: {detail}")
            return
        if state in (FlightMode.WAITING, FlightMode.READY) and flying:
            self.failsafe(now, "the controller went back to WAITING (restarted or lost its trajectory)")
            return
        if state == FlightMode.EMERGENCY:  # the operator's emergency: motors off now, from any state
            self._emergency = True
            self.failsafe(now, f"operator emergency: {detail}")
            return
        if state in (FlightMode.ABORTING, FlightMode.LANDED) and flying:  # the operator's abort: land
            self.failsafe(now, f"operator abort: {detail}")
            return
        if state in (FlightMode.ARMED, FlightMode.TRACKING):
            self._maybe_arm(now)
            self.supervisor.tick(now)
        if state in (FlightMode.TRACKING, FlightMode.VIOLATION) and self.supervisor.mode == FlightMode.ARMED:
            if not (math.isfinite(trajectory_time) and trajectory_time >= 0.0):
                return
            self.supervisor.on_gate(now, True)
            self.supervisor.tracking_start = stamp - trajectory_time  # the controller's t = 0, on the shared clock
            self._log("info", f"controller is tracking: trajectory time {trajectory_time:.3f} s at arming")

    def on_monitor_status(self, now: float, state: int, detail: str, stamp: float | None = None) -> None:
        """The monitor's TrackingStatus (``stamp``: its header's, default ``now``).

        Anyone on the domain can publish it (issue 12): the link has no errors of its own to
        corroborate a VIOLATION with, so it acts only on a persistent stream of them
        (control.violation_claims); a genuine violation reaches it at once anyway, as the
        controller's FAILSAFE (the controller corroborates the claim with its own errors).
        """
        t = now if stamp is None else stamp
        if state != FlightMode.VIOLATION:
            self.claims.on_status(t)
            return
        verdict = self.claims.on_claim(now, t)
        if verdict.accepted:
            self.supervisor.on_violation(now, f"monitor: {detail} ({verdict.why})")
        else:
            self.counts["ignored_violations"] = self.counts.get("ignored_violations", 0) + 1

    def on_pwm_command(self, now: float, pwm: NDArray[Any] | list[int]) -> None:
        self._pwm = (now, np.asarray(pwm, dtype=float))

    def _maybe_arm(self, now: float) -> None:
        st = self._status
        if self.trajectory is not None and st is not None and st[1] in (FlightMode.ARMED, FlightMode.TRACKING):
            self.supervisor.on_trajectory(now)

    # ------------------------------------------------------------------ failsafe

    def failsafe(self, now: float, reason: str) -> None:
        self.supervisor.trigger_failsafe(now, reason)
        self._log_failsafe()

    def _log_failsafe(self) -> None:
        """Log the failsafe once, whichever path latched it (an event here or the supervisor's own tick)."""
        if self.supervisor.mode == FlightMode.FAILSAFE and not self._failsafe_logged:
            self._failsafe_logged = True
            self._log("error", f"FAILSAFE: {self.supervisor.reason}")

    def _run_failsafe(self, now: float) -> str:
        """One period of the failsafe action; returns what was sent."""
        if self.radio.lost_reason is not None:
            return "none (radio lost: the firmware's watchdog stops the motors)"
        if self._emergency and self.config.mode != "motor_power_set":
            self.radio.send_stop()
            return "stop (emergency)"
        if self._failsafe_t0 is None:
            self._failsafe_t0 = now
        cfg = self.config
        if cfg.mode == "motor_power_set":
            if self._failsafe_step == 0:
                for i in range(1, 5):
                    self.radio.write_param_async(f"motorPowerSet.m{i}", 0)
                self.radio.write_param_async("motorPowerSet.enable", 0)
                self._failsafe_step = 1
                return "motors off (motorPowerSet)"
            return "none (motors off)"
        if cfg.failsafe_action == "land" and self.supervisor.failsafe_start is not None and self._was_flying():
            if self._failsafe_step == 0:
                self.radio.notify_stop()
                self.radio.land(cfg.land_height, cfg.land_duration_s)
                self._failsafe_step = 1
                return "land"
            if self._failsafe_step == 1 and now - self._failsafe_t0 >= cfg.land_duration_s + 0.5:
                self._failsafe_step = 2
            if self._failsafe_step == 1:
                return "none (landing)"
        self.radio.send_stop()
        return "stop"

    def _was_flying(self) -> bool:
        return self._approach is not None or self.supervisor.tracking_start is not None or self._pwm is not None

    # ------------------------------------------------------------------ the period

    def step(self, now: float) -> str:
        """Health checks, supervisor tick, then this period's command. Returns what was sent."""
        cfg, sup, radio = self.config, self.supervisor, self.radio
        if radio.lost_reason is not None:
            self.failsafe(now, f"radio link lost: {radio.lost_reason}")
        elif self.clock() - radio.last_rx > cfg.link_timeout_s:
            self.failsafe(now, f"radio silent: nothing from the vehicle for {self.clock() - radio.last_rx:.3f} s")
        elif (
            cfg.link_quality_min > 0.0 and radio.link_quality is not None and radio.link_quality < cfg.link_quality_min
        ):
            self.failsafe(
                now, f"radio link quality {radio.link_quality:.0f} % < link_quality_min {cfg.link_quality_min:g} %"
            )
        mode = sup.tick(now)
        self._log_failsafe()
        if mode in (FlightMode.ARMED, FlightMode.TRACKING, FlightMode.VIOLATION):
            if self._status is None or now - self._status[0] > cfg.status_timeout_s:
                self.failsafe(now, f"no controller status for more than status_timeout_s = {cfg.status_timeout_s} s")
            elif (
                cfg.mode != "onboard"
                and (mode != FlightMode.ARMED or cfg.mode == "motor_power_set")
                and (self._pwm is None or now - self._pwm[0] > cfg.command_timeout_s)
            ):
                self.failsafe(
                    now, f"no motor command (cmd_pwm) for more than command_timeout_s = {cfg.command_timeout_s} s"
                )
            mode = sup.mode
        if mode == FlightMode.FAILSAFE:
            return self._run_failsafe(now)
        if mode == FlightMode.WAITING:
            return "none"
        try:
            if cfg.mode == "motor_power_set":
                return self._motor_power(now)
            if mode == FlightMode.ARMED:
                return self._send_setpoint(self._approach_setpoint(now))
            if cfg.mode == "pwm":
                return self._send_pwm()
            t = sup.trajectory_time(now)
            assert self.trajectory is not None and t is not None
            return self._send_setpoint(full_state_setpoint(self.trajectory, t, self.vehicle))
        except QuadsafeError as exc:  # SetpointRangeError, FlatnessSingularity: never send it
            self.failsafe(now, f"refused to send a setpoint: {exc}")
            return self._run_failsafe(now)

    def _send_setpoint(self, sp: FullStateSetpoint) -> str:
        self.radio.send_full_state(sp)
        self.counts["setpoints"] += 1
        return "full_state"

    def _approach_setpoint(self, now: float) -> FullStateSetpoint:
        if self._approach is None:
            assert self.trajectory is not None and self._pose is not None
            start = self.trajectory.flat_output(np.array([0.0]))
            p0 = self._pose[1]
            yaw0 = float(
                euler_zyx_from_rotation(rotation_from_quaternion(self._pose[2], normalise=True))[2]
            )  # (roll, pitch, yaw): the yaw
            psi1 = float(start.psi[0])
            psi1 = yaw0 + math.remainder(psi1 - yaw0, 2.0 * math.pi)
            dist = float(np.linalg.norm(start.p[0] - p0))
            T = max(self.config.approach_min_s, _SMOOTHSTEP9_PEAK * dist / self.config.approach_speed)
            self._approach = (now, Polynomial.rest_to_rest(p0, start.p[0], T, yaw0, psi1))
            self._log("info", f"approach to p_d(0) = {np.round(start.p[0], 3).tolist()} over {T:.2f} s")
        t0, curve = self._approach
        return full_state_setpoint(curve, now - t0, self.vehicle)

    def _send_pwm(self) -> str:
        assert self._pwm is not None
        payload, saturated = legacy_pwm_packet(self._pwm[1], self.config.pwm_packet_type)
        self.radio.send_generic(payload)
        self.counts["pwm_packets"] += 1
        self.counts["pwm_saturated"] += int(saturated)
        return "pwm"

    def _motor_power(self, now: float) -> str:
        if now - self._last_motor_write < 1.0 / self.config.motor_power_rate_hz:
            return "none (motorPowerSet rate)"
        assert self._pwm is not None
        values = tuple(int(v) for v in np.clip(np.rint(self._pwm[1]), 0, self.bench_pwm_cap))
        if values != self._motor_values:
            for i, v in enumerate(values, start=1):
                self.radio.write_param_async(f"motorPowerSet.m{i}", v)
            if self._motor_values is None:
                self.radio.write_param_async("motorPowerSet.enable", 1)
            self._motor_values = values
            self.counts["motor_writes"] += 1
        self._last_motor_write = now
        return "motor_power_set"

    def shutdown(
        self, now: float, reason: str = "shutdown (Ctrl-C / SIGTERM)", sleep: Callable[[float], None] = time.sleep
    ) -> None:
        """Failsafe and close: lands (blocking for ``land_duration_s``) if flying, then stops the motors."""
        self.failsafe(now, reason)
        sent = self._run_failsafe(now)
        if sent == "land":
            sleep(self.config.land_duration_s + 0.5)
        if self.radio.lost_reason is None and self.config.mode != "motor_power_set":
            self.radio.send_stop()
        self.radio.close()
