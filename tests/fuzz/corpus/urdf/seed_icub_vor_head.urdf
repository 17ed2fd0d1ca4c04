<?xml version="1.0"?>
<!-- iCub neck, head and eyes for the rotatory VOR (docs/model.md §7.2, 7.3, 7.8).
     Frames: every link frame is parallel to the iCub model frame (x backward, y right, z up);
     joint origins are the offsets between the link origins of docs/model.md §7.2. The base link stands for
     the torso/chest, fixed to the world at the iCub root origin (docs/model.md §7.6 simplification).
     Efforts: URDF cannot say "unlimited"; 1000 N·m equals the PID command limit (docs/model.md §7.8).
     Visuals are simple shapes for drawing only; they do not affect the dynamics. -->
<robot name="icub_vor_head">
  <material name="skin"><color rgba="0.9 0.8 0.7 1"/></material>
  <material name="white"><color rgba="1 1 1 1"/></material>
  <material name="grey"><color rgba="0.4 0.4 0.4 1"/></material>

  <link name="base">
    <visual>
      <origin xyz="-0.007728 0 0.107" rpy="0 0 0"/>
      <geometry><box size="0.12 0.2 0.2"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <joint name="neck_pitch" type="revolute">
    <parent link="base"/> <child link="neck_1"/>
    <origin xyz="-0.00780846 0 0.2253" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.698132" upper="0.523599" effort="1000" velocity="1000"/>
    <dynamics damping="1.0" friction="0.0"/>
  </joint>
  <link name="neck_1">
    <inertial> <origin xyz="0 0 0"/> <mass value="0.1"/>
      <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/> </inertial>
  </link>

  <joint name="neck_roll" type="revolute">
    <parent link="neck_1"/> <child link="neck_2"/>
    <origin xyz="0 0 0.0095" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-1.22173" upper="1.0472" effort="1000" velocity="1000"/>
    <dynamics damping="1.0" friction="0.0"/>
  </joint>
  <link name="neck_2">
    <inertial> <origin xyz="0 0 0"/> <mass value="0.1"/>
      <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/> </inertial>
    <visual>
      <origin xyz="0 0 -0.005" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.02"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <joint name="neck_yaw" type="revolute">
    <parent link="neck_2"/> <child link="head"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.959931" upper="0.959931" effort="1000" velocity="1000"/>
    <dynamics damping="1.0" friction="0.0"/>
  </joint>
  <link name="head">
    <inertial> <origin xyz="0.0185 0 0.1108"/> <mass value="3.0"/>
      <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/> </inertial>
    <visual>
      <origin xyz="0.0185 0 0.1108" rpy="0 0 0"/>
      <geometry><sphere radius="0.09"/></geometry>
      <material name="skin"/>
    </visual>
  </link>

  <joint name="eye_tilt" type="revolute">
    <parent link="head"/> <child link="eye_frame"/>
    <origin xyz="-0.04859164 0 0.11205" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.942477796" upper="0.942477796" effort="1000" velocity="1000"/>
    <dynamics damping="1.0" friction="0.0"/>
  </joint>
  <link name="eye_frame">
    <inertial> <origin xyz="0 0 0"/> <mass value="0.5"/>
      <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/> </inertial>
    <collision> <geometry> <sphere radius="0.005"/> </geometry> </collision>
  </link>

  <joint name="left_eye_pan" type="revolute">
    <parent link="eye_frame"/> <child link="left_eye"/>
    <origin xyz="0 -0.034 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.942477796" upper="0.942477796" effort="1000" velocity="1000"/>
    <dynamics damping="1.0" friction="0.0"/>
  </joint>
  <link name="left_eye">
    <inertial> <origin xyz="0 0 0"/> <mass value="0.5"/>
      <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/> </inertial>
    <visual> <geometry> <sphere radius="0.0245"/> </geometry> <material name="white"/> </visual>
    <visual> <origin xyz="-0.0225 0 0" rpy="0 0 0"/>
      <geometry> <sphere radius="0.006"/> </geometry> <material name="grey"/> </visual>
    <collision> <geometry> <sphere radius="0.0245"/> </geometry> </collision>
  </link>

  <joint name="right_eye_pan" type="revolute">
    <parent link="eye_frame"/> <child link="right_eye"/>
    <origin xyz="0 0.034 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.942477796" upper="0.942477796" effort="1000" velocity="1000"/>
    <dynamics damping="1.0" friction="0.0"/>
  </joint>
  <link name="right_eye">
    <inertial> <origin xyz="0 0 0"/> <mass value="0.5"/>
      <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/> </inertial>
    <visual> <geometry> <sphere radius="0.0245"/> </geometry> <material name="white"/> </visual>
    <visual> <origin xyz="-0.0225 0 0" rpy="0 0 0"/>
      <geometry> <sphere radius="0.006"/> </geometry> <material name="grey"/> </visual>
    <collision> <geometry> <sphere radius="0.0245"/> </geometry> </collision>
  </link>
</robot>
