"""Cyclone DDS pinned to loopback: the configuration every local graph here shares.

``quadsafe sil``, the DDS benchmarks and the multi-process tests all run their nodes as
separate processes on one machine. Pinning Cyclone to 127.0.0.1 with multicast off and a
unicast peer on 127.0.0.1 keeps such a graph on this host (no traffic leaves it) and makes
discovery independent of the machine's network interfaces.
"""

from __future__ import annotations

import os
from pathlib import Path

from quadsafe_ros.errors import ParameterError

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


def loopback_environment(domain_id: int, config_dir: str | os.PathLike[str]) -> tuple[dict[str, str], str]:
    """(environment for a local graph's processes, where its Cyclone configuration comes from).

    A CYCLONEDDS_URI already set is the user's choice and is kept; otherwise the loopback
    configuration is written into ``config_dir``. The processes use the DDS backend.
    """
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not 0 <= domain_id <= 232:
        raise ParameterError("domain", f"must be a DDS domain id in 0..232, got {domain_id!r}")
    env = dict(os.environ)
    if env.get("CYCLONEDDS_URI"):
        where = f"CYCLONEDDS_URI={env['CYCLONEDDS_URI']}"
    else:
        cfg = write_loopback_config(config_dir)
        env["CYCLONEDDS_URI"] = cfg.as_uri()
        where = f"loopback (127.0.0.1, no multicast; {cfg})"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["QUADSAFE_TRANSPORT"] = "dds"
    env["PYTHONUNBUFFERED"] = "1"
    return env, where
