# The paper's 2D marionette arm (shared/benchmarks/paper-arm.md) as data: the bodies
# from the URDF, the string, gravity and rest pose from here.
name: paper_arm
urdf: ../urdf/paper_arm.urdf
world_link: model_world          # x horizontal, y up, the shoulder at the origin
gravity: [0, -9.81, 0]
baumgarte_rate: 10
kinematic_variables: [string_x, string_length]
strings:
  - name: string
    hook: {link: hand, offset: [0, 0, 0]}   # the tip of the lower arm
    anchor: [string_x, 0.45, 0.0]           # slides along y = h = 0.45 m
    length: string_length
rest:
  nominal: {shoulder: 0.0, elbow: 0.5}      # with the string vertical above the tip
  equilibrium: true                         # (it is one; the search confirms it)
