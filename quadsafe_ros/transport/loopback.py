"""Local graphs: every node a process on this machine, discovery kept on this host.

``quadsafe sil`` and the graph benchmark run their nodes as separate processes on one
machine: :func:`loopback_environment` gives them ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
(the DDS backend then configures Cyclone as rmw_cyclonedds does, plus the loopback pin of
discovery_options.py: multicast off, unicast peer localhost, advertised and sent from
127.0.0.1), a domain id and the DDS backend.

:data:`CYCLONE_LOOPBACK_XML` is the same idea as a Cyclone file (the multi-process tests'
and the DDS benchmark's CYCLONEDDS_URI). Either way Cyclone 11.0.1 binds its unicast
*receive* sockets to 0.0.0.0 (it has no option to bind them to the interface); what keeps
the graph on this host is that the participant advertises, sends and discovers on loopback
only (docs/lab_network.md).
"""

from __future__ import annotations

import os
from pathlib import Path

from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.transport.cyclone_domain import SECURITY_REFUSAL
from quadsafe_ros.transport.discovery_options import DISCOVERY_RANGES, discovery_options_from_env, security_enabled

__all__ = ["CYCLONE_LOOPBACK_XML", "loopback_environment", "write_loopback_config"]

CYCLONE_LOOPBACK_XML = """<?xml version="1.0" encoding="UTF-8"?>
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>40</MaxAutoParticipantIndex>
      <Peers><Peer address="127.0.0.1"/></Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
"""


def write_loopback_config(config_dir: str | os.PathLike[str], name: str = "cyclonedds_loopback.xml") -> Path:
    """Write the loopback configuration into ``config_dir``; returns its path."""
    cfg = Path(config_dir) / name
    cfg.parent.mkdir(parents=True, exist_ok=True)
    cfg.write_text(CYCLONE_LOOPBACK_XML, encoding="utf-8")
    return cfg.resolve()


def loopback_environment(domain_id: int, discovery_range: str = "LOCALHOST") -> tuple[dict[str, str], str]:
    """(environment for a local graph's processes, a description of its discovery).

    ROS_AUTOMATIC_DISCOVERY_RANGE is set to ``discovery_range`` (LOCALHOST unless the caller
    widens it) and the deprecated ROS_LOCALHOST_ONLY is dropped, so the choice holds; a
    CYCLONEDDS_URI or ROS_STATIC_PEERS already set is the user's and is combined as
    rmw_cyclonedds combines it. The processes use the DDS backend, so ROS_SECURITY_ENABLE=true
    is refused (cyclone_domain.py).
    """
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not 0 <= domain_id <= 232:
        raise ParameterError("domain", f"must be a DDS domain id in 0..232, got {domain_id!r}")
    if discovery_range not in DISCOVERY_RANGES:
        raise ParameterError(
            "ROS_AUTOMATIC_DISCOVERY_RANGE", f"must be one of {', '.join(DISCOVERY_RANGES)}, got {discovery_range!r}"
        )
    env = dict(os.environ)
    if security_enabled(env):
        raise QuadsafeError(SECURITY_REFUSAL)
    env.pop("ROS_LOCALHOST_ONLY", None)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery_range
    options = discovery_options_from_env(env)  # refuses a bad ROS_STATIC_PEERS before any process starts
    where = f"ROS_AUTOMATIC_DISCOVERY_RANGE={discovery_range}"
    if discovery_range == "LOCALHOST" and not env.get("CYCLONEDDS_URI"):
        where += " (no multicast, unicast to localhost, advertised and sent from 127.0.0.1)"
    if options.static_peers:
        where += f", ROS_STATIC_PEERS={';'.join(options.static_peers)}"
    if env.get("CYCLONEDDS_URI"):
        where += f", then CYCLONEDDS_URI={env['CYCLONEDDS_URI']}"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["QUADSAFE_TRANSPORT"] = "dds"
    env["PYTHONUNBUFFERED"] = "1"
    return env, where
