# The puppet morph (shared/benchmarks/puppet.md): the motion-capture map, the joint map,
# cost weights and optimizer options. The model itself: config/puppet.model.yaml.
model: puppet

# Strings that may push (the paper's bilateral problem). The taut problem (the
# package's default, `strings: taut`: every tension at least its string's min_tension)
# does not converge on the puppet's motion-capture windows yet: on cmu-01_01's 10 s
# window (bilateral optimum, tensions down to -335 N) the first two
# barrier phases converge by Newton in 3 and 6 iterations, the third takes 44 and the
# final weight's searches steps of 1/16 to 1/2000: 103 iterations in 308 s, unfinished.
# Its 1 to 3 s window, given 300 iterations, ends constraints_violated after 93, one
# string at 0.089 N for 2 ms. Results report every string's least tension and where it
# is below min_tension.
strings: bilateral

# Motion capture (BVH) to puppet joint values: see include/marionette_morph/io/bvh_map.hpp.
# CMU files: y up, the actor faces +z, +x is the actor's left.
bvh_map:
  name: cmu_to_puppet
  axes: {x: -x, y: z, z: y}      # puppet x (right) = -file x, y (forward) = file z, z (up) = file y
  root:
    joint: Hips
    translation: [torso_tx, torso_ty, torso_tz]   # from the first frame, scaled by leg lengths
    rotation: [torso_rz, torso_ry, torso_rx]
    leg: [LeftUpLeg, LeftLeg, LeftFoot]            # the actor's hip, knee, ankle
    marionette_leg_length: 0.8                     # femur + tibia (m)
  joints:   # frame: the parent (a joint, or a bone [joint, end]); bone: [joint, end]
    - {targets: [lhip_rz, lhip_ry, lhip_rx], frame: Hips, bone: [LeftUpLeg, LeftLeg]}
    - {targets: [lknee_rx], frame: [LeftUpLeg, LeftLeg], bone: [LeftLeg, LeftFoot]}
    - {targets: [lshoulder_rz, lshoulder_ry, lshoulder_rx], frame: Spine1, bone: [LeftArm, LeftForeArm]}
    - {targets: [lelbow_rx], frame: [LeftArm, LeftForeArm], bone: [LeftForeArm, LeftHand]}
    - {targets: [rhip_rz, rhip_ry, rhip_rx], frame: Hips, bone: [RightUpLeg, RightLeg]}
    - {targets: [rknee_rx], frame: [RightUpLeg, RightLeg], bone: [RightLeg, RightFoot]}
    - {targets: [rshoulder_rz, rshoulder_ry, rshoulder_rx], frame: Spine1, bone: [RightArm, RightForeArm]}
    - {targets: [relbow_rx], frame: [RightArm, RightForeArm], bone: [RightForeArm, RightHand]}

# The BVH map's values are the puppet's own variables: taken over one to one.
map:
  name: puppet_direct
  joints:
    - {target: torso_tx, source: torso_tx}
    - {target: torso_ty, source: torso_ty}
    - {target: torso_tz, source: torso_tz}
    - {target: torso_rz, source: torso_rz}
    - {target: torso_ry, source: torso_ry}
    - {target: torso_rx, source: torso_rx}
    - {target: lhip_rz, source: lhip_rz}
    - {target: lhip_ry, source: lhip_ry}
    - {target: lhip_rx, source: lhip_rx}
    - {target: lknee_rx, source: lknee_rx}
    - {target: lshoulder_rz, source: lshoulder_rz}
    - {target: lshoulder_ry, source: lshoulder_ry}
    - {target: lshoulder_rx, source: lshoulder_rx}
    - {target: lelbow_rx, source: lelbow_rx}
    - {target: rhip_rz, source: rhip_rz}
    - {target: rhip_ry, source: rhip_ry}
    - {target: rhip_rx, source: rhip_rx}
    - {target: rknee_rx, source: rknee_rx}
    - {target: rshoulder_rz, source: rshoulder_rz}
    - {target: rshoulder_ry, source: rshoulder_ry}
    - {target: rshoulder_rx, source: rshoulder_rx}
    - {target: relbow_rx, source: relbow_rx}

# The joint tracking term ("joints"): the string variables 1, every velocity 1, the
# inputs 0.1. The bodies' poses are tracked by the terms below, not by the joint
# angles (a shoulder's z-y-x angles spin where its chain is singular while the arm
# barely moves): the dynamic variables' position weights are 0.
weights:
  position: {torso_tx: 0, torso_ty: 0, torso_tz: 0, torso_rz: 0, torso_ry: 0, torso_rx: 0, lhip_rz: 0, lhip_ry: 0, lhip_rx: 0, lknee_rx: 0, lshoulder_rz: 0, lshoulder_ry: 0, lshoulder_rx: 0, lelbow_rx: 0, rhip_rz: 0, rhip_ry: 0, rhip_rx: 0, rknee_rx: 0, rshoulder_rz: 0, rshoulder_ry: 0, rshoulder_rx: 0, relbow_rx: 0, upper_torso_string_x: 1, upper_torso_string_y: 1, upper_torso_string_length: 1, lower_torso_string_x: 1, lower_torso_string_y: 1, lower_torso_string_length: 1, left_arm_string_x: 1, left_arm_string_y: 1, left_arm_string_length: 1, right_arm_string_x: 1, right_arm_string_y: 1, right_arm_string_length: 1, left_leg_string_x: 1, left_leg_string_y: 1, left_leg_string_length: 1, right_leg_string_x: 1, right_leg_string_y: 1, right_leg_string_length: 1}
  velocity: {torso_tx_dot: 1, torso_ty_dot: 1, torso_tz_dot: 1, torso_rz_dot: 1, torso_ry_dot: 1, torso_rx_dot: 1, lhip_rz_dot: 1, lhip_ry_dot: 1, lhip_rx_dot: 1, lknee_rx_dot: 1, lshoulder_rz_dot: 1, lshoulder_ry_dot: 1, lshoulder_rx_dot: 1, lelbow_rx_dot: 1, rhip_rz_dot: 1, rhip_ry_dot: 1, rhip_rx_dot: 1, rknee_rx_dot: 1, rshoulder_rz_dot: 1, rshoulder_ry_dot: 1, rshoulder_rx_dot: 1, relbow_rx_dot: 1, upper_torso_string_x_dot: 1, upper_torso_string_y_dot: 1, upper_torso_string_length_dot: 1, lower_torso_string_x_dot: 1, lower_torso_string_y_dot: 1, lower_torso_string_length_dot: 1, left_arm_string_x_dot: 1, left_arm_string_y_dot: 1, left_arm_string_length_dot: 1, right_arm_string_x_dot: 1, right_arm_string_y_dot: 1, right_arm_string_length_dot: 1, left_leg_string_x_dot: 1, left_leg_string_y_dot: 1, left_leg_string_length_dot: 1, right_leg_string_x_dot: 1, right_leg_string_y_dot: 1, right_leg_string_length_dot: 1}
  input: {upper_torso_string_x_ddot: 0.1, upper_torso_string_y_ddot: 0.1, upper_torso_string_length_ddot: 0.1, lower_torso_string_x_ddot: 0.1, lower_torso_string_y_ddot: 0.1, lower_torso_string_length_ddot: 0.1, left_arm_string_x_ddot: 0.1, left_arm_string_y_ddot: 0.1, left_arm_string_length_ddot: 0.1, right_arm_string_x_ddot: 0.1, right_arm_string_y_ddot: 0.1, right_arm_string_length_ddot: 0.1, left_leg_string_x_ddot: 0.1, left_leg_string_y_ddot: 0.1, left_leg_string_length_ddot: 0.1, right_leg_string_x_ddot: 0.1, right_leg_string_y_ddot: 0.1, right_leg_string_length_ddot: 0.1}
  terminal_scale: 0.0

# What the eye sees: each limb's orientation and the positions of body points, against
# the puppet's own bodies at the desired (mapped) configuration. No terminal cost
# (terminal_scale 0 above: a 10 s performance has no final pose to hold).
cost_terms:
  # weight * |R - R_d|_F^2, about 2 weight theta^2 for an orientation error theta (rad):
  # 50 is the joint angles' 100 per rad^2. (The chordal metric, smooth through a half
  # turn; `metric: geodesic`, weight theta^2 at 100, has a kink there: cmu-01_01's 10 s
  # window then ended line_search_failed after 33 iterations.)
  - name: limb_orientation
    type: body_orientation
    bodies: {pelvis: 50, left_humerus: 50, right_humerus: 50, left_radius: 50, right_radius: 50,
             left_femur: 50, right_femur: 50, left_tibia: 50, right_tibia: 50}
  # weight * |p - p_d|^2 (m)
  - name: body_points
    type: body_position
    points:
      - {name: pelvis, body: pelvis, offset: [0, 0, 0], weight: 10}
      - {name: left_wrist, body: left_radius, offset: [0, 0, -0.2577], weight: 10}
      - {name: right_wrist, body: right_radius, offset: [0, 0, -0.2577], weight: 10}
      - {name: left_ankle, body: left_tibia, offset: [0, 0, -0.4], weight: 10}
      - {name: right_ankle, body: right_tibia, offset: [0, 0, -0.4], weight: 10}
  # The z-y-x chains' middle joints kept 15 degrees from their singular set (b = +-90
  # degrees: the outer hinges turn about one axis with no inertia between them, and the
  # dynamics are singular); zero farther out.
  - name: chain_guard
    type: singularity_guard
    joints: [torso_ry, lhip_ry, rhip_ry, lshoulder_ry, rshoulder_ry]
    margin_deg: 15
    weight: 1000

  # The strings' effort: (tension / 100 N)^2 each. A bilateral string may push, and
  # without a price on it the optimum leans on strings as on rods with kilonewtons
  # (a 16 kg puppet): antagonistic pairs near configurations where the strings lose
  # their hold, whose dynamics then defeat every search.
  - name: string_effort
    type: tension_effort
    scale: 100
    weight: 1

# The entrance: the marionette starts at rest (hips and knees bent, hanging), the actor
# somewhere else (standing); the desired configuration eases from the rest into the
# mapped motion over the first two seconds. Over one second the entrance is more than the
# hanging legs can follow: the Newton model has a conjugate point in it (cmu-01_01 0 to
# 10 s: after the first two Newton attempts, which escape near 9.7 s, every one escapes
# near 0.7 s, and the conjugate directions stop at |Dh.zeta| 1.4 to 2.5x the tolerance
# after 60 to 100 iterations); over two, Newton takes every step from iteration 31 (a
# first short one at 23) and converges quadratically (37 iterations on the build this was
# measured on; 34 to 40 now, Newton in the last 6 or 7).
lead_in: 2.0

# The projection operator's (regulator's) weights: the joint angles' as the paper's
# cost weighs them (mapped joint variables 100, torso translations 1, strings 1,
# velocities 1, inputs 0.1).
regulator_weights:
  position: {torso_tx: 1, torso_ty: 1, torso_tz: 1, torso_rz: 100, torso_ry: 100, torso_rx: 100, lhip_rz: 100, lhip_ry: 100, lhip_rx: 100, lknee_rx: 100, lshoulder_rz: 100, lshoulder_ry: 100, lshoulder_rx: 100, lelbow_rx: 100, rhip_rz: 100, rhip_ry: 100, rhip_rx: 100, rknee_rx: 100, rshoulder_rz: 100, rshoulder_ry: 100, rshoulder_rx: 100, relbow_rx: 100, upper_torso_string_x: 1, upper_torso_string_y: 1, upper_torso_string_length: 1, lower_torso_string_x: 1, lower_torso_string_y: 1, lower_torso_string_length: 1, left_arm_string_x: 1, left_arm_string_y: 1, left_arm_string_length: 1, right_arm_string_x: 1, right_arm_string_y: 1, right_arm_string_length: 1, left_leg_string_x: 1, left_leg_string_y: 1, left_leg_string_length: 1, right_leg_string_x: 1, right_leg_string_y: 1, right_leg_string_length: 1}
  velocity: {torso_tx_dot: 1, torso_ty_dot: 1, torso_tz_dot: 1, torso_rz_dot: 1, torso_ry_dot: 1, torso_rx_dot: 1, lhip_rz_dot: 1, lhip_ry_dot: 1, lhip_rx_dot: 1, lknee_rx_dot: 1, lshoulder_rz_dot: 1, lshoulder_ry_dot: 1, lshoulder_rx_dot: 1, lelbow_rx_dot: 1, rhip_rz_dot: 1, rhip_ry_dot: 1, rhip_rx_dot: 1, rknee_rx_dot: 1, rshoulder_rz_dot: 1, rshoulder_ry_dot: 1, rshoulder_rx_dot: 1, relbow_rx_dot: 1, upper_torso_string_x_dot: 1, upper_torso_string_y_dot: 1, upper_torso_string_length_dot: 1, lower_torso_string_x_dot: 1, lower_torso_string_y_dot: 1, lower_torso_string_length_dot: 1, left_arm_string_x_dot: 1, left_arm_string_y_dot: 1, left_arm_string_length_dot: 1, right_arm_string_x_dot: 1, right_arm_string_y_dot: 1, right_arm_string_length_dot: 1, left_leg_string_x_dot: 1, left_leg_string_y_dot: 1, left_leg_string_length_dot: 1, right_leg_string_x_dot: 1, right_leg_string_y_dot: 1, right_leg_string_length_dot: 1}
  input: {upper_torso_string_x_ddot: 0.1, upper_torso_string_y_ddot: 0.1, upper_torso_string_length_ddot: 0.1, lower_torso_string_x_ddot: 0.1, lower_torso_string_y_ddot: 0.1, lower_torso_string_length_ddot: 0.1, left_arm_string_x_ddot: 0.1, left_arm_string_y_ddot: 0.1, left_arm_string_length_ddot: 0.1, right_arm_string_x_ddot: 0.1, right_arm_string_y_ddot: 0.1, right_arm_string_length_ddot: 0.1, left_leg_string_x_ddot: 0.1, left_leg_string_y_ddot: 0.1, left_leg_string_length_ddot: 0.1, right_leg_string_x_ddot: 0.1, right_leg_string_y_ddot: 0.1, right_leg_string_length_ddot: 0.1}
  terminal_scale: 1.0

output_rate: 100
# Motion capture differentiated twice turns marker noise into tens of m/s^2 of desired
# string acceleration; a marionette cannot follow anything faster than this anyway.
source_smoothing_hz: 5
optimizer:
  # cmu-01_01's 10 s window converges in 34 iterations; cmu-05_12's (its Newton model has
  # conjugate points at 3 to 8 s, so it descends by conjugate directions nearly alone) in
  # 80; cmu-01_01 from 10 to 20 s (the actor turns round) in 168.
  max_iterations: 200
  # The packed Riccati has 80 * 81 / 2 = 3240 unknowns: a dense BDF Jacobian of that
  # size is out of reach, so the Riccati equations use Adams steps (no linear algebra).
  # Their steps are set by accuracy: 1e-4 halves them against 1e-6 (the same iterations).
  # At most 2000 steps a second (10 times what the CMU windows' iterates take): along a
  # stiff iterate (near a configuration where the dynamics are singular: string
  # tracking's first iterate on cmu-01_01 from 10 to 20 s took 97,844 steps, 19.7 s and
  # GBs of gains) the steepest direction's Riccati is solved by BDF instead (3873 steps,
  # 4.1 s there).
  riccati_integration: {stiff: false, relative_tolerance: 1.0e-4, absolute_tolerance: 1.0e-4, max_steps_per_second: 2000}
  # The regulator Riccati too (Adams; its steps are set by stability, not accuracy):
  # 10 ms steps at most, 2000 a second (about 4 times what the CMU windows' iterates
  # take), else by BDF (the same first iterate: 4804 steps, where Adams given the default
  # 20,000 a second ran out after 219,843).
  regulator_integration: {stiff: false, max_step: 0.01, max_steps_per_second: 2000}
  # Its gain kept every 5 ms (and where it moves by more than 1 %), not at each of those
  # 2 to 3 ms steps: 1440 channels, about 100 MB a regulator otherwise, twice that with
  # the line search's copy for its paired trial (cmu-05_12's 10 s window peaked at
  # 548 and 642 MB in two runs, against 797 and 854 MB with every step end kept).
  regulator_gain_spacing: 0.005
  # The direction's forward pass (Adams) at the package's default accuracy: 1e-6, its
  # record refined where the grid's Hermite misses it (record_refinement 3). The line
  # search adds the recorded direction to the iterate, and near the optimum Newton's
  # rate is what that record delivers: at the Riccati's 1e-4 on the grid alone the
  # searched curve's slope was about half of Dh.zeta, Newton's |Dh.zeta| fell by only
  # half an iteration, and cmu-01_01's 10 s window stalled at 1.3x the tolerance.
  direction_integration: {stiff: false, relative_tolerance: 1.0e-6, absolute_tolerance: 1.0e-6, record_refinement: 3}
  # Motion capture keeps the dynamics busy on short time scales: the linearization is
  # tabulated at every 10 ms knot of the grid-stored iterates, near the optimum and far
  # from it alike (the far economies, 40 ms knots and looser LQ solves, gave steepest
  # directions whose searches found no step where the strings lose their hold: two of
  # ten 2 s windows ended line_search_failed that converge with them off).
  linearization_spacing: 0.01
  far_linearization_spacing: 0.01
  far_riccati_tolerance_scale: 1.0
  # Converged when |Dh.zeta| <= 1e-5 of the cost (the package default: 1e-6).
  tolerance: 1.0e-5
  # The puppet's states and costs are far from zero: an absolute tolerance of 1e-7 (the
  # default 1e-10 serves tiny arm costs) on the iterates' projections. The reported
  # result is re-projected at the tight output tolerances either way.
  # The iterates' records refined where the grid's Hermite misses them (record_refinement
  # 3, the default): on the grid alone, the same iterate re-projected with the next
  # regulator moved the cost by 1e-5 of it, the tolerance itself, and the searches near
  # the optimum found no step above that noise.
  # The string effort's integrand (a cost on the tensions) in the projection's state,
  # taken from each right-hand side's dynamics solve (quadrature_with_rhs): as a CVODES
  # quadrature it cost a dynamics solve of its own at every step (an iteration of
  # cmu-05_12's 10 s window 1.01 s against 0.88 s, alternating runs).
  state_integration: {absolute_tolerance: 1.0e-7, record_refinement: 3, quadrature_with_rhs: true}
  # A firm projection: the regulator's input weight as the cost's (x1, not the default
  # x10) and its state weights x10.
  regulator_input_scale: 1.0
  regulator_state_scale: 10.0
  # Far from the optimum the puppet's Newton model is seldom positive definite (cheap
  # string accelerations against large costates: its state-input curvature dominates),
  # and the steepest directions zigzag down long valleys: conjugate directions
  # (Polak-Ribiere+) and, where a full step lowers the cost by far more than promised,
  # doubled steps.
  steepest_conjugate: true
  steepest_extrapolation: 16
  # A search whose trials only failed the Armijo test (none blew up) is no reason to
  # start the next one short: a conjugate direction whose cost barely fell accepted 1/512
  # on cmu-05_12's 10 s window, and nine iterations ramped back to 1.
  steepest_restart_after_armijo: true
