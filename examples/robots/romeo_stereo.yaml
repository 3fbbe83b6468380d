# Robot config (version 2) for Aldebaran Romeo's two front cameras (romeo_small.urdf
# from ros-aldebaran/romeo_robot): CameraLeft_frame and CameraRight_frame, calibrated
# in one solve (romeo.yaml calibrates CameraLeft_frame alone).
# Use: ipmcal robot path/to/romeo_small.urdf --config this file.
format: ipm-calibration-robot
version: 2
urdf: romeo_small.urdf           # overridden by the URDF given on the command line
torso_frame: body
imu_frame: ImuTorsoAccelerometer_frame
cameras:
  left: {frame: CameraLeft_frame, convention: body}
  right: {frame: CameraRight_frame, convention: body}
sole_frames: [l_sole, r_sole]
neck_yaw_joint: NeckYaw
neck_pitch_joint: NeckPitch
# the default (auto): torso_roll, torso_pitch, left/camera_roll, neck_pitch, neck_yaw,
# right/camera_roll, right/camera_pitch, right/camera_yaw
