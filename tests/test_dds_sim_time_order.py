"""A sim-time node on the DDS backend works off a backlog in the order it was written.

After the process stalled (a loaded machine: the free-running SIL), its readers hold many
``/clock`` samples and the poses sent between them (the sim sends ``/clock`` before each pose).
Each pose must be handled at the clock of the instant it was sent at, and each sim-time timer
instant must see the poses sent before it (transport/backends/dds_subscription.py). Handling
every clock sample first and then every pose against the last one fired the controller's pose
watchdog on a backlog it had not read yet, and poses that kept arriving while the clock no
longer advanced were dropped as "from the future": the failsafes of bench_sil_runs' all-DDS
runs on a loaded machine. Messages not tied to the clock (sent while no /clock comes) are
still handed out at once.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator

import pytest
from dds_helpers import REPO_ROOT, dds_domain

CHILD = r"""
import json, time
from quadsafe_ros.transport import create_node, messages, qos
from quadsafe_ros.transport.qos import QosProfile

deep = QosProfile(reliability="reliable", durability="volatile", depth=100)
pub = create_node("writer", argv=["w"], backend="dds")
sub = create_node("reader", argv=["r", "--ros-args", "-p", "use_sim_time:=true"], backend="dds")
seen, ticks = [], []
last = [None]
def on_pose(msg):
    t = messages.stamp_seconds(msg.header.stamp)
    seen.append([round(sub.now(), 6), round(t, 6)])
    last[0] = t
def on_tick():
    ticks.append([round(sub.now(), 6), last[0]])
extra = []
sub.create_subscription("geometry_msgs/msg/PoseStamped", "pose", on_pose, deep)
sub.create_subscription("std_msgs/msg/String", "note", lambda m: extra.append([round(sub.now(), 6), m.data]), deep)
sub.create_timer(0.01, on_tick)
clock = pub.create_publisher("rosgraph_msgs/msg/Clock", "/clock", qos.CLOCK)
pose = pub.create_publisher("geometry_msgs/msg/PoseStamped", "pose", deep)
note = pub.create_publisher("std_msgs/msg/String", "note", deep)
deadline = time.monotonic() + 30
while (clock.get_subscription_count() < 1 or pose.get_subscription_count() < 1) and time.monotonic() < deadline:
    time.sleep(0.01)
clock.publish(messages.clock_msg(pub, 1.0))
sub.spin_once(0.5)  # sim time starts at 1 s (0 is "no time yet")
for k in range(1, 41):  # a backlog: the reader does not spin meanwhile
    clock.publish(messages.clock_msg(pub, 1.0 + k * 0.01))
    pose.publish(messages.pose_stamped_msg(pub, 1.0 + k * 0.01, [0, 0, 1], [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "world"))
    time.sleep(0.0005)
msg = pub.message("std_msgs/msg/String")()
msg.data = "no clock after me"
time.sleep(0.05)
note.publish(msg)
deadline = time.monotonic() + 30
while (len(seen) < 40 or not extra) and time.monotonic() < deadline:
    sub.spin_once(0.1)
print(json.dumps({"seen": seen, "ticks": ticks, "extra": extra}))
sub.shutdown(); pub.shutdown()
"""


@pytest.fixture
def env() -> Iterator[dict[str, str]]:
    with dds_domain() as e:
        yield e


@pytest.mark.dds
def test_a_backlog_is_handled_in_the_order_it_was_written(env: dict[str, str]) -> None:
    proc = subprocess.run(
        [sys.executable, "-c", CHILD], env=env, cwd=REPO_ROOT, capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    seen = out["seen"]
    assert len(seen) == 40
    # Every pose at the clock of its own instant, none against a later or earlier one.
    assert all(now == stamp for now, stamp in seen), seen
    # Every timer instant 1.01 s .. 1.40 s, each after the pose of the instant before.
    ticks = out["ticks"]
    assert [round(now, 2) for now, _ in ticks] == [round(1.0 + 0.01 * k, 2) for k in range(1, 41)]
    assert all(last is None or abs(now - 0.01 - last) < 1e-6 for now, last in ticks[-40:]), ticks
    # A message sent when no /clock follows it is not held back.
    assert out["extra"] == [[1.4, "no clock after me"]]
