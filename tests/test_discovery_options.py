"""ROS 2 Jazzy's discovery variables as rcl 9.2 reads them and rmw_cyclonedds_cpp 2.2 turns them into Cyclone XML.

The expected fragments are rmw_node.cpp's ``check_create_domain`` (jazzy) spelled out by
hand, so a change of ours that drifts from rmw shows here.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest
from hypothesis import given
from hypothesis import strategies as st

from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.transport.cyclone_domain import acquire_domain
from quadsafe_ros.transport.discovery_options import (
    DiscoveryOptions,
    cyclone_config,
    discovery_options_from_env,
    rmw_config_fragment,
    security_enabled,
)
from quadsafe_ros.transport.loopback import loopback_environment

RMW_SUBNET = (
    "<CycloneDDS><Domain><Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<MaxAutoParticipantIndex>32</MaxAutoParticipantIndex></Discovery></Domain></CycloneDDS>,"
)
RMW_LOCALHOST = (
    "<CycloneDDS><Domain><General><AllowMulticast>false</AllowMulticast></General>"
    "<Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>"
    '<Peers><Peer address="localhost"/></Peers></Discovery></Domain></CycloneDDS>,'
)
RMW_OFF_1234 = (
    "<CycloneDDS><Domain><General><AllowMulticast>false</AllowMulticast></General>"
    "<Discovery><ParticipantIndex>none</ParticipantIndex><Tag>ros_discovery_off_1234</Tag>"
    "</Discovery></Domain></CycloneDDS>,"
)
PIN = (
    '<CycloneDDS><Domain><General><Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>'
    "</General></Domain></CycloneDDS>,"
)


def opts(**env: str) -> DiscoveryOptions:
    return discovery_options_from_env(env)


def test_unset_range_is_subnet_as_rcl_defaults() -> None:
    o = opts()
    assert (o.range, o.static_peers, o.warnings) == ("SUBNET", (), ())
    assert rmw_config_fragment(o, 1) == RMW_SUBNET
    assert opts(ROS_AUTOMATIC_DISCOVERY_RANGE="").range == "SUBNET"


@pytest.mark.parametrize(
    ("value", "fragment"),
    [("SUBNET", RMW_SUBNET), ("LOCALHOST", RMW_LOCALHOST), ("OFF", RMW_OFF_1234), ("SYSTEM_DEFAULT", "")],
)
def test_each_range_gives_rmw_cyclonedds_fragment(value: str, fragment: str) -> None:
    o = opts(ROS_AUTOMATIC_DISCOVERY_RANGE=value)
    assert o.range == value and not o.warnings
    assert rmw_config_fragment(o, 1234) == fragment


def test_static_peers_per_range() -> None:
    peers = "192.168.1.20;mocap-pc.lab;;10.0.0.7:7410"
    sub = opts(ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET", ROS_STATIC_PEERS=peers)
    assert sub.static_peers == ("192.168.1.20", "mocap-pc.lab", "10.0.0.7:7410")
    assert rmw_config_fragment(sub, 1) == RMW_SUBNET.replace(
        "</Discovery>",
        '<Peers><Peer address="192.168.1.20"/><Peer address="mocap-pc.lab"/><Peer address="10.0.0.7:7410"/>'
        "</Peers></Discovery>",
    )
    loc = opts(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS="192.168.1.20")
    assert rmw_config_fragment(loc, 1) == RMW_LOCALHOST.replace(
        '<Peer address="localhost"/>', '<Peer address="localhost"/><Peer address="192.168.1.20"/>'
    )
    off = opts(ROS_AUTOMATIC_DISCOVERY_RANGE="OFF", ROS_STATIC_PEERS="192.168.1.20")
    assert off.static_peers == () and rmw_config_fragment(off, 1234) == RMW_OFF_1234
    assert any("ROS_STATIC_PEERS" in w for w in off.warnings)
    sysdef = opts(ROS_AUTOMATIC_DISCOVERY_RANGE="SYSTEM_DEFAULT", ROS_STATIC_PEERS="192.168.1.20")
    assert rmw_config_fragment(sysdef, 1) == ""
    assert any("will be ignored" in w for w in sysdef.warnings)


@pytest.mark.parametrize("value", ["localhost", "subnet ", "LAN", "0", "1"])
def test_invalid_range_warns_naming_the_variable_and_means_localhost(value: str) -> None:
    o = opts(ROS_AUTOMATIC_DISCOVERY_RANGE=value)
    assert o.range == "LOCALHOST"  # rcl: "assuming localhost only" - never wider than asked
    assert len(o.warnings) == 1 and "ROS_AUTOMATIC_DISCOVERY_RANGE" in o.warnings[0] and repr(value) in o.warnings[0]


@pytest.mark.parametrize(
    "peer",
    ['10.0.0.2"/><Peer address="evil', "a b", "<x>", "-leading", "10.0.0.2:port", "é.lab", "h&amp"],
)
def test_a_peer_that_is_no_address_is_refused_naming_the_variable(peer: str) -> None:
    with pytest.raises(ParameterError, match="ROS_STATIC_PEERS"):
        opts(ROS_STATIC_PEERS=f"192.168.1.2;{peer}")


def test_a_peer_longer_than_rmw_allows_is_skipped_with_a_warning() -> None:
    o = opts(ROS_STATIC_PEERS="a" * 256 + ";10.0.0.2")
    assert o.static_peers == ("10.0.0.2",)
    assert any("too long" in w and "ROS_STATIC_PEERS" in w for w in o.warnings)


def test_ros_localhost_only_is_deprecated_but_honoured() -> None:
    on = opts(ROS_LOCALHOST_ONLY="1", ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET", ROS_STATIC_PEERS="10.0.0.2")
    assert (on.range, on.static_peers) == ("LOCALHOST", ())
    assert any("deprecated" in w for w in on.warnings) and any("will be ignored" in w for w in on.warnings)
    off = opts(ROS_LOCALHOST_ONLY="0", ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET", ROS_STATIC_PEERS="10.0.0.2")
    assert (off.range, off.static_peers) == ("SUBNET", ("10.0.0.2",))
    assert any("disabled" in w for w in off.warnings)
    assert not opts(ROS_LOCALHOST_ONLY="").warnings


def test_the_loopback_pin_and_the_users_cyclonedds_uri() -> None:
    loc = opts(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    assert cyclone_config(loc, {}, pid=1) == RMW_LOCALHOST + PIN
    # A user's file comes last (it wins) and owns the interfaces: no pin then, as rmw.
    assert cyclone_config(loc, {"CYCLONEDDS_URI": "file:///lab.xml"}, pid=1) == RMW_LOCALHOST + "file:///lab.xml"
    # LOCALHOST with static peers is "this host and those": they must stay reachable.
    lab = opts(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS="192.168.1.20")
    assert "NetworkInterface" not in cyclone_config(lab, {}, pid=1)
    sub = opts(ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")
    assert cyclone_config(sub, {}, pid=1) == RMW_SUBNET
    assert cyclone_config(opts(ROS_AUTOMATIC_DISCOVERY_RANGE="SYSTEM_DEFAULT"), {"CYCLONEDDS_URI": "x.xml"}) == "x.xml"


_peer_text = st.text(alphabet=st.characters(codec="ascii"), max_size=30)


@given(
    st.sampled_from(["", "OFF", "LOCALHOST", "SUBNET", "SYSTEM_DEFAULT", "bogus"]),
    st.lists(_peer_text, max_size=4),
    st.sampled_from(["", "0", "1"]),
)
def test_any_environment_gives_well_formed_xml_or_a_named_refusal(rng: str, peers: list[str], lo: str) -> None:
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": rng, "ROS_STATIC_PEERS": ";".join(peers), "ROS_LOCALHOST_ONLY": lo}
    try:
        o = discovery_options_from_env(env)
    except ParameterError as exc:
        assert "ROS_STATIC_PEERS" in str(exc)
        return
    for fragment in cyclone_config(o, {}, pid=7).split(","):
        if fragment:
            root = ET.fromstring(fragment)  # one CycloneDDS element each, nothing injected
            assert root.tag == "CycloneDDS" and len(root) == 1
            got = [p.get("address") for p in root.iter("Peer")]
            assert all(a == "localhost" or a in o.static_peers for a in got)


def test_security_enabled_is_rcl_exact_true() -> None:
    assert security_enabled({"ROS_SECURITY_ENABLE": "true"})
    assert not security_enabled({"ROS_SECURITY_ENABLE": "True"})
    assert not security_enabled({})


def test_dds_backend_refuses_sros2_instead_of_running_unsecured() -> None:
    with pytest.raises(QuadsafeError, match="ROS_SECURITY_ENABLE=true.*cannot run SROS2"):
        acquire_domain(5, {"ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": "Enforce"})


def test_sil_environment_is_localhost_whatever_the_shell_says(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")  # what sourcing Jazzy's setup.bash sets
    monkeypatch.setenv("ROS_LOCALHOST_ONLY", "0")
    monkeypatch.delenv("CYCLONEDDS_URI", raising=False)
    env, where = loopback_environment(31)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and "ROS_LOCALHOST_ONLY" not in env
    assert "CYCLONEDDS_URI" not in env and "127.0.0.1" in where
    assert cyclone_config(discovery_options_from_env(env), env, pid=1) == RMW_LOCALHOST + PIN
    wide, _ = loopback_environment(31, "SUBNET")
    assert wide["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    with pytest.raises(ParameterError, match="ROS_AUTOMATIC_DISCOVERY_RANGE"):
        loopback_environment(31, "LAN")
    monkeypatch.setenv("ROS_SECURITY_ENABLE", "true")
    with pytest.raises(QuadsafeError, match="ROS_SECURITY_ENABLE"):
        loopback_environment(31)
