# The string-actuator side of an admissible trajectory: per sample, each string's
# control point, length, their rates and accelerations (the inputs) and its tension.
# header.frame_id is the model's world frame; header.stamp identifies the morph result
# (the matching trajectory_msgs/JointTrajectory carries the same stamp).
Header header
string model
marionette_morph/StringTrajectoryPoint[] points
