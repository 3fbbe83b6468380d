# Robot config (version 2) of the bundled kid-size robot with a second camera:
# kidsize_two_cameras.urdf is robot_description/bundled/kidsize.urdf plus the link
# bottom_camera_optical on the head, 4 cm lower than the top camera and pitched
# 40 deg down (a Standard Platform League robot's top and bottom cameras).
# Use: ipmcal simulate --robot examples/robots/kidsize_two_cameras.urdf
#        --config examples/robots/kidsize_two_cameras.yaml --cameras top,bottom OUT
format: ipm-calibration-robot
version: 2
urdf: kidsize_two_cameras.urdf
torso_frame: torso
imu_frame: imu_link
cameras:
  top: {frame: camera_optical, convention: optical}
  bottom: {frame: bottom_camera_optical, convention: optical}
sole_frames: [l_sole, r_sole]
neck_yaw_joint: neck_yaw
neck_pitch_joint: neck_pitch
# the default (auto): torso_roll, torso_pitch, top/camera_roll, neck_pitch, neck_yaw,
# bottom/camera_roll, bottom/camera_pitch, bottom/camera_yaw
