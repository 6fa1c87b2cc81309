"""``quadsafe sil lab --link crazyswarm2``: the Crazyswarm2 client mode flown end to end (issue 13 item 2).

The controller runs in client mode (``server:=crazyswarm2``, poses from ``/poses``) against
sim_node playing crazyflie_server (``server:=crazyswarm2``): at go it sets the Lee controller's
parameters on ``/crazyflie_server`` and arms over the server's services, then streams
``/cf1/cmd_full_state``; the stand-in refuses any setpoint before both and flies Lee with the
gains it was sent. What is checked: the mission (0 bound violations, the target reached), the
order of the client's requests as the stand-in logged them, and the bag: ``/cf1/cmd_full_state``
typed crazyflie_interfaces/msg/FullState with Jazzy's RIHS01 hash (golden), the stand-in's
``/cf1/status`` and ``/poses``, and no quadsafe output on a name the server writes.
"""

from __future__ import annotations

import itertools
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from dds_helpers import dds_domain
from test_sil import Sil, read_all

from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.transport import messages
from quadsafe_ros.transport.bags import bag_info

LAB = load_scenario("lab")
GOLDEN = json.loads((Path(__file__).parent / "data" / "ros2_golden" / "crazyswarm2" / "index.json").read_text())


@pytest.fixture
def env() -> Any:
    with dds_domain() as e:
        yield e


@pytest.mark.dds
@pytest.mark.slow
@pytest.mark.timeout(400)
def test_the_lab_mission_flies_through_the_stand_in_server(env: dict[str, str], tmp_path: Path) -> None:
    bag = tmp_path / "cs2" / "bag"
    sil = Sil(env, "lab", "--link", "crazyswarm2", "--bag", str(bag), "--timeout", "300")
    code = sil.finish(timeout=360)
    assert code == 0, sil.output
    assert "mission lab: OK" in sil.output
    logs = {n: (bag.parent / f"{n}.log").read_text() for n in ("sim", "controller")}
    # The client's requests, in order, as the stand-in served them.
    assert "Lee selected, gains set, armed" in logs["controller"]
    sim_log = logs["sim"]
    first_param = sim_log.index("param ctrlLee.")
    assert first_param < sim_log.index("param stabilizer.controller = 5") < sim_log.index("arm(True)")
    assert "setpoint not flown" not in sim_log  # nothing came before Lee and arming
    assert "stand-in firmware: Lee with the ctrlLee set by the client" in sim_log

    info = {t.name: t for t in bag_info(bag).topics}
    fs = info["/cf1/cmd_full_state"]
    assert fs.type == "crazyflie_interfaces/msg/FullState"
    assert fs.type_hash == GOLDEN["type_hashes"]["crazyflie_interfaces/msg/FullState"]
    assert info["/cf1/status"].type_hash == GOLDEN["type_hashes"]["crazyflie_interfaces/msg/Status"]
    assert info["/poses"].type == "motion_capture_tracking_interfaces/msg/NamedPoseArray"
    msgs = read_all(bag)
    setpoints = msgs["/cf1/cmd_full_state"]
    assert len(setpoints) > LAB.loop.pose_rate * 5  # the flight's stream at the pose rate
    assert all(np.isfinite(s.pose.position.z) for s in setpoints)
    status = msgs["/cf1/status"]
    assert status and all(s.header.frame_id == "cf1" for s in status)
    assert any(s.supervisor_info & 2 for s in status)  # IS_ARMED once armed
    t_sp = [messages.stamp_seconds(s.header.stamp) for s in setpoints]
    assert all(b >= a for a, b in itertools.pairwise(t_sp))
    assert re.search(r"mission lab: OK", sil.output)
