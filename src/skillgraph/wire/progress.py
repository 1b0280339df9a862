"""The sequencer's progress on the wire (``/sequencer/progress``), read from either message it has had.

The graph publishes ``skillgraph_interfaces/msg/SequencerProgress``; bags recorded before it
hold a ``diagnostic_msgs/DiagnosticArray`` with one status whose key/values said the same.
:func:`progress_values` gives the same key/value strings for both (rclpy's messages or
rosbags'), so the report page and the video overlay read old and new bags alike. ROS-free.
"""

from __future__ import annotations

from typing import Any

__all__ = ["ended_label", "progress_values"]


def ended_label(skill: str, success: bool) -> str:
    """``"A:success"`` / ``"A:failure"``; ``""`` when no skill ended (``skill == ""``)."""
    return f"{skill}:{'success' if success else 'failure'}" if skill else ""


def progress_values(msg: Any) -> dict[str, str] | None:
    """task, active, index, step, state, ended, entering of a progress message as strings;
    None for a DiagnosticArray that is not the sequencer's shape (not one status)."""
    if hasattr(msg, "status"):
        if len(msg.status) != 1:
            return None
        return {kv.key: kv.value for kv in msg.status[0].values}
    return {"task": msg.task, "active": msg.active_skill, "index": str(int(msg.skill_index)),
            "step": str(int(msg.step)), "state": msg.state, "ended": ended_label(msg.ended_skill, msg.ended_success),
            "entering": "1" if msg.entering else "0"}
