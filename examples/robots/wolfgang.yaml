# Robot config for the Hamburg Bit-Bots Wolfgang-OP (URDF: github.com/bit-bots/bitbots_main,
# wolfgang_description/urdf/robot.urdf). Use: ipmcal robot path/to/wolfgang.urdf --config this file.
format: ipm-calibration-robot
version: 1
urdf: wolfgang.urdf             # overridden by the URDF given on the command line
torso_frame: torso
imu_frame: imu_frame_uncalibrated
camera_frame: camera_optical_frame_uncalibrated
camera_convention: optical
sole_frames: [l_sole, r_sole]
neck_yaw_joint: HeadPan
neck_pitch_joint: HeadTilt
