"""ROS 2 names: validation and resolution of node names, namespaces and topics.

Rules follow rmw's validate_node_name / validate_namespace / validate_full_topic_name
and rcl's expansion (design.ros2.org "Topic and Service name mapping to DDS"):
a relative topic gets the node namespace, ``~`` is the node's private namespace
(``<namespace>/<node>``), and the DDS topic is ``rt`` + the fully qualified name.
"""

from __future__ import annotations

import re

from quadsafe_ros.errors import ParameterError

__all__ = [
    "dds_topic_name",
    "fully_qualified_node_name",
    "normalize_namespace",
    "resolve_topic",
    "validate_node_name",
]

_NODE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def validate_node_name(name: str) -> str:
    """A node name: non-empty, [A-Za-z0-9_], not starting with a digit, no '/'."""
    if not isinstance(name, str) or not _NODE_NAME.match(name):
        raise ParameterError(
            "node name", f"{name!r} is invalid: use letters, digits and '_' only, not starting with a digit"
        )
    return name


def normalize_namespace(namespace: str) -> str:
    """'' -> '/', 'cf1' -> '/cf1', '/cf1/' is rejected; tokens validated as in rmw."""
    if not isinstance(namespace, str):
        raise ParameterError("namespace", f"must be a string, got {namespace!r}")
    if namespace in ("", "/"):
        return "/"
    ns = namespace if namespace.startswith("/") else "/" + namespace
    if ns.endswith("/"):
        raise ParameterError("namespace", f"{namespace!r} must not end with '/'")
    for token in ns[1:].split("/"):
        if not _TOKEN.match(token):
            raise ParameterError("namespace", f"{namespace!r} has an invalid token {token!r}")
    return ns


def fully_qualified_node_name(namespace: str, name: str) -> str:
    """'/cf1' + 'controller' -> '/cf1/controller'; '/' + 'x' -> '/x'."""
    ns = normalize_namespace(namespace)
    validate_node_name(name)
    return f"/{name}" if ns == "/" else f"{ns}/{name}"


def resolve_topic(topic: str, namespace: str, node_name: str) -> str:
    """Expand a topic name to its fully qualified form, as rcl_expand_topic_name does.

    'pose' in '/cf1' -> '/cf1/pose'; '/clock' stays; '~/status' on node 'ctl' in '/cf1'
    -> '/cf1/ctl/status'. Raises ParameterError naming the topic when it is invalid.
    """
    if not isinstance(topic, str) or not topic:
        raise ParameterError("topic", f"must be a non-empty string, got {topic!r}")
    ns = normalize_namespace(namespace)
    if topic.startswith("~"):
        rest = topic[1:]
        if rest and not rest.startswith("/"):
            raise ParameterError("topic", f"{topic!r}: '~' must be followed by '/' or end the name")
        base = fully_qualified_node_name(ns, node_name)
        full = base + rest
    elif topic.startswith("/"):
        full = topic
    else:
        full = (ns.rstrip("/") + "/" + topic) if ns != "/" else "/" + topic
    if full != "/" and full.endswith("/"):
        raise ParameterError("topic", f"{topic!r} must not end with '/'")
    tokens = full[1:].split("/")
    for token in tokens:
        if not _TOKEN.match(token):
            raise ParameterError(
                "topic", f"{topic!r} has an invalid token {token!r} (letters, digits, '_'; not starting with a digit)"
            )
    return full


def dds_topic_name(fully_qualified: str) -> str:
    """'/cf1/pose' -> 'rt/cf1/pose' (ROS topics live under the 'rt' prefix on DDS)."""
    if not fully_qualified.startswith("/"):
        raise ParameterError("topic", f"{fully_qualified!r} is not fully qualified")
    return "rt" + fully_qualified
