"""SROS2 arguments through our argv handling, and the DDS backend's refusal to run unsecured in a secured graph.

- ``--ros-args --enclave /quadsafe/controller`` is kept (``RosArgs.enclave``) and rclpy gets
  argv untouched; the DDS participant's USER_DATA names the enclave as rmw_cyclonedds does
  (``enclave=/quadsafe/controller;``).
- ROS_SECURITY_ENABLE=true: a node on the DDS backend does not start (exit 2, the reason
  names the variable) instead of joining the domain unsecured.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
from dds_helpers import REPO_ROOT, dds_domain
from node_harness import in_process_domain

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.transport import create_node
from quadsafe_ros.transport.params import parse_ros_args


def test_enclave_is_kept_and_validated() -> None:
    args = parse_ros_args(["prog", "--ros-args", "-r", "__ns:=/cf1", "--enclave", "/quadsafe/controller"])
    assert args.enclave == "/quadsafe/controller" and args.remaining == ["prog"]
    assert parse_ros_args(["p", "--ros-args", "-e", "/"]).enclave == "/"
    for bad in ("quadsafe/controller", "/quadsafe/", "/a//b", "/1x", "/a-b"):
        with pytest.raises(ParameterError, match="--enclave"):
            parse_ros_args(["p", "--ros-args", "--enclave", bad])


def test_dds_participant_names_its_enclave() -> None:
    with in_process_domain():
        node = create_node("controller", argv=["p", "--ros-args", "--enclave", "/quadsafe/controller"])
        try:
            assert node.backend == "dds"
            from cyclonedds.qos import Policy

            userdata = node._ctx.participant.get_qos()[Policy.Userdata].data  # type: ignore[attr-defined]
            assert userdata == b"enclave=/quadsafe/controller;"
        finally:
            node.shutdown()


def test_a_dds_node_refuses_ros_security_enable() -> None:
    with dds_domain() as env:
        env = {
            **env,
            "ROS_SECURITY_ENABLE": "true",
            "ROS_SECURITY_STRATEGY": "Enforce",
            "ROS_SECURITY_KEYSTORE": "/nope",
        }
        done = subprocess.run(
            [
                sys.executable,
                "-m",
                "quadsafe_ros",
                "node",
                "controller",
                "--ros-args",
                "--enclave",
                "/quadsafe/controller",
            ],
            env=env,
            cwd=str(REPO_ROOT),
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
    assert done.returncode == 2, done.stderr[-2000:]
    assert "ROS_SECURITY_ENABLE=true" in done.stderr and "Traceback" not in done.stderr
    assert "controller up" not in done.stderr
