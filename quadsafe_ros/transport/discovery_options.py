"""How far a process's DDS discovery reaches: ROS 2 Jazzy's discovery variables, as rcl and rmw_cyclonedds read them.

Backend-neutral (environment and strings only, no cyclonedds import): the DDS backend and
the bag recorder build their Cyclone domain from it (cyclone_domain.py); under rclpy, rcl
and rmw_cyclonedds_cpp read the same variables themselves.

What rcl 9.2 (``discovery_options.c``, ``init.c``, ``localhost.c``) does with the environment:

- ``ROS_AUTOMATIC_DISCOVERY_RANGE``: ``OFF``, ``LOCALHOST``, ``SUBNET`` or ``SYSTEM_DEFAULT``
  (case-sensitive); unset or empty = ``SUBNET``; any other value logs a warning naming the
  variable and means ``LOCALHOST``.
- ``ROS_STATIC_PEERS``: addresses separated by ``;`` (read unless the range is ``OFF``);
  one longer than 255 characters is skipped with a warning.
- ``ROS_LOCALHOST_ONLY`` (deprecated, warns when set): a value starting with ``1`` means
  ``LOCALHOST`` and no static peers, whatever the two variables above say; any other
  non-empty value leaves them in force.

What rmw_cyclonedds_cpp 2.2 (jazzy, ``rmw_node.cpp`` ``check_create_domain``) makes of it is
one configuration fragment put *before* the user's ``CYCLONEDDS_URI`` (later sources win):

================  ==============  ==================  =========  ============================
range             AllowMulticast  Peers               Index      note
================  ==============  ==================  =========  ============================
SYSTEM_DEFAULT    (no fragment)   (static peers       -          Cyclone's defaults; a warning
                                  ignored)                       when static peers are given
SUBNET            (default)       static peers        auto, 32   multicast discovery
LOCALHOST         false           localhost + static  auto, 32   unicast to this host (and the
                                                                 static peers) only
OFF               false           none                none       ``<Tag>ros_discovery_off_PID``
================  ==============  ==================  =========  ============================

rmw_cyclonedds does not pin the network interface for ``LOCALHOST``: its participant still
advertises and sends from the machine's external address. :func:`cyclone_config` adds one
fragment of our own after rmw's for ``LOCALHOST`` when the user gave no ``CYCLONEDDS_URI``
(whose network settings are then the user's) and no static peers (which must stay
reachable): ``NetworkInterface 127.0.0.1``, so the participant advertises and sends from
loopback only. (Not ``DontRoute``: a loopback socket with SO_DONTROUTE cannot reach an
rmw_cyclonedds participant on this host, which advertises the machine's external address.)
Cyclone 11.0.1 (the one the cyclonedds Python package ships) still binds its unicast
*receive* sockets to 0.0.0.0 in every configuration (``ddsi_udp_create_conn``:
``bind_to_any`` for receiving); it does not take part in discovery with a participant it
cannot reach on its interfaces (docs/lab_network.md: measured from another network
namespace).

A static peer is written into the XML as rmw does, so it must be a host name or address
(optionally with a port): anything else is refused naming ``ROS_STATIC_PEERS``, rather than
letting a quote or an angle bracket rewrite the configuration.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass

from quadsafe_ros.errors import ParameterError

__all__ = [
    "DISCOVERY_RANGES",
    "DiscoveryOptions",
    "cyclone_config",
    "discovery_options_from_env",
    "rmw_config_fragment",
    "rmw_loopback_uri",
    "security_enabled",
]

DISCOVERY_RANGES = ("OFF", "LOCALHOST", "SUBNET", "SYSTEM_DEFAULT")
_RANGE_VAR = "ROS_AUTOMATIC_DISCOVERY_RANGE"
_PEERS_VAR = "ROS_STATIC_PEERS"
_LOCALHOST_VAR = "ROS_LOCALHOST_ONLY"
_PEER_MAX_CHARS = 255  # RMW_DISCOVERY_OPTIONS_STATIC_PEERS_MAX_LENGTH - 1
# A host name, an IPv4 address, or an IPv6 address in brackets (scope %ifname allowed),
# optionally with :port; Cyclone's Peer/@Address takes these.
_PEER_RE = re.compile(r"^(?:[A-Za-z0-9](?:[A-Za-z0-9.\-_]*)|\[[0-9A-Fa-f:.%A-Za-z]+\]|[0-9A-Fa-f:]+)(?::[0-9]{1,5})?$")
_LOOPBACK_FRAGMENT = (
    "<CycloneDDS><Domain><General>"
    '<Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>'
    "</General></Domain></CycloneDDS>,"
)


@dataclass(frozen=True)
class DiscoveryOptions:
    """The discovery range and static peers in force, and what rcl would have warned about."""

    range: str
    static_peers: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.range not in DISCOVERY_RANGES:
            raise ParameterError(_RANGE_VAR, f"must be one of {', '.join(DISCOVERY_RANGES)}, got {self.range!r}")
        for peer in self.static_peers:
            _check_peer(peer)


def _check_peer(peer: str) -> None:
    if not _PEER_RE.match(peer):
        raise ParameterError(
            _PEERS_VAR, f"{peer!r} is not a host name or address (optionally :port); peers are separated by ';'"
        )


def _static_peers(raw: str, warnings: list[str]) -> tuple[str, ...]:
    peers: list[str] = []
    for item in raw.split(";"):
        peer = item.strip()
        if not peer:
            continue
        if len(peer) > _PEER_MAX_CHARS:
            warnings.append(
                f"Static peer {peer[:40]}... specified to '{_PEERS_VAR}' is too long "
                f"(maximum of {_PEER_MAX_CHARS}); skipping"
            )
            continue
        _check_peer(peer)
        peers.append(peer)
    return tuple(peers)


def discovery_options_from_env(env: Mapping[str, str] | None = None) -> DiscoveryOptions:
    """The discovery options rcl derives from the environment (module docstring)."""
    env = os.environ if env is None else env
    warnings: list[str] = []
    localhost_only = env.get(_LOCALHOST_VAR, "")
    if localhost_only:
        warnings.append(
            f"{_LOCALHOST_VAR} is deprecated but still honored if it is enabled. "
            f"Use {_RANGE_VAR} and {_PEERS_VAR} instead."
        )
        if localhost_only.startswith("1"):
            warnings.append(f"'{_LOCALHOST_VAR}' is enabled, '{_RANGE_VAR}' and '{_PEERS_VAR}' will be ignored.")
            return DiscoveryOptions("LOCALHOST", (), tuple(warnings))
        warnings.append(f"'{_LOCALHOST_VAR}' is disabled, '{_RANGE_VAR}' and '{_PEERS_VAR}' will be used.")
    raw_range = env.get(_RANGE_VAR, "")
    if raw_range == "":
        discovery_range = "SUBNET"
    elif raw_range in DISCOVERY_RANGES:
        discovery_range = raw_range
    else:
        warnings.append(
            f"Invalid value {raw_range!r} specified for '{_RANGE_VAR}' (one of {', '.join(DISCOVERY_RANGES)}), "
            "assuming localhost only"
        )
        discovery_range = "LOCALHOST"
    raw_peers = env.get(_PEERS_VAR, "")
    if discovery_range == "OFF":
        if raw_peers.strip(";").strip():
            warnings.append(f"{_RANGE_VAR} is set to OFF, but found static peers in {_PEERS_VAR}: they are ignored.")
        return DiscoveryOptions("OFF", (), tuple(warnings))
    peers = _static_peers(raw_peers, warnings)
    if discovery_range == "SYSTEM_DEFAULT" and peers:
        warnings.append(
            f"{len(peers)} static peers were specified, but discovery is set to use the RMW implementation "
            "default, so these static peers will be ignored."
        )
    return DiscoveryOptions(discovery_range, peers, tuple(warnings))


def rmw_config_fragment(options: DiscoveryOptions, pid: int | None = None) -> str:
    """The fragment rmw_cyclonedds_cpp (jazzy) puts before CYCLONEDDS_URI, character for character."""
    pid = os.getpid() if pid is None else pid
    if options.range == "SYSTEM_DEFAULT":
        return ""
    localhost_peer = options.range == "LOCALHOST"
    add_static_peers = options.range in ("SUBNET", "LOCALHOST")
    disable_multicast = options.range in ("LOCALHOST", "OFF")
    config = "<CycloneDDS><Domain>"
    if disable_multicast:
        config += "<General><AllowMulticast>false</AllowMulticast></General>"
    if options.range == "OFF":
        config += "<Discovery><ParticipantIndex>none</ParticipantIndex>"
        config += f"<Tag>ros_discovery_off_{pid}</Tag>"
    else:
        config += "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
        config += "<MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>"
    if (add_static_peers and options.static_peers) or localhost_peer:
        config += "<Peers>"
        if localhost_peer:
            config += '<Peer address="localhost"/>'
        for peer in options.static_peers if add_static_peers else ():
            config += f'<Peer address="{peer}"/>'
        config += "</Peers>"
    config += "</Discovery></Domain></CycloneDDS>,"
    return config


def cyclone_config(options: DiscoveryOptions, env: Mapping[str, str] | None = None, *, pid: int | None = None) -> str:
    """The whole Cyclone configuration of a participant: rmw's fragment, our loopback pin, CYCLONEDDS_URI.

    The loopback pin (``NetworkInterface 127.0.0.1``) is added for ``LOCALHOST`` only when
    there are no static peers (LOCALHOST with ROS_STATIC_PEERS means "this host and those",
    which a loopback-only participant could not reach) and CYCLONEDDS_URI is unset (a
    user's file owns the interfaces).
    """
    env = os.environ if env is None else env
    config = rmw_config_fragment(options, pid)
    user = env.get("CYCLONEDDS_URI", "")
    if options.range == "LOCALHOST" and not options.static_peers and not user:
        config += _LOOPBACK_FRAGMENT
    return config + user


def rmw_loopback_uri(env: Mapping[str, str] | None = None) -> str:
    """The CYCLONEDDS_URI that gives an rmw_cyclonedds process :func:`cyclone_config`'s configuration.

    rmw puts its own fragment before CYCLONEDDS_URI, so for ``LOCALHOST`` (no static peers, no
    CYCLONEDDS_URI of the user's) this is the loopback pin alone; otherwise "" (nothing to add).
    """
    env = os.environ if env is None else env
    options = discovery_options_from_env(env)
    if options.range == "LOCALHOST" and not options.static_peers and not env.get("CYCLONEDDS_URI", ""):
        return _LOOPBACK_FRAGMENT.rstrip(",")
    return ""


def security_enabled(env: Mapping[str, str] | None = None) -> bool:
    """True when ROS_SECURITY_ENABLE asks for SROS2 (rcl: exactly the string ``true``)."""
    env = os.environ if env is None else env
    return env.get("ROS_SECURITY_ENABLE", "") == "true"
