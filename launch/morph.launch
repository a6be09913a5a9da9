<!-- The morph pipeline: action server, controller, robot_state_publisher, and rviz
     with rviz:=true. Send goals to /morph_server/morph (e.g. with morph_client).
     model:=NAME uses urdf/NAME.urdf, config/NAME.yaml and rviz/NAME.rviz. -->
<launch>
  <arg name="model" default="paper_arm"/>
  <arg name="config" default="$(find marionette_morph)/config/$(arg model).yaml"/>
  <arg name="rviz" default="false"/>
  <arg name="rviz_respawn" default="false"/>
  <arg name="rviz_config" default="$(find marionette_morph)/rviz/$(arg model).rviz"/>
  <arg name="rate" default="100"/>
  <arg name="loop" default="false"/>
  <arg name="max_horizon" default="120"/>
  <arg name="source_offset" default="[-0.5, 0.0, 0.0]"/>  <!-- where the source is drawn (m) -->

  <param name="robot_description" textfile="$(find marionette_morph)/urdf/$(arg model).urdf"/>

  <node name="morph_server" pkg="marionette_morph" type="morph_server" output="screen">
    <rosparam command="load" file="$(arg config)" ns="models/$(arg model)"/>
    <param name="max_horizon" value="$(arg max_horizon)"/>
    <param name="frame_id" value="model_world"/>
  </node>

  <node name="marionette_controller" pkg="marionette_morph" type="marionette_controller" output="screen">
    <param name="rate" value="$(arg rate)"/>
    <param name="loop" value="$(arg loop)"/>
    <rosparam param="source_offset" subst_value="true">$(arg source_offset)</rosparam>
    <remap from="admissible_trajectory" to="/morph_server/admissible_trajectory"/>
    <remap from="string_setpoints" to="/morph_server/string_setpoints"/>
    <remap from="source_skeleton" to="/morph_server/source_skeleton"/>
  </node>

  <!-- publish_frequency above the controller's rate: no joint_states skipped -->
  <node name="robot_state_publisher" pkg="robot_state_publisher" type="robot_state_publisher">
    <param name="publish_frequency" value="1000"/>
  </node>

  <!-- rviz_respawn:=true starts rviz again when it exits (the screenshot rostest: rviz
       under Xvfb once hung in its OpenGL set-up and is killed and restarted then). -->
  <node if="$(arg rviz)" name="rviz" pkg="rviz" type="rviz"
        args="-d $(arg rviz_config)" respawn="$(arg rviz_respawn)"/>
</launch>
