format: ipm-calibration-robot
version: 1
urdf: kidsize.urdf
torso_frame: torso
imu_frame: imu_link
camera_frame: camera_optical
camera_convention: optical
sole_frames: [l_sole, r_sole]
sole_offset: [0.0, 0.0, 0.0]
neck_yaw_joint: neck_yaw
neck_pitch_joint: neck_pitch
fixed_joints: {}
