<?xml version="1.0"?>
<!-- The paper's 2D marionette arm (shared/benchmarks/paper-arm.md) for
     robot_state_publisher and rviz. model_world is the model's own frame (x horizontal,
     y up, the shoulder at the origin; string control points are published in it);
     world is rviz's z-up frame. Joint names are the model's configuration variables,
     the string's kinematic variables included (as prismatic joints). -->
<robot name="paper_arm">
  <material name="wood"><color rgba="0.76 0.6 0.42 1"/></material>
  <material name="dark"><color rgba="0.25 0.2 0.15 1"/></material>
  <material name="rail"><color rgba="0.6 0.6 0.65 1"/></material>

  <link name="world"/>
  <link name="model_world">
    <!-- the string's control rail: y = h = 0.45 m (drawn from x = -0.8 to 2.2 m) -->
    <visual>
      <origin xyz="0.7 0.45 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.004" length="3.0"/></geometry>
      <material name="rail"/>
    </visual>
    <visual>
      <geometry><sphere radius="0.012"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <joint name="model_world_fixed" type="fixed">
    <parent link="world"/>
    <child link="model_world"/>
    <origin xyz="0 0 0" rpy="1.5707963 0 0"/>  <!-- model y (up) onto world z -->
  </joint>

  <link name="upper_arm">
    <inertial>
      <origin xyz="0 -0.075 0"/>
      <mass value="0.06"/>
      <inertia ixx="0.0001125" ixy="0" ixz="0" iyy="0" iyz="0" izz="0.0001125"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.075 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.012" length="0.15"/></geometry>
      <material name="wood"/>
    </visual>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="model_world"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.001"/>
  </joint>

  <link name="lower_arm">
    <inertial>
      <origin xyz="0 -0.075 0"/>
      <mass value="0.04"/>
      <inertia ixx="0.000075" ixy="0" ixz="0" iyy="0" iyz="0" izz="0.000075"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.075 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.01" length="0.15"/></geometry>
      <material name="wood"/>
    </visual>
    <visual>
      <origin xyz="0 0 0"/>
      <geometry><sphere radius="0.014"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="lower_arm"/>
    <origin xyz="0 -0.15 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="0" velocity="100"/>
    <dynamics damping="0.001"/>
  </joint>

  <link name="hand"/>
  <joint name="hand_fixed" type="fixed">
    <parent link="lower_arm"/>
    <child link="hand"/>
    <origin xyz="0 -0.15 0"/>  <!-- the string's hook -->
  </joint>

  <!-- The string actuator: a carriage on the rail (string_x), and string_length as a
       joint too, so that every configuration variable in joint_states is in the URDF.
       The spool frame carries no geometry (the string's direction is not a joint): the
       string itself is drawn by marionette_controller's markers, from the carriage's
       control point to the hook. -->
  <link name="string_carriage">
    <visual>
      <geometry><box size="0.03 0.015 0.02"/></geometry>
      <material name="rail"/>
    </visual>
  </link>
  <joint name="string_x" type="prismatic">
    <parent link="model_world"/>
    <child link="string_carriage"/>
    <origin xyz="0 0.45 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="0" velocity="10"/>
  </joint>
  <link name="string_spool"/>
  <joint name="string_length" type="prismatic">
    <parent link="string_carriage"/>
    <child link="string_spool"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="2" effort="0" velocity="10"/>
  </joint>
</robot>
