"""One node serving several vehicles (transport/vehicle_view.py): parameters, names and topics per vehicle."""

from __future__ import annotations

from pathlib import Path

import pytest

cyclonedds = pytest.importorskip("cyclonedds")

from node_harness import in_process_domain  # noqa: E402

from quadsafe_ros.transport import ParameterReader, create_node, qos  # noqa: E402
from quadsafe_ros.transport.vehicle_view import vehicle_views  # noqa: E402


def _node(*params: str):  # type: ignore[no-untyped-def]
    args = ["test", "--ros-args", "-r", "__node:=sim"]
    for p in params:
        args += ["-p", p]
    return create_node("sim", namespace="/", argv=args, backend="dds")


def test_parameters_per_vehicle_default_to_the_nodes_which_default_to_the_codes() -> None:
    with in_process_domain():
        node = _node("seed:=3", "cf2.seed:=4", "lockstep:=false", "cf1.frame_id:=map")
        try:
            views = vehicle_views(
                node,
                ["cf1", "cf2", "cf3"],
                shared=("lockstep",),
                fixed={"cf3": {"scenario": "r.yaml#cf3"}},
            )
            got = []
            for i, v in enumerate(views):
                param = ParameterReader(v)
                got.append(
                    (
                        param("seed", 0, "noise seed"),
                        param("frame_id", "world", "world frame"),
                        param("lockstep", True, "lockstep"),
                        param("scenario", "lab", "scenario"),
                        param("mass", 0.03 + 0.01 * i, "mass [kg]", exclusive_minimum=0.0),
                    )
                )
            assert got[0] == (3, "map", False, "lab", 0.03)
            assert got[1] == (4, "world", False, "lab", pytest.approx(0.04))  # its own default mass
            assert got[2] == (3, "world", False, "r.yaml#cf3", pytest.approx(0.05))
            assert node.get_parameter("cf2.seed") == 4 and node.get_parameter("seed") == 3
            assert views[1].namespace == "/cf2" and views[1].fully_qualified_name == "/cf2/sim"
            assert views[1].topic("pose") == "cf2/pose" and views[1].topic("/clock") == "/clock"
            assert views[1].topic("~/x") == "~/cf2/x"
            assert views[0].parameter_name("lockstep") == "lockstep"
        finally:
            node.shutdown()


def test_a_rejected_vehicle_value_falls_back_and_names_the_vehicles_parameter(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with in_process_domain():
        node = _node("cf1.mass:=-1.0")
        try:
            (view,) = vehicle_views(node, ["cf1"])
            param = ParameterReader(view)
            assert param("mass", 0.033, "mass", exclusive_minimum=0.0) == 0.033
            assert node.get_parameter("cf1.mass") == 0.033
            assert any("cf1.mass" in line or "'mass'" in line for line in param.rejected)
        finally:
            node.shutdown()


def test_topics_of_a_view_are_the_vehicles_on_the_wire() -> None:
    with in_process_domain():
        node = _node()
        try:
            (view,) = vehicle_views(node, ["cf7"])
            pub = view.create_publisher("std_msgs/msg/String", "chatter", qos.DEFAULT)
            got: list[str] = []
            node.create_subscription("std_msgs/msg/String", "/cf7/chatter", lambda m: got.append(m.data), qos.DEFAULT)
            msg = view.message("std_msgs/msg/String")()
            msg.data = "hi"
            deadline = 50
            while not got and deadline:
                pub.publish(msg)
                node.spin_once(0.1)
                deadline -= 1
            assert got and got[0] == "hi"
        finally:
            node.shutdown()


def test_the_planner_refuses_a_roster_it_cannot_separate_naming_the_vehicles(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from planner_node.node import main as planner_main

    roster = tmp_path / "crossing.yaml"
    roster.write_text(
        "scenario: lab\n"
        "vehicles:\n"
        "  - {name: cf1, uri: usb://0, start: [-0.6, -0.6, 1.0], target: {lower: [0.3, 0.3, 0.8], upper: [0.85, 0.85, 1.4]}}\n"
        "  - {name: cf2, uri: usb://1, start: [-0.6, -0.3, 1.0]}\n"
    )
    with in_process_domain():
        code = planner_main(["planner", "--ros-args", "-p", f"roster:={roster}"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "fleet: cf1:" in err and "cf2's start" in err and "summed margins" in err


def test_a_derived_default_follows_the_nodes_value_and_the_vehicle_index() -> None:
    with in_process_domain():
        node = _node("seed:=5", "cf3.seed:=40")
        try:
            views = vehicle_views(node, ["cf1", "cf2", "cf3"], derived={"seed": lambda s, i: s + i})
            assert [ParameterReader(v)("seed", 0, "noise seed") for v in views] == [5, 6, 40]
        finally:
            node.shutdown()
