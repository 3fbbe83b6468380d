# Robot config for the ROBOTIS OP3 (URDF: github.com/ROBOTIS-GIT/ROBOTIS-OP3-Common,
# op3_description). Use: ipmcal robot path/to/robotis_op3.urdf --config this file.
format: ipm-calibration-robot
version: 1
urdf: robotis_op3.urdf          # overridden by the URDF given on the command line
torso_frame: body_link
camera_frame: cam_link          # optical convention (rpy -pi/2 0 -pi/2 from head_tilt_link)
camera_convention: optical
# OP3 has no sole frames: the sole point is 30.5 mm below each ankle roll link
sole_frames: [l_ank_roll_link, r_ank_roll_link]
sole_offset: [0.0, 0.0, -0.0305]
neck_yaw_joint: head_pan
neck_pitch_joint: head_tilt
