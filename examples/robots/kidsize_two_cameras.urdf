<?xml version="1.0"?>
<!-- ipmcal bundled kid-size humanoid "kidsize" (20 DOF). Written for ipmcal, Apache-2.0.
     Regenerate with tools/gen_kidsize.py. Standing straight, the soles are 0.310 m below the torso origin
     and the camera is 0.500 m above the ground. -->
<robot name="kidsize">
  <material name="grey"><color rgba="0.6 0.6 0.6 1"/></material>
  <link name="torso">
    <inertial>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.00392" ixy="0" ixz="0" iyy="0.00277" iyz="0" izz="0.00277"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><box size="0.09 0.14 0.14"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="imu_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.005"/>
      <inertia ixx="4.54167e-08" ixy="0" ixz="0" iyy="4.54167e-08" iyz="0" izz="8.33333e-08"/>
    </inertial>
  </link>
  <joint name="imu_joint" type="fixed">
    <parent link="torso"/>
    <child link="imu_link"/>
    <origin xyz="-0.02 0.0 0.05" rpy="0 0 0"/>
  </joint>
  <link name="l_hip_yaw_link">
    <inertial>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="5.41667e-06" ixy="0" ixz="0" iyy="5.41667e-06" iyz="0" izz="7.5e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.02"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="l_hip_roll_link">
    <inertial>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="1.2e-05" ixy="0" ixz="0" iyy="1.66667e-05" iyz="0" izz="1.66667e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <geometry><box size="0.04 0.03 0.03"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="l_thigh">
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.000333333" ixy="0" ixz="0" iyy="0.000333333" iyz="0" izz="6.66667e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.12"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="l_shank">
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.000260417" ixy="0" ixz="0" iyy="0.000260417" iyz="0" izz="4.08333e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><box size="0.035 0.035 0.12"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="l_ankle_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="7.5e-06" ixy="0" ixz="0" iyy="7.5e-06" iyz="0" izz="7.5e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.03"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="l_foot">
    <inertial>
      <origin xyz="0.01 0 -0.02" rpy="0 0 0"/>
      <mass value="0.12"/>
      <inertia ixx="6.8e-05" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.00026"/>
    </inertial>
    <visual>
      <origin xyz="0.01 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="0.14 0.08 0.02"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="l_sole">
  </link>
  <joint name="l_hip_yaw" type="revolute">
    <parent link="torso"/>
    <child link="l_hip_yaw_link"/>
    <origin xyz="0 0.05 -0.02" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.0" upper="1.0" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="l_hip_roll" type="revolute">
    <parent link="l_hip_yaw_link"/>
    <child link="l_hip_roll_link"/>
    <origin xyz="0 0 -0.02" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.8" upper="0.8" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="l_hip_pitch" type="revolute">
    <parent link="l_hip_roll_link"/>
    <child link="l_thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="1.0" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="l_knee" type="revolute">
    <parent link="l_thigh"/>
    <child link="l_shank"/>
    <origin xyz="0 0 -0.12" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="2.6" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="l_ankle_pitch" type="revolute">
    <parent link="l_shank"/>
    <child link="l_ankle_link"/>
    <origin xyz="0 0 -0.12" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.4" upper="1.4" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="l_ankle_roll" type="revolute">
    <parent link="l_ankle_link"/>
    <child link="l_foot"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.8" upper="0.8" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="l_sole_joint" type="fixed">
    <parent link="l_foot"/>
    <child link="l_sole"/>
    <origin xyz="0.01 0 -0.03" rpy="0 0 0"/>
  </joint>
  <link name="l_shoulder_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.04"/>
      <inertia ixx="6e-06" ixy="0" ixz="0" iyy="6e-06" iyz="0" izz="6e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.03"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="l_upper_arm">
    <inertial>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="9.08333e-05" ixy="0" ixz="0" iyy="9.08333e-05" iyz="0" izz="1.5e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.1"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="l_lower_arm">
    <inertial>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="7.26667e-05" ixy="0" ixz="0" iyy="7.26667e-05" iyz="0" izz="1.2e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.1"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <joint name="l_shoulder_pitch" type="revolute">
    <parent link="torso"/>
    <child link="l_shoulder_link"/>
    <origin xyz="0 0.085 0.10" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="l_shoulder_roll" type="revolute">
    <parent link="l_shoulder_link"/>
    <child link="l_upper_arm"/>
    <origin xyz="0 0.015 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.6" upper="0.3" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="l_elbow" type="revolute">
    <parent link="l_upper_arm"/>
    <child link="l_lower_arm"/>
    <origin xyz="0 0 -0.10" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.4" upper="0.2" effort="6.0" velocity="6.0"/>
  </joint>
  <link name="r_hip_yaw_link">
    <inertial>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="5.41667e-06" ixy="0" ixz="0" iyy="5.41667e-06" iyz="0" izz="7.5e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.02"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="r_hip_roll_link">
    <inertial>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="1.2e-05" ixy="0" ixz="0" iyy="1.66667e-05" iyz="0" izz="1.66667e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <geometry><box size="0.04 0.03 0.03"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="r_thigh">
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.000333333" ixy="0" ixz="0" iyy="0.000333333" iyz="0" izz="6.66667e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.12"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="r_shank">
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.000260417" ixy="0" ixz="0" iyy="0.000260417" iyz="0" izz="4.08333e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><box size="0.035 0.035 0.12"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="r_ankle_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="7.5e-06" ixy="0" ixz="0" iyy="7.5e-06" iyz="0" izz="7.5e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.03"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="r_foot">
    <inertial>
      <origin xyz="0.01 0 -0.02" rpy="0 0 0"/>
      <mass value="0.12"/>
      <inertia ixx="6.8e-05" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.00026"/>
    </inertial>
    <visual>
      <origin xyz="0.01 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="0.14 0.08 0.02"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="r_sole">
  </link>
  <joint name="r_hip_yaw" type="revolute">
    <parent link="torso"/>
    <child link="r_hip_yaw_link"/>
    <origin xyz="0 -0.05 -0.02" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.0" upper="1.0" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="r_hip_roll" type="revolute">
    <parent link="r_hip_yaw_link"/>
    <child link="r_hip_roll_link"/>
    <origin xyz="0 0 -0.02" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.8" upper="0.8" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="r_hip_pitch" type="revolute">
    <parent link="r_hip_roll_link"/>
    <child link="r_thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="1.0" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="r_knee" type="revolute">
    <parent link="r_thigh"/>
    <child link="r_shank"/>
    <origin xyz="0 0 -0.12" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="2.6" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="r_ankle_pitch" type="revolute">
    <parent link="r_shank"/>
    <child link="r_ankle_link"/>
    <origin xyz="0 0 -0.12" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.4" upper="1.4" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="r_ankle_roll" type="revolute">
    <parent link="r_ankle_link"/>
    <child link="r_foot"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.8" upper="0.8" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="r_sole_joint" type="fixed">
    <parent link="r_foot"/>
    <child link="r_sole"/>
    <origin xyz="0.01 0 -0.03" rpy="0 0 0"/>
  </joint>
  <link name="r_shoulder_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.04"/>
      <inertia ixx="6e-06" ixy="0" ixz="0" iyy="6e-06" iyz="0" izz="6e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.03"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="r_upper_arm">
    <inertial>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="9.08333e-05" ixy="0" ixz="0" iyy="9.08333e-05" iyz="0" izz="1.5e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.1"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="r_lower_arm">
    <inertial>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="7.26667e-05" ixy="0" ixz="0" iyy="7.26667e-05" iyz="0" izz="1.2e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.1"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <joint name="r_shoulder_pitch" type="revolute">
    <parent link="torso"/>
    <child link="r_shoulder_link"/>
    <origin xyz="0 -0.085 0.10" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="r_shoulder_roll" type="revolute">
    <parent link="r_shoulder_link"/>
    <child link="r_upper_arm"/>
    <origin xyz="0 -0.015 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.3" upper="1.6" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="r_elbow" type="revolute">
    <parent link="r_upper_arm"/>
    <child link="r_lower_arm"/>
    <origin xyz="0 0 -0.10" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.4" upper="0.2" effort="6.0" velocity="6.0"/>
  </joint>
  <link name="neck_link">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="0.04"/>
      <inertia ixx="8.33333e-06" ixy="0" ixz="0" iyy="8.33333e-06" iyz="0" izz="6e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.04"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="head">
    <inertial>
      <origin xyz="0.01 0 0.03" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.000302083" ixy="0" ixz="0" iyy="0.000266667" iyz="0" izz="0.000302083"/>
    </inertial>
    <visual>
      <origin xyz="0.01 0 0.03" rpy="0 0 0"/>
      <geometry><box size="0.08 0.09 0.08"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="camera_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.01"/>
      <inertia ixx="1.08333e-06" ixy="0" ixz="0" iyy="6.66667e-07" iyz="0" izz="1.08333e-06"/>
    </inertial>
  </link>
  <link name="camera_optical">
  </link>
  <link name="bottom_camera_link">
  </link>
  <link name="bottom_camera_optical">
  </link>
  <joint name="neck_yaw" type="revolute">
    <parent link="torso"/>
    <child link="neck_link"/>
    <origin xyz="0 0 0.13" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.1" upper="2.1" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="neck_pitch" type="revolute">
    <parent link="neck_link"/>
    <child link="head"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.6" upper="1.3" effort="6.0" velocity="6.0"/>
  </joint>
  <joint name="camera_joint" type="fixed">
    <parent link="head"/>
    <child link="camera_link"/>
    <origin xyz="0.03 0 0.03" rpy="0 0 0"/>
  </joint>
  <joint name="camera_optical_joint" type="fixed">
    <parent link="camera_link"/>
    <child link="camera_optical"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
  <!-- ipmcal example: a second camera on the head, 0.04 m lower, pitched 40 deg down
       (like the bottom camera of a Standard Platform League robot) -->
  <joint name="bottom_camera_joint" type="fixed">
    <parent link="head"/>
    <child link="bottom_camera_link"/>
    <origin xyz="0.035 0 -0.01" rpy="0 0.6981317007977318 0"/>
  </joint>
  <joint name="bottom_camera_optical_joint" type="fixed">
    <parent link="bottom_camera_link"/>
    <child link="bottom_camera_optical"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
</robot>
