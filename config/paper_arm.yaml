# The paper arm morph (shared/benchmarks/paper-arm.md): map, cost weights, optimizer.
model: paper_arm

# Source joints taken over by the marionette's joints; strings go straight above their
# hooks and their lengths close the loop (the paper's map).
map:
  name: paper_arm_direct
  joints:
    - {target: shoulder, source: shoulder}
    - {target: elbow, source: elbow}

# Q = diag(100, 100, 1, 1, 1, 1, 0.1, 0.1), R = diag(0.01, 0.01), P1 = Q.
weights:
  position: {shoulder: 100, elbow: 100, string_x: 1, string_length: 1}
  velocity: {shoulder_dot: 1, elbow_dot: 1, string_x_dot: 0.1, string_length_dot: 0.1}
  input: {string_x_ddot: 0.01, string_length_ddot: 0.01}
  terminal_scale: 1.0

# Result and knot-grid rate (Hz).
output_rate: 100

# Optimizer options (all optional; defaults in include/marionette_morph/pronto/options.hpp).
optimizer:
  # One thread: the arm's solves are a few ms each, and running the steepest direction
  # beside the regulator and the line-search trials in pairs made the 10 s morph slower
  # on this 2-core machine (alternating runs: 0.41-0.48 s against 0.35-0.39 s; with only
  # the parallel linearization and Newton terms, the same as one thread). The puppet
  # gains from two (0.5 s window: 0.81 s against 1.2-1.4 s).
  threads: 1
  # The waving morph converges in 12; a motion whose unconstrained optimum would push on
  # the string takes barrier phases after that (data/arm-fast-drop.csv, the arm lowered
  # faster than it falls: 36; 36 to 70 as that motion is rounded).
  max_iterations: 100
  tolerance: 1.0e-6
  steepest_iterations: 2
  # The first iterate: the arm held still at rest (`given`, as the benchmark pins it), or
  # `string_tracking`: the string playing the map's motion, the joints swinging free
  # (the 10 s waving morph: 7 iterations against 12, the same optimum; doc/method.md).
  initial_guess: given

# Further maps a goal can choose by name (Morph goal field `map`).
maps:
  - name: paper_arm_gentle   # the shoulder at half amplitude
    joints:
      - {target: shoulder, source: shoulder, scale: 0.5}
      - {target: elbow, source: elbow}
