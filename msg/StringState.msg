# One string of a marionette at one instant. Positions are in the frame of the
# enclosing message's header (the model's world frame); SI units.
string name                                   # the model's string name
geometry_msgs/Point control_point             # upper end, driven by the actuator (m)
geometry_msgs/Vector3 control_point_velocity  # m/s
geometry_msgs/Vector3 control_point_acceleration  # m/s^2 (the inputs on its driven axes)
float64 length                                # m
float64 length_rate                           # m/s
float64 length_acceleration                   # m/s^2 (the input string_length_ddot)
float64 tension                               # N, pulling positive; negative = would have to push
float64 min_tension                           # N: the least tension the string may carry (the model's)
float64 tension_margin                        # N: tension - min_tension (< 0: below it, slack or pushing)
geometry_msgs/Point hook                      # where it is tied to the body (m), for drawing
