"""ROS time: header stamps [ns] and their ``sec.nanosec`` text."""

from __future__ import annotations

from typing import Any

#: Nanoseconds per second.
NS = 1_000_000_000


def stamp_ns(header: Any) -> int:
    """Header stamp [ns of ROS time]."""
    return int(header.stamp.sec) * NS + int(header.stamp.nanosec)


def format_stamp(ns: int) -> str:
    """``sec.nanosec`` text of a ROS time [ns] (as ``ros2 topic echo`` shows it)."""
    sec, nanosec = divmod(int(ns), NS)
    return f"{sec}.{nanosec:09d}"
