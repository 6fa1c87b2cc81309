"""The Cyclone DDS domain a process's participants join, configured as rmw_cyclonedds would configure it.

``DomainParticipant(domain_id)`` alone makes Cyclone create the domain from CYCLONEDDS_URI
and ignore ROS 2's discovery variables. :func:`acquire_domain` first creates the domain
with :func:`discovery_options.cyclone_config` (ROS_AUTOMATIC_DISCOVERY_RANGE,
ROS_STATIC_PEERS, ROS_LOCALHOST_ONLY, then CYCLONEDDS_URI), so the DDS backend's nodes and
the bag recorder discover exactly as far as an rclpy node in the same environment would.

A domain exists once per process and id; the lease is counted, and the domain is deleted
when the last holder releases it (deleting a domain deletes its participants, so never
earlier). A domain created in this process by other code first is joined as it is, with a
warning that the discovery variables were not applied to it.

SROS2 (ROS_SECURITY_ENABLE=true) is refused here: the cyclonedds Python package ships
libddsc without the DDS-Security plugins (libdds_security_auth/ac/crypto), so a
participant made here could only run unsecured next to nodes that believe the graph is
enforced. Run those nodes on rclpy instead (docs/lab_network.md).
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.transport.discovery_options import (
    DiscoveryOptions,
    cyclone_config,
    discovery_options_from_env,
    security_enabled,
)

__all__ = ["DomainLease", "SECURITY_REFUSAL", "acquire_domain"]

SECURITY_REFUSAL = (
    "ROS_SECURITY_ENABLE=true: the DDS backend cannot run SROS2 (the cyclonedds Python package has no "
    "DDS-Security plugins), and will not run unsecured in a secured graph; run the node on rclpy "
    "(source ROS 2 Jazzy; QUADSAFE_TRANSPORT=rclpy) or unset ROS_SECURITY_ENABLE"
)


@dataclass
class DomainLease:
    """A held reference to a configured domain: its id, options, config, and the warnings to log once."""

    domain_id: int
    options: DiscoveryOptions
    config: str
    warnings: list[str] = field(default_factory=list)
    _released: bool = False

    _lock: ClassVar[threading.Lock] = threading.Lock()
    _domains: ClassVar[dict[int, tuple[Any, str, int]]] = {}  # id -> (Domain | None, config, holders)

    def release(self) -> None:
        """Give the lease back; the last one deletes the domain (and with it any participant left)."""
        with self._lock:
            if self._released:
                return
            self._released = True
            entry = self._domains.get(self.domain_id)
            if entry is None:
                return
            domain, config, holders = entry
            if holders > 1:
                self._domains[self.domain_id] = (domain, config, holders - 1)
                return
            del self._domains[self.domain_id]
        if domain is not None:
            with contextlib.suppress(Exception):  # already gone with the interpreter's other entities
                domain.__del__()


def acquire_domain(domain_id: int, env: Mapping[str, str] | None = None) -> DomainLease:
    """Create (or join) this process's Cyclone domain ``domain_id`` configured from the environment."""
    env = os.environ if env is None else env
    if security_enabled(env):
        raise QuadsafeError(SECURITY_REFUSAL)
    options = discovery_options_from_env(env)
    config = cyclone_config(options, env)
    lease = DomainLease(domain_id, options, config, list(options.warnings))
    with DomainLease._lock:
        entry = DomainLease._domains.get(domain_id)
        if entry is not None:
            domain, held_config, holders = entry
            if held_config != config:
                # rmw_cyclonedds refuses a second node with other discovery options in one domain.
                raise QuadsafeError(
                    f"domain {domain_id}: already joined in this process with another discovery configuration "
                    f"({held_config!r}); one process cannot mix ROS_AUTOMATIC_DISCOVERY_RANGE/ROS_STATIC_PEERS "
                    "settings in one domain"
                )
            DomainLease._domains[domain_id] = (domain, config, holders + 1)
            lease.warnings = []  # already logged by the first holder
            return lease
        domain = _create_domain(domain_id, config, lease.warnings)
        DomainLease._domains[domain_id] = (domain, config, 1)
    return lease


def _create_domain(domain_id: int, config: str, warnings: list[str]) -> Any:
    from cyclonedds.core import DDSException
    from cyclonedds.domain import Domain

    try:
        return Domain(domain_id, config or None)
    except DDSException as exc:
        if "PRECONDITION" in str(exc).upper() or "ALREADY" in str(exc).upper():
            warnings.append(
                f"domain {domain_id} already exists in this process (created outside quadsafe_ros): joined as it "
                "is, without ROS_AUTOMATIC_DISCOVERY_RANGE/ROS_STATIC_PEERS"
            )
            return None
        raise QuadsafeError(
            f"Cyclone DDS refused the domain {domain_id} configuration built from ROS_AUTOMATIC_DISCOVERY_RANGE, "
            f"ROS_STATIC_PEERS and CYCLONEDDS_URI ({config!r}): {exc}"
        ) from exc
    except UnicodeEncodeError as exc:
        raise QuadsafeError(f"CYCLONEDDS_URI: Cyclone DDS takes an ASCII configuration ({exc})") from exc
