<?xml version="1.0"?>
<!-- The full marionette of shared/benchmarks/puppet.md for the model loader,
     robot_state_publisher and rviz. Axes: z up, y forward, x to the puppet's right.
     The torso floats: a chain of prismatic x, y, z and revolute z, y, x joints with
     massless links between. Neck, wrists and ankles are rigid. Each limb hangs along -z
     from its joint in the zero pose, its centre of mass at its middle. Joint damping
     0.2 on every dynamic variable. The string actuators (control point x, y in the
     plane z = 2 m, and length) are prismatic joints too, so that joint_states of every
     configuration variable map onto this file; the model loader treats them as
     kinematic variables (config/puppet.model.yaml), not bodies. -->
<robot name="puppet">
  <material name="wood"><color rgba="0.76 0.6 0.42 1"/></material>
  <material name="cloth"><color rgba="0.35 0.45 0.75 1"/></material>
  <material name="rail"><color rgba="0.6 0.6 0.65 1"/></material>
  <link name="world"/>
  <link name="model_world"/>
  <joint name="model_world_fixed" type="fixed"><parent link="world"/><child link="model_world"/></joint>
  <link name="torso_x">
  </link>
  <joint name="torso_tx" type="prismatic">
    <parent link="model_world"/><child link="torso_x"/>
    <origin xyz="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1000" upper="1000" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="torso_y">
  </link>
  <joint name="torso_ty" type="prismatic">
    <parent link="torso_x"/><child link="torso_y"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1000" upper="1000" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="torso_z">
  </link>
  <joint name="torso_tz" type="prismatic">
    <parent link="torso_y"/><child link="torso_z"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1000" upper="1000" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="torso_yaw">
  </link>
  <joint name="torso_rz" type="revolute">
    <parent link="torso_z"/><child link="torso_yaw"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="torso_pitch">
  </link>
  <joint name="torso_ry" type="revolute">
    <parent link="torso_yaw"/><child link="torso_pitch"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="pelvis">
    <inertial><origin xyz="0 0 0"/><mass value="10"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <visual><origin xyz="0 0 0.2456"/><geometry><box size="0.26 0.14 0.4913"/></geometry><material name="cloth"/></visual>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.22 0.12 0.06"/></geometry><material name="cloth"/></visual>
  </link>
  <joint name="torso_rx" type="revolute">
    <parent link="torso_pitch"/><child link="pelvis"/>
    <origin xyz="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="head">
    <inertial><origin xyz="0 0 0.18"/><mass value="0.75"/><inertia ixx="0.08" ixy="0" ixz="0" iyy="0.08" iyz="0" izz="0.08"/></inertial>
    <visual><origin xyz="0 0 0.045"/><geometry><cylinder radius="0.02" length="0.09"/></geometry><material name="wood"/></visual>
    <visual><origin xyz="0 0 0.18"/><geometry><sphere radius="0.085"/></geometry><material name="wood"/></visual>
  </link>
  <joint name="neck" type="fixed">
    <parent link="pelvis"/><child link="head"/>
    <origin xyz="0 0 0.4913"/>
  </joint>
  <link name="left_hip_rz">
  </link>
  <joint name="lhip_rz" type="revolute">
    <parent link="pelvis"/><child link="left_hip_rz"/>
    <origin xyz="-0.1 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="left_hip_ry">
  </link>
  <joint name="lhip_ry" type="revolute">
    <parent link="left_hip_rz"/><child link="left_hip_ry"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="left_femur">
    <inertial><origin xyz="0 0 -0.2"/><mass value="1.5"/><inertia ixx="0.3" ixy="0" ixz="0" iyy="0.3" iyz="0" izz="0.1"/></inertial>
    <visual><origin xyz="0 0 -0.2"/><geometry><cylinder radius="0.035" length="0.4"/></geometry><material name="wood"/></visual>
  </link>
  <joint name="lhip_rx" type="revolute">
    <parent link="left_hip_ry"/><child link="left_femur"/>
    <origin xyz="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="left_tibia">
    <inertial><origin xyz="0 0 -0.2"/><mass value="1.5"/><inertia ixx="0.3" ixy="0" ixz="0" iyy="0.3" iyz="0" izz="0.1"/></inertial>
    <visual><origin xyz="0 0 -0.2"/><geometry><cylinder radius="0.03" length="0.4"/></geometry><material name="wood"/></visual>
    <visual><origin xyz="0 0.1 -0.4" rpy="1.5707963 0 0"/><geometry><cylinder radius="0.025" length="0.2"/></geometry><material name="wood"/></visual>
  </link>
  <joint name="lknee_rx" type="revolute">
    <parent link="left_femur"/><child link="left_tibia"/>
    <origin xyz="0 0 -0.4"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="left_shoulder_rz">
  </link>
  <joint name="lshoulder_rz" type="revolute">
    <parent link="pelvis"/><child link="left_shoulder_rz"/>
    <origin xyz="-0.1581 0 0.4913"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="left_shoulder_ry">
  </link>
  <joint name="lshoulder_ry" type="revolute">
    <parent link="left_shoulder_rz"/><child link="left_shoulder_ry"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="left_humerus">
    <inertial><origin xyz="0 0 -0.125"/><mass value="0.5"/><inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0 0 -0.125"/><geometry><cylinder radius="0.025" length="0.25"/></geometry><material name="wood"/></visual>
  </link>
  <joint name="lshoulder_rx" type="revolute">
    <parent link="left_shoulder_ry"/><child link="left_humerus"/>
    <origin xyz="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="left_radius">
    <inertial><origin xyz="0 0 -0.12885"/><mass value="0.5"/><inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0 0 -0.12885"/><geometry><cylinder radius="0.02" length="0.2577"/></geometry><material name="wood"/></visual>
    <visual><origin xyz="0 0 -0.3027"/><geometry><cylinder radius="0.02" length="0.09"/></geometry><material name="wood"/></visual>
  </link>
  <joint name="lelbow_rx" type="revolute">
    <parent link="left_humerus"/><child link="left_radius"/>
    <origin xyz="0 0 -0.25"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="right_hip_rz">
  </link>
  <joint name="rhip_rz" type="revolute">
    <parent link="pelvis"/><child link="right_hip_rz"/>
    <origin xyz="0.1 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="right_hip_ry">
  </link>
  <joint name="rhip_ry" type="revolute">
    <parent link="right_hip_rz"/><child link="right_hip_ry"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="right_femur">
    <inertial><origin xyz="0 0 -0.2"/><mass value="1.5"/><inertia ixx="0.3" ixy="0" ixz="0" iyy="0.3" iyz="0" izz="0.1"/></inertial>
    <visual><origin xyz="0 0 -0.2"/><geometry><cylinder radius="0.035" length="0.4"/></geometry><material name="wood"/></visual>
  </link>
  <joint name="rhip_rx" type="revolute">
    <parent link="right_hip_ry"/><child link="right_femur"/>
    <origin xyz="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="right_tibia">
    <inertial><origin xyz="0 0 -0.2"/><mass value="1.5"/><inertia ixx="0.3" ixy="0" ixz="0" iyy="0.3" iyz="0" izz="0.1"/></inertial>
    <visual><origin xyz="0 0 -0.2"/><geometry><cylinder radius="0.03" length="0.4"/></geometry><material name="wood"/></visual>
    <visual><origin xyz="0 0.1 -0.4" rpy="1.5707963 0 0"/><geometry><cylinder radius="0.025" length="0.2"/></geometry><material name="wood"/></visual>
  </link>
  <joint name="rknee_rx" type="revolute">
    <parent link="right_femur"/><child link="right_tibia"/>
    <origin xyz="0 0 -0.4"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="right_shoulder_rz">
  </link>
  <joint name="rshoulder_rz" type="revolute">
    <parent link="pelvis"/><child link="right_shoulder_rz"/>
    <origin xyz="0.1581 0 0.4913"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="right_shoulder_ry">
  </link>
  <joint name="rshoulder_ry" type="revolute">
    <parent link="right_shoulder_rz"/><child link="right_shoulder_ry"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="right_humerus">
    <inertial><origin xyz="0 0 -0.125"/><mass value="0.5"/><inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0 0 -0.125"/><geometry><cylinder radius="0.025" length="0.25"/></geometry><material name="wood"/></visual>
  </link>
  <joint name="rshoulder_rx" type="revolute">
    <parent link="right_shoulder_ry"/><child link="right_humerus"/>
    <origin xyz="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="right_radius">
    <inertial><origin xyz="0 0 -0.12885"/><mass value="0.5"/><inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0 0 -0.12885"/><geometry><cylinder radius="0.02" length="0.2577"/></geometry><material name="wood"/></visual>
    <visual><origin xyz="0 0 -0.3027"/><geometry><cylinder radius="0.02" length="0.09"/></geometry><material name="wood"/></visual>
  </link>
  <joint name="relbow_rx" type="revolute">
    <parent link="right_humerus"/><child link="right_radius"/>
    <origin xyz="0 0 -0.25"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="upper_torso_string_carriage_x">
  </link>
  <joint name="upper_torso_string_x" type="prismatic">
    <parent link="model_world"/><child link="upper_torso_string_carriage_x"/>
    <origin xyz="0 0 2"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1000" upper="1000" effort="0" velocity="100"/>
  </joint>
  <link name="upper_torso_string_carriage">
    <visual><geometry><box size="0.04 0.04 0.015"/></geometry><material name="rail"/></visual>
  </link>
  <joint name="upper_torso_string_y" type="prismatic">
    <parent link="upper_torso_string_carriage_x"/><child link="upper_torso_string_carriage"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1000" upper="1000" effort="0" velocity="100"/>
  </joint>
  <link name="upper_torso_string_spool">
  </link>
  <joint name="upper_torso_string_length" type="prismatic">
    <parent link="upper_torso_string_carriage"/><child link="upper_torso_string_spool"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="10" effort="0" velocity="100"/>
  </joint>
  <link name="lower_torso_string_carriage_x">
  </link>
  <joint name="lower_torso_string_x" type="prismatic">
    <parent link="model_world"/><child link="lower_torso_string_carriage_x"/>
    <origin xyz="0 0 2"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1000" upper="1000" effort="0" velocity="100"/>
  </joint>
  <link name="lower_torso_string_carriage">
    <visual><geometry><box size="0.04 0.04 0.015"/></geometry><material name="rail"/></visual>
  </link>
  <joint name="lower_torso_string_y" type="prismatic">
    <parent link="lower_torso_string_carriage_x"/><child link="lower_torso_string_carriage"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1000" upper="1000" effort="0" velocity="100"/>
  </joint>
  <link name="lower_torso_string_spool">
  </link>
  <joint name="lower_torso_string_length" type="prismatic">
    <parent link="lower_torso_string_carriage"/><child link="lower_torso_string_spool"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="10" effort="0" velocity="100"/>
  </joint>
  <link name="left_arm_string_carriage_x">
  </link>
  <joint name="left_arm_string_x" type="prismatic">
    <parent link="model_world"/><child link="left_arm_string_carriage_x"/>
    <origin xyz="0 0 2"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1000" upper="1000" effort="0" velocity="100"/>
  </joint>
  <link name="left_arm_string_carriage">
    <visual><geometry><box size="0.04 0.04 0.015"/></geometry><material name="rail"/></visual>
  </link>
  <joint name="left_arm_string_y" type="prismatic">
    <parent link="left_arm_string_carriage_x"/><child link="left_arm_string_carriage"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1000" upper="1000" effort="0" velocity="100"/>
  </joint>
  <link name="left_arm_string_spool">
  </link>
  <joint name="left_arm_string_length" type="prismatic">
    <parent link="left_arm_string_carriage"/><child link="left_arm_string_spool"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="10" effort="0" velocity="100"/>
  </joint>
  <link name="right_arm_string_carriage_x">
  </link>
  <joint name="right_arm_string_x" type="prismatic">
    <parent link="model_world"/><child link="right_arm_string_carriage_x"/>
    <origin xyz="0 0 2"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1000" upper="1000" effort="0" velocity="100"/>
  </joint>
  <link name="right_arm_string_carriage">
    <visual><geometry><box size="0.04 0.04 0.015"/></geometry><material name="rail"/></visual>
  </link>
  <joint name="right_arm_string_y" type="prismatic">
    <parent link="right_arm_string_carriage_x"/><child link="right_arm_string_carriage"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1000" upper="1000" effort="0" velocity="100"/>
  </joint>
  <link name="right_arm_string_spool">
  </link>
  <joint name="right_arm_string_length" type="prismatic">
    <parent link="right_arm_string_carriage"/><child link="right_arm_string_spool"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="10" effort="0" velocity="100"/>
  </joint>
  <link name="left_leg_string_carriage_x">
  </link>
  <joint name="left_leg_string_x" type="prismatic">
    <parent link="model_world"/><child link="left_leg_string_carriage_x"/>
    <origin xyz="0 0 2"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1000" upper="1000" effort="0" velocity="100"/>
  </joint>
  <link name="left_leg_string_carriage">
    <visual><geometry><box size="0.04 0.04 0.015"/></geometry><material name="rail"/></visual>
  </link>
  <joint name="left_leg_string_y" type="prismatic">
    <parent link="left_leg_string_carriage_x"/><child link="left_leg_string_carriage"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1000" upper="1000" effort="0" velocity="100"/>
  </joint>
  <link name="left_leg_string_spool">
  </link>
  <joint name="left_leg_string_length" type="prismatic">
    <parent link="left_leg_string_carriage"/><child link="left_leg_string_spool"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="10" effort="0" velocity="100"/>
  </joint>
  <link name="right_leg_string_carriage_x">
  </link>
  <joint name="right_leg_string_x" type="prismatic">
    <parent link="model_world"/><child link="right_leg_string_carriage_x"/>
    <origin xyz="0 0 2"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1000" upper="1000" effort="0" velocity="100"/>
  </joint>
  <link name="right_leg_string_carriage">
    <visual><geometry><box size="0.04 0.04 0.015"/></geometry><material name="rail"/></visual>
  </link>
  <joint name="right_leg_string_y" type="prismatic">
    <parent link="right_leg_string_carriage_x"/><child link="right_leg_string_carriage"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1000" upper="1000" effort="0" velocity="100"/>
  </joint>
  <link name="right_leg_string_spool">
  </link>
  <joint name="right_leg_string_length" type="prismatic">
    <parent link="right_leg_string_carriage"/><child link="right_leg_string_spool"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="10" effort="0" velocity="100"/>
  </joint>
</robot>
