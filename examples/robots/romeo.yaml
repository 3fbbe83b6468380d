# Robot config for Aldebaran Romeo (romeo_small.urdf from ros-aldebaran/romeo_robot,
# kinematics only). Use: ipmcal robot path/to/romeo_small.urdf --config this file.
#
# Romeo has several cameras (CameraLeft/Right, the eye cameras, a depth camera):
# this config calibrates CameraLeft_frame; give another camera_frame for the
# others. Its head has four joints after the trunk joint TrunkYaw: NeckYaw,
# NeckPitch, HeadPitch, HeadRoll. The paper's neck yaw and pitch offsets go on
# NeckYaw and NeckPitch; the zeros of the others can be added as joint:<name>
# offsets (HeadPitch is hard to tell apart from NeckPitch: both tilt the head).
format: ipm-calibration-robot
version: 1
urdf: romeo_small.urdf           # overridden by the URDF given on the command line
torso_frame: body                # the IMU's body, on the root side of TrunkYaw
imu_frame: ImuTorsoAccelerometer_frame
camera_frame: CameraLeft_frame   # body convention (x forward)
camera_convention: body
sole_frames: [l_sole, r_sole]
neck_yaw_joint: NeckYaw
neck_pitch_joint: NeckPitch
