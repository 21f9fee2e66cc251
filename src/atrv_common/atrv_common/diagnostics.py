"""Plain-dict health reports turned into diagnostic_msgs at the node edge."""

from __future__ import annotations

from collections.abc import Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

# DiagnosticStatus levels are byte fields; these are their integer values.
OK, WARN, ERROR, STALE = 0, 1, 2, 3


def status(name: str, hardware_id: str, level: int, message: str,
           values: Mapping[str, object] | None = None) -> DiagnosticStatus:
    """One DiagnosticStatus; values are stringified in insertion order."""
    msg = DiagnosticStatus(level=bytes([level]), name=name, message=message,
                           hardware_id=hardware_id)
    msg.values = [KeyValue(key=str(k), value=str(v)) for k, v in (values or {}).items()]
    return msg


def array(stamp, statuses: list[DiagnosticStatus]) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = statuses
    return msg
