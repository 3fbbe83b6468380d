# Robot config for the Unitree G1 (29 DoF; URDF g1_29dof_rev_1_0.urdf from
# unitreerobotics/unitree_ros, kinematics only).
# Use: ipmcal robot path/to/g1_29dof_rev_1_0.urdf --config this file.
#
# The G1 has no neck: its RealSense D435 is fixed to the torso, and the waist
# joints (waist_yaw/roll/pitch_joint, between the pelvis and the torso) point
# it. The IMU used is the one in the torso, above the waist; the legs hang off
# the pelvis, the root link. Detection (`ipmcal robot` without --config) finds
# the same, and says so.
format: ipm-calibration-robot
version: 1
urdf: g1_29dof_rev_1_0.urdf      # overridden by the URDF given on the command line
torso_frame: torso_link          # the IMU's body, above the waist joints
imu_frame: imu_in_torso          # not imu_in_pelvis
camera_frame: d435_link          # body convention (x forward), pitched 47.6 deg down
camera_convention: body
# no sole links: the sole point is 35 mm below the ankle roll link, 35 mm ahead
# (the centre of the lowest collision spheres of the foot)
sole_frames: [left_ankle_roll_link, right_ankle_roll_link]
sole_offset: [0.035, 0.0, -0.035]
# no neck_yaw_joint / neck_pitch_joint: the default offset set is torso roll and
# pitch plus the camera-mount offsets the data can tell apart (offsets: auto)
offsets: auto
