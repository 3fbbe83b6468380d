"""A recording session: the dataset (types, reader, writer, checks), the joint stream,
the binding to the robot, and ROS 2 bags (``rosbag``)."""

from robot_description.plumbing.faces import attach_stub

__getattr__, __dir__, __all__ = attach_stub(__name__, __file__)
