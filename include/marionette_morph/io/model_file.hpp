// Marionette models as data: a URDF of the bodies (the same file drives
// robot_state_publisher and rviz) plus a YAML of which variables are kinematic, the
// strings (hooks, control points, lengths), gravity and the rest pose. A user adds a
// marionette by writing these two files; config/<name>.model.yaml is found by name.
//
// YAML layout (see config/paper_arm.model.yaml, config/puppet.model.yaml):
//   name: paper_arm
//   urdf: ../urdf/paper_arm.urdf      # relative to the YAML file
//   world_link: model_world           # the model's world frame; bodies are the links below it
//   gravity: [0, -9.81, 0]            # m/s^2 in world_link
//   baumgarte_rate: 10                # 1/s (optional)
//   kinematic_variables: [string_x, string_length]  # URDF joints of these names are
//                                     # actuators, not bodies: their subtrees are skipped
//   strings:
//     - {name: string, hook: {link: hand, offset: [0, 0, 0]},
//        anchor: [string_x, 0.45, 0.0],   # per world axis: a kinematic variable or a constant (m)
//        length: string_length}
//   rest:
//     nominal: {shoulder: 0.0, elbow: 0.5}  # dynamic variables (others 0); strings go above
//                                           # their hooks there
//     equilibrium: true   # then settle to the stable static equilibrium (string variables held)
//
// URDF joints: revolute and continuous (revolute), prismatic, fixed; a floating body is
// a chain of such joints with massless links between. A joint's dynamics damping is
// the variable's viscous damping; a link's inertial (mass, com, inertia, in any
// orientation) is its body's.
#pragma once

#include <string>

#include "marionette_morph/core/model.hpp"

namespace marionette_morph {

/// The most moving bodies and strings a model may have (the puppet: 40 and 6): the
/// optimizer's work grows with the cube of the state's size.
inline constexpr int kMaxModelBodies = 256;
inline constexpr int kMaxModelStrings = 64;

/// The description from a model YAML (and the URDF it names), rest pose included.
/// Throws MorphError naming the file and the key, joint or link at fault; a file above
/// kMaxModelFileBytes or a model above kMaxModelBodies or kMaxModelStrings is refused.
ModelDescription loadModelDescription(const std::string& yaml_path);

/// The folder holding the package's config/, urdf/, data/ and scripts/: the
/// environment variable MARIONETTE_MORPH_DIR if set (a user's own folder of models),
/// else the installed share folder of the running program (<prefix>/share/marionette_morph
/// beside <prefix>/lib/marionette_morph/<program>), else the source tree the package
/// was built from (a devel space).
std::string packageDirectory();

/// The package's model file of a model: <package>/config/<name>.model.yaml.
std::string modelFilePath(const std::string& name);

}  // namespace marionette_morph
