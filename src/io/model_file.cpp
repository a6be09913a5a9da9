#include "marionette_morph/io/model_file.hpp"
#include "marionette_morph/io/input_limits.hpp"

#include <urdf_parser/urdf_parser.h>
#include <yaml-cpp/yaml.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <vector>

#include <sys/stat.h>
#include <unistd.h>

#include "marionette_morph/core/statics.hpp"
#include "../yaml_file.hpp"

namespace marionette_morph {

namespace {
std::string directoryOf(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  return slash == std::string::npos ? "." : path.substr(0, slash);
}

Vector3 vector3(const urdf::Vector3& v) { return Vector3(v.x, v.y, v.z); }

Matrix3 rotation(const urdf::Rotation& r) { return Eigen::Quaterniond(r.w, r.x, r.y, r.z).normalized().toRotationMatrix(); }

Vector3 yamlVector3(const YAML::Node& node, const std::string& where) {
  if (!node || !node.IsSequence() || node.size() != 3) throw MorphError(where + ": must be [x, y, z]");
  return Vector3(node[0].as<double>(), node[1].as<double>(), node[2].as<double>());
}

double yamlNumber(const YAML::Node& node, const std::string& where) {
  double value = 0.0;
  try {
    value = node.as<double>();
  } catch (const YAML::Exception&) {
    throw MorphError(where + ": not a number");
  }
  if (!std::isfinite(value)) throw MorphError(where + ": must be finite");
  return value;
}

/// Bodies below `link` in depth-first order (parents first).
void addBodies(const urdf::ModelInterface& urdf, const urdf::Link& link, int parent,
               const std::vector<std::string>& kinematic, ModelDescription& d, const std::string& where) {
  for (const urdf::JointSharedPtr& joint : link.child_joints) {
    if (std::find(kinematic.begin(), kinematic.end(), joint->name) != kinematic.end()) continue;  // an actuator
    if (d.bodies.size() >= static_cast<size_t>(kMaxModelBodies))
      throw MorphError(where + ": more than " + std::to_string(kMaxModelBodies) +
                       " bodies below the world link, the limit (kMaxModelBodies in model_file.hpp)");
    const urdf::LinkConstSharedPtr child = urdf.getLink(joint->child_link_name);
    BodyDescription b;
    b.name = joint->child_link_name;
    b.parent = parent;
    switch (joint->type) {
      case urdf::Joint::REVOLUTE:
      case urdf::Joint::CONTINUOUS: b.joint_type = JointType::kRevolute; break;
      case urdf::Joint::PRISMATIC: b.joint_type = JointType::kPrismatic; break;
      case urdf::Joint::FIXED: b.joint_type = JointType::kFixed; break;
      default:
        throw MorphError(where + ": joint '" + joint->name +
                         "': only revolute, continuous, prismatic and fixed joints are supported (chain them for a floating body)");
    }
    if (b.joint_type != JointType::kFixed) {
      b.variable = joint->name;
      b.joint_axis = vector3(joint->axis);
      if (b.joint_axis.norm() < 1e-12) throw MorphError(where + ": joint '" + joint->name + "' has a zero axis");
      b.joint_axis.normalize();
      if (joint->dynamics) b.damping = joint->dynamics->damping;
    }
    b.joint_origin = vector3(joint->parent_to_joint_origin_transform.position);
    b.joint_rotation = rotation(joint->parent_to_joint_origin_transform.rotation);
    if (child->inertial) {
      const urdf::Inertial& in = *child->inertial;
      b.mass = in.mass;
      b.com = vector3(in.origin.position);
      Matrix3 inertia;
      inertia << in.ixx, in.ixy, in.ixz, in.ixy, in.iyy, in.iyz, in.ixz, in.iyz, in.izz;
      const Matrix3 r = rotation(in.origin.rotation);
      b.inertia = r * inertia * r.transpose();
      if (!(b.mass >= 0.0)) throw MorphError(where + ": link '" + b.name + "' has a negative mass");
    }
    d.bodies.push_back(b);
    addBodies(urdf, *child, static_cast<int>(d.bodies.size()) - 1, kinematic, d, where);
  }
}
}  // namespace

namespace {
bool isDirectory(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

/// The installed share folder of the running program: an installed executable is
/// <prefix>/lib/marionette_morph/<name> and its data <prefix>/share/marionette_morph;
/// "" when the program does not run from an install (a devel space's share folder has
/// no config/).
std::string installedShareDirectory() {
  std::vector<char> buffer(4096);
  const ssize_t n = ::readlink("/proc/self/exe", buffer.data(), buffer.size() - 1);
  if (n <= 0) return "";
  std::string dir(buffer.data(), static_cast<size_t>(n));
  for (int up = 0; up < 3; ++up) {
    const size_t slash = dir.find_last_of('/');
    if (slash == std::string::npos || slash == 0) return "";
    dir.erase(slash);
    const std::string share = dir + "/share/marionette_morph";
    if (isDirectory(share + "/config")) return share;
  }
  return "";
}
}  // namespace

std::string packageDirectory() {
  const char* dir = std::getenv("MARIONETTE_MORPH_DIR");
  if (dir && *dir) return dir;
  static const std::string installed = installedShareDirectory();
  return installed.empty() ? std::string(MARIONETTE_MORPH_SOURCE_DIR) : installed;
}

std::string modelFilePath(const std::string& name) { return packageDirectory() + "/config/" + name + ".model.yaml"; }

ModelDescription loadModelDescription(const std::string& yaml_path) {
  const YAML::Node root = loadYamlFile(yaml_path, "the model file");
  const std::string& where = yaml_path;
  ModelDescription d;
  try {
    for (const char* key : {"name", "urdf", "world_link", "strings", "kinematic_variables"})
      if (!root[key]) throw MorphError(where + ": missing '" + key + "'");
    d.name = root["name"].as<std::string>();
    const std::string urdf_path = directoryOf(yaml_path) + "/" + root["urdf"].as<std::string>();
    const urdf::ModelInterfaceSharedPtr urdf = urdf::parseURDF(
        readTextFile(urdf_path, "the URDF file", kMaxModelFileBytes, "kMaxModelFileBytes: a marionette's URDF is a few kB"));
    if (!urdf) throw MorphError(urdf_path + ": not a valid URDF (urdfdom could not parse it)");
    const std::string world_link = root["world_link"].as<std::string>();
    const urdf::LinkConstSharedPtr world = urdf->getLink(world_link);
    if (!world) throw MorphError(where + ": world_link '" + world_link + "' is not a link of " + urdf_path);
    if (root["gravity"]) d.gravity = yamlVector3(root["gravity"], where + ": gravity");
    if (root["baumgarte_rate"]) d.baumgarte_rate = root["baumgarte_rate"].as<double>();
    d.kinematic_variables = root["kinematic_variables"].as<std::vector<std::string>>();
    addBodies(*urdf, *world, -1, d.kinematic_variables, d, urdf_path);
    if (d.bodies.empty()) throw MorphError(where + ": no bodies below world_link '" + world_link + "'");
    if (root["strings"].size() > static_cast<size_t>(kMaxModelStrings))
      throw MorphError(where + ": " + std::to_string(root["strings"].size()) + " strings, beyond the limit of " +
                       std::to_string(kMaxModelStrings) + " (kMaxModelStrings in model_file.hpp)");
    for (size_t i = 0; i < root["strings"].size(); ++i) {
      const YAML::Node s = root["strings"][i];
      const std::string at = where + ": strings[" + std::to_string(i) + "]";
      if (!s["name"] || !s["hook"] || !s["anchor"] || !s["length"])
        throw MorphError(at + ": needs name, hook {link, offset}, anchor [x, y, z] and length");
      StringDescription st;
      st.name = s["name"].as<std::string>();
      st.body = s["hook"]["link"].as<std::string>();
      if (s["hook"]["offset"]) st.hook_offset = yamlVector3(s["hook"]["offset"], at + ".hook.offset");
      if (!s["anchor"].IsSequence() || s["anchor"].size() != 3) throw MorphError(at + ".anchor: must be [x, y, z]");
      for (int a = 0; a < 3; ++a) {
        const std::string text = s["anchor"][a].as<std::string>();
        char* end = nullptr;
        const double value = std::strtod(text.c_str(), &end);
        if (!text.empty() && *end == '\0') st.anchor_constants[a] = value;
        else st.anchor_variables[a] = text;
      }
      st.length_variable = s["length"].as<std::string>();
      if (s["min_tension"]) st.min_tension = yamlNumber(s["min_tension"], at + ".min_tension");
      d.strings.push_back(st);
    }
    if (const YAML::Node limits = root["rig_limits"]) {
      if (!limits.IsMap()) throw MorphError(where + ": rig_limits: must map kinematic variables to [lower, upper] (m)");
      for (const auto& kv : limits) {
        RigLimit limit;
        limit.variable = kv.first.as<std::string>();
        const std::string at = where + ": rig_limits." + limit.variable;
        if (!kv.second.IsSequence() || kv.second.size() != 2)
          throw MorphError(at + ": must be [lower, upper] (m; null for no bound)");
        if (!kv.second[0].IsNull()) limit.lower = yamlNumber(kv.second[0], at + "[0]");
        if (!kv.second[1].IsNull()) limit.upper = yamlNumber(kv.second[1], at + "[1]");
        d.rig_limits.push_back(limit);
      }
    }
    // The model checks names and topology; then the rest pose.
    const Model nominal_model(d);
    if (nominal_model.numDynamic() == 0)
      throw MorphError(where + ": no joint moves below world_link '" + world_link +
                       "' (a marionette needs at least one revolute or prismatic joint that is not a kinematic variable)");
    Vector q = Vector::Zero(nominal_model.numConfiguration());
    const YAML::Node rest = root["rest"];
    if (rest && rest["nominal"])
      for (const auto& kv : rest["nominal"]) {
        const std::string name = kv.first.as<std::string>();
        const int i = nominal_model.configurationIndex(name);
        if (i < 0 || i >= nominal_model.numDynamic())
          throw MorphError(where + ": rest.nominal: '" + name + "' is not a dynamic variable of " + d.name);
        q[i] = kv.second.as<double>();
      }
    placeStringsAboveHooks(nominal_model, q);
    if (rest && rest["equilibrium"] && rest["equilibrium"].as<bool>()) q = findRestPose(nominal_model, q).configuration;
    d.rest_configuration = q;
  } catch (const YAML::Exception& e) {
    throw MorphError(where + ":" + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  return d;
}

}  // namespace marionette_morph
