"""quadsafe_msgs/OperatorCommand and quadsafe_msgs/Heartbeat: the operator's commands and the nodes' liveness."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.transport.messages.common import MessageFactory, set_header

__all__ = [
    "HEARTBEAT",
    "OPERATOR_COMMAND",
    "OPERATOR_COMMANDS",
    "OperatorRequest",
    "heartbeat_msg",
    "operator_command_from_msg",
    "operator_command_msg",
]

OPERATOR_COMMAND = "quadsafe_msgs/msg/OperatorCommand"
HEARTBEAT = "quadsafe_msgs/msg/Heartbeat"
OPERATOR_COMMANDS: dict[str, int] = {"go": 1, "abort": 2, "emergency": 3}
"""Command name -> the message's constant (GO, ABORT, EMERGENCY)."""
_NAMES = {v: k for k, v in OPERATOR_COMMANDS.items()}
MAX_SENDER = 200  # characters of ``sender`` kept for the log


@dataclass(frozen=True)
class OperatorRequest:
    command: str  # "go", "abort" or "emergency"
    nonce: int
    sender: str


def operator_command_msg(node: MessageFactory, t: float, command: str, nonce: int, sender: str) -> Any:
    """OperatorCommand stamped t; ``command`` one of :data:`OPERATOR_COMMANDS`."""
    if command not in OPERATOR_COMMANDS:
        raise ParameterError("operator.command", f"must be one of {sorted(OPERATOR_COMMANDS)}, got {command!r}")
    if isinstance(nonce, bool) or not isinstance(nonce, int) or not 0 <= nonce < 2**64:
        raise ParameterError("operator.nonce", f"must be an integer in [0, 2^64), got {nonce!r}")
    msg = node.message(OPERATOR_COMMAND)()
    set_header(node, msg, t, "")
    msg.command = OPERATOR_COMMANDS[command]
    msg.nonce = nonce
    msg.sender = sender
    return msg


def operator_command_from_msg(msg: Any) -> OperatorRequest:
    """OperatorCommand -> OperatorRequest; an unknown command is a ParameterError naming the field."""
    code = int(msg.command)
    if code not in _NAMES:
        raise ParameterError("OperatorCommand.command", f"unknown command {code} (GO=1, ABORT=2, EMERGENCY=3)")
    return OperatorRequest(_NAMES[code], int(msg.nonce), str(msg.sender)[:MAX_SENDER])


def heartbeat_msg(node: MessageFactory, t: float, *, role: str, node_name: str, state: int, sequence: int) -> Any:
    """Heartbeat stamped t (the sender's ROS time) from ``node_name`` in ``role``."""
    msg = node.message(HEARTBEAT)()
    set_header(node, msg, t, "")
    msg.role = role
    msg.node = node_name
    msg.state = int(state) & 0xFF
    msg.sequence = int(sequence) % 2**32
    return msg
