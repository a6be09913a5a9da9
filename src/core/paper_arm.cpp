#include "marionette_morph/core/paper_arm.hpp"

#include <cmath>

namespace marionette_morph {

ModelDescription paperArmDescription(const PaperArmParameters& p) {
  ModelDescription d;
  d.name = "paper_arm";
  d.gravity = Vector3(0.0, -p.gravity, 0.0);
  auto link = [](const std::string& name, const std::string& variable, int parent, double offset,
                 double length, double mass, double damping) {
    BodyDescription b;
    b.name = name;
    b.variable = variable;
    b.parent = parent;
    b.joint_type = JointType::kRevolute;
    b.joint_origin = Vector3(0.0, -offset, 0.0);  // links hang along -y at zero angle
    b.joint_axis = Vector3::UnitZ();
    b.damping = damping;
    b.mass = mass;
    b.com = Vector3(0.0, -length / 2.0, 0.0);
    const double i = mass * length * length / 12.0;
    b.inertia = Vector3(i, 0.0, i).asDiagonal();  // thin rod along y
    return b;
  };
  d.bodies.push_back(link("upper_arm", "shoulder", -1, 0.0, p.upper_length, p.upper_mass, p.damping));
  d.bodies.push_back(link("lower_arm", "elbow", 0, p.upper_length, p.lower_length, p.lower_mass, p.damping));
  d.kinematic_variables = {"string_x", "string_length"};
  StringDescription s;
  s.name = "string";
  s.body = "lower_arm";
  s.hook_offset = Vector3(0.0, -p.lower_length, 0.0);
  s.anchor_variables = {"string_x", "", ""};
  s.anchor_constants = Vector3(0.0, p.string_height, 0.0);
  s.length_variable = "string_length";
  d.strings.push_back(s);
  d.rest_configuration.resize(4);
  d.rest_configuration << 0.0, p.rest_elbow, p.lower_length * std::sin(p.rest_elbow),
      p.string_height + p.upper_length + p.lower_length * std::cos(p.rest_elbow);
  return d;
}

}  // namespace marionette_morph
