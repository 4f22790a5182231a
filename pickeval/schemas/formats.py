"""The names of log formats, one vocabulary for the cell that writes logs and the readers."""

from __future__ import annotations

from enum import StrEnum

__all__ = ["WRITABLE_FORMATS", "LogFormat"]


class LogFormat(StrEnum):
    ROS1 = "ros1"  # a ROS 1 bag (.bag)
    ROS2_MCAP = "ros2-mcap"  # a rosbag2 with MCAP storage, or a ROS 2 profile MCAP file
    ROS2_SQLITE3 = "ros2-sqlite3"  # a rosbag2 with sqlite3 storage (.db3)
    ROS2_MIXED = "ros2-mixed"  # a rosbag2 whose storage files are of both kinds
    MCAP = "mcap"  # an MCAP file of another profile


WRITABLE_FORMATS: tuple[LogFormat, ...] = (LogFormat.ROS2_MCAP, LogFormat.ROS2_SQLITE3, LogFormat.ROS1)
"""What the synthetic cell writes."""
