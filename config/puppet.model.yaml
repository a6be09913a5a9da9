# The full marionette of shared/benchmarks/puppet.md as data: bodies from the URDF
# (22 dynamic variables), six strings with control points in the plane z = 2 m
# (18 kinematic variables), gravity 9.8 m/s^2 along -z, and the rest pose found as the
# spec says: the stable static equilibrium from the nominal pose with the strings
# vertical above their hooks (string variables held).
name: puppet
urdf: ../urdf/puppet.urdf
world_link: model_world            # z up, y forward, x to the puppet's right
gravity: [0, 0, -9.8]
baumgarte_rate: 10
kinematic_variables: [
  upper_torso_string_x, upper_torso_string_y, upper_torso_string_length,
  lower_torso_string_x, lower_torso_string_y, lower_torso_string_length,
  left_arm_string_x, left_arm_string_y, left_arm_string_length,
  right_arm_string_x, right_arm_string_y, right_arm_string_length,
  left_leg_string_x, left_leg_string_y, left_leg_string_length,
  right_leg_string_x, right_leg_string_y, right_leg_string_length]
strings:
  # the top of the spine (the shoulder centre, 0.4913 m above the pelvis centre)
  - {name: upper_torso_string, hook: {link: pelvis, offset: [-0.1, 0, 0.4913]},
     anchor: [upper_torso_string_x, upper_torso_string_y, 2.0], length: upper_torso_string_length}
  - {name: lower_torso_string, hook: {link: pelvis, offset: [0.1, 0, 0.4913]},
     anchor: [lower_torso_string_x, lower_torso_string_y, 2.0], length: lower_torso_string_length}
  # the wrists (the ends of the radii, 0.2577 m below the elbows), 0.1 m forward
  - {name: left_arm_string, hook: {link: left_radius, offset: [0, 0.1, -0.2577]},
     anchor: [left_arm_string_x, left_arm_string_y, 2.0], length: left_arm_string_length}
  - {name: right_arm_string, hook: {link: right_radius, offset: [0, 0.1, -0.2577]},
     anchor: [right_arm_string_x, right_arm_string_y, 2.0], length: right_arm_string_length}
  # the knees (the ends of the femurs, 0.4 m below the hips), 0.1 m forward
  - {name: left_leg_string, hook: {link: left_femur, offset: [0, 0.1, -0.4]},
     anchor: [left_leg_string_x, left_leg_string_y, 2.0], length: left_leg_string_length}
  - {name: right_leg_string, hook: {link: right_femur, offset: [0, 0.1, -0.4]},
     anchor: [right_leg_string_x, right_leg_string_y, 2.0], length: right_leg_string_length}
rest:
  # torso upright at the origin, elbows bent 1.57 rad, hips flexed pi/2 - 0.6, knees
  # -pi/2 + 0.6, everything else 0
  nominal: {lelbow_rx: 1.57, relbow_rx: 1.57, lhip_rx: 0.9707963267948966, rhip_rx: 0.9707963267948966,
            lknee_rx: -0.9707963267948966, rknee_rx: -0.9707963267948966}
  equilibrium: true
