// The 2D marionette arm of Johnson & Murphey, section IV, exactly as
// shared/benchmarks/paper-arm.md gives it. Plane: x horizontal, y up, z out of the
// plane (joint axes); shoulder fixed at the world origin; string control point slides
// on the line y = h.
#pragma once

#include "marionette_morph/core/model.hpp"

namespace marionette_morph {

struct PaperArmParameters {
  double upper_length = 0.15, upper_mass = 0.06;  ///< m, kg
  double lower_length = 0.15, lower_mass = 0.04;  ///< m, kg
  double damping = 0.001;                         ///< N m s/rad, each joint
  double gravity = 9.81;                          ///< m/s^2 along -y
  double string_height = 0.45;                    ///< h: the control point's line (m)
  double rest_elbow = 0.5;                        ///< rad
};

/// Variables: shoulder, elbow (dynamic); string_x, string_length (kinematic).
/// Rest pose: shoulder 0, elbow 0.5, string vertical above the tip.
ModelDescription paperArmDescription(const PaperArmParameters& p = PaperArmParameters());

}  // namespace marionette_morph
