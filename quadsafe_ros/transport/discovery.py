"""The ROS 2 graph on plain DDS: ``ros_discovery_info`` (what ``ros2 node list`` reads).

rmw_cyclonedds publishes, per DDS participant, one
``rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_`` sample on the DDS topic
``ros_discovery_info`` (no ``rt/`` prefix): the participant's GUID and, for every node
in it, its namespace, name and the GUIDs of its readers and writers. The writer QoS
mirrors rmw_cyclonedds' graph writer: reliable, transient-local, keep-last 1 with a
durability service of depth 1, no auto-dispose, XCDR1, and the type hash in USER_DATA.

Field order and types come from Jazzy's rmw_dds_common .msg files (through rosbags):
Gid is ``char[16] data``; NodeEntitiesInfo is ``string<=256 node_namespace,
string<=256 node_name, Gid[] reader_gid_seq, Gid[] writer_gid_seq``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from quadsafe_ros.transport.messages.types import idl_class, type_hash

__all__ = ["DISCOVERY_TOPIC", "DISCOVERY_TYPE", "NodeEntities", "discovery_qos", "participant_entities_info"]

DISCOVERY_TOPIC = "ros_discovery_info"
DISCOVERY_TYPE = "rmw_dds_common/msg/ParticipantEntitiesInfo"


@dataclass
class NodeEntities:
    """One node as the graph sees it: namespace ('/' or '/cf1'), name, reader/writer GUIDs."""

    namespace: str
    name: str
    reader_gids: list[bytes]
    writer_gids: list[bytes]


def _gid(raw: bytes) -> Any:
    if len(raw) != 16:
        raise ValueError(f"a DDS GUID has 16 bytes, got {len(raw)}")
    return idl_class("rmw_dds_common/msg/Gid")(data=list(raw))


def participant_entities_info(participant_gid: bytes, nodes: Iterable[NodeEntities]) -> Any:
    """The ParticipantEntitiesInfo sample for a participant and its nodes."""
    node_cls = idl_class("rmw_dds_common/msg/NodeEntitiesInfo")
    info_cls = idl_class(DISCOVERY_TYPE)
    return info_cls(
        gid=_gid(participant_gid),
        node_entities_info_seq=[
            node_cls(
                node_namespace=n.namespace,
                node_name=n.name,
                reader_gid_seq=[_gid(g) for g in n.reader_gids],
                writer_gid_seq=[_gid(g) for g in n.writer_gids],
            )
            for n in nodes
        ],
    )


def discovery_qos(*, writer: bool) -> Any:
    """QoS of the ros_discovery_info writer/reader (as rmw_cyclonedds creates them)."""
    from cyclonedds.qos import Policy, Qos
    from cyclonedds.util import duration

    policies = [
        Policy.Reliability.Reliable(max_blocking_time=duration(infinite=True)),
        Policy.Durability.TransientLocal,
        Policy.History.KeepLast(1),
        Policy.Userdata(data=f"typehash={type_hash(DISCOVERY_TYPE)};".encode()),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    ]
    if writer:
        policies += [
            Policy.DurabilityService(
                cleanup_delay=0,
                history=Policy.History.KeepLast(1),
                max_samples=-1,
                max_instances=-1,
                max_samples_per_instance=-1,
            ),
            Policy.WriterDataLifecycle(autodispose=False),
        ]
    return Qos(*policies)


def decode_nodes(info: Any) -> list[tuple[str, str]]:
    """[(namespace, name)] of the nodes in a ParticipantEntitiesInfo sample."""
    return [(n.node_namespace, n.node_name) for n in info.node_entities_info_seq]
