"""DDS endpoint plumbing shared by the DDS backend's topics and services.

- :func:`dds_qos`: a :class:`QosProfile` as the Cyclone QoS rmw_cyclonedds gives a reader or
  writer (explicit policies, USER_DATA ``typehash=RIHS01_...;``, XCDR1);
- :func:`raw_take`: samples as raw CDR, deserialised by the caller one by one;
- :func:`user_data_value`: one ``key=value;`` entry of an endpoint's USER_DATA.
"""

from __future__ import annotations

from typing import Any

from quadsafe_ros.transport.messages.types import type_hash
from quadsafe_ros.transport.qos import QosProfile

__all__ = ["dds_qos", "raw_take", "user_data_value"]


def dds_qos(profile: QosProfile, type_name: str, *, writer: bool, user_data: str = "") -> Any:
    """The Cyclone QoS for a ROS profile, as rmw_cyclonedds sets it (see dds_backend's docstring).

    ``user_data`` goes ahead of ``typehash=...;`` (a service endpoint's ``serviceid=...;``).
    """
    from cyclonedds.qos import Policy, Qos
    from cyclonedds.util import duration

    infinite = duration(infinite=True)
    policies: list[Any] = [
        Policy.Reliability.Reliable(max_blocking_time=infinite)
        if profile.reliability == "reliable"
        else Policy.Reliability.BestEffort,
        Policy.Durability.TransientLocal if profile.durability == "transient_local" else Policy.Durability.Volatile,
        Policy.History.KeepLast(profile.depth),
        Policy.Deadline(deadline=infinite),
        Policy.Lifespan(lifespan=infinite),
        Policy.Liveliness.Automatic(lease_duration=infinite),
        Policy.Userdata(data=f"{user_data}typehash={type_hash(type_name)};".encode()),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    ]
    if writer and profile.durability == "transient_local":
        policies.append(
            Policy.DurabilityService(
                cleanup_delay=0,
                history=Policy.History.KeepLast(profile.depth),
                max_samples=-1,
                max_instances=-1,
                max_samples_per_instance=-1,
            )
        )
    return Qos(*policies)


def raw_take(reader: Any, mask: int, n: int) -> list[tuple[bytes, Any]]:
    """Take up to n samples as (raw CDR with header, SampleInfo), without deserialising.

    DataReader.take() deserialises a whole batch and one malformed sample would lose
    the others, so we use the same C call it uses and deserialise sample by sample.
    """
    from cyclonedds._clayer import ddspy_take

    ret = ddspy_take(reader._ref, mask, n)
    if isinstance(ret, int):
        from cyclonedds.core import DDSException

        raise DDSException(ret, "Occurred while taking data")
    return ret


def user_data_value(qos: Any, key: str) -> str | None:
    """The value of ``key`` in a discovered endpoint's USER_DATA (``k=v;k2=v2;``), or None.

    Parsed as rmw_cyclonedds' ``parse_user_data`` does: entries split on ';', key and value on
    the first '='.
    """
    from cyclonedds.qos import Policy

    try:
        raw = qos[Policy.Userdata].data
    except (KeyError, TypeError, AttributeError):
        return None
    for entry in bytes(raw).decode("utf-8", errors="replace").split(";"):
        k, sep, v = entry.partition("=")
        if sep and k == key:
            return v
    return None
