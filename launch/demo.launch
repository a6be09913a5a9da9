<!-- The main job: the morph pipeline, and a client that sends the waving motion,
     prints the feedback, writes the result, waits until the controller has played
     the performance, and then ends the launch. Headless unless rviz:=true. -->
<launch>
  <arg name="model" default="paper_arm"/>
  <arg name="source" default="$(find marionette_morph)/data/waving-arm.csv"/>
  <arg name="out_dir" default="$(env PWD)"/>
  <arg name="plot_dir" default="$(arg out_dir)/plots"/>
  <arg name="rviz" default="false"/>

  <include file="$(find marionette_morph)/launch/morph.launch">
    <arg name="model" value="$(arg model)"/>
    <arg name="rviz" value="$(arg rviz)"/>
  </include>

  <node name="morph_client" pkg="marionette_morph" type="morph_client" output="screen" required="true"
        args="--model $(arg model) --source $(arg source) --out $(arg out_dir)/result.csv
              --report $(arg out_dir)/report.json --bag $(arg out_dir)/result.bag
              --plot $(arg plot_dir) --wait-performance"/>
</launch>
