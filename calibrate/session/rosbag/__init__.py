"""Calibration datasets from ROS 2 bags (sqlite3 or MCAP), read with the pure-Python ``rosbags``.

``import_bag`` turns one recording of the robot on the carpet into a dataset
(docs/dataset-format.md) with its images, then detects the markers: version 2
with the joint states as joints.csv (default), else version 1. What is read
(docs/ros2-bags.md):

- images: ``sensor_msgs/Image`` (mono8, rgb8, bgr8, rgba8, bgra8, 8-bit Bayer,
  yuv422) stored as grey PNG, or ``sensor_msgs/CompressedImage`` (png, jpeg)
  stored byte for byte;
- intrinsics: ``sensor_msgs/CameraInfo`` (every message must agree), or a file;
- joints: ``sensor_msgs/JointState``; a message may carry any subset of the joints;
- IMU: ``sensor_msgs/Imu``: its orientation field (dataset ``orientation: frames``)
  or its raw gyro / accel samples (``orientation: imu``: the EKF runs at calibration).

Time: header stamps everywhere, never the bag's receive time. An image is
paired with the last sample at or before its stamp and the first one after:
joint positions are interpolated linearly, the orientation by SLERP. Every
joint and the IMU stream need a sample within ``max_pairing_gap`` on both sides
of the image (or one exactly at its stamp), else BagPairingError names the
image (with ``skip_unpaired`` the image is left out and counted). Dataset
stamps are seconds after ``ros2_bag.stamp_origin`` (a whole second of ROS time,
in dataset.yaml), so float64 keeps the nanoseconds.
"""

from robot_description.plumbing.faces import attach_stub

__getattr__, __dir__, __all__ = attach_stub(__name__, __file__)
