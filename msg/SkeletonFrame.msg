# Positions of a skeleton's points at one instant (m).
duration time_from_start
geometry_msgs/Point[] points
