#include "harnesses.hpp"

#include <ros/serialization.h>
#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdlib>
#include <limits>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "marionette_morph/MorphAction.h"
#include "marionette_morph/core/model.hpp"
#include "marionette_morph/io/bvh.hpp"
#include "marionette_morph/io/bvh_map.hpp"
#include "marionette_morph/io/csv.hpp"
#include "marionette_morph/io/model_file.hpp"
#include "marionette_morph/io/morph_job.hpp"
#include "marionette_morph/ros/conversions.hpp"

namespace marionette_morph {
namespace fuzz {

namespace {
std::string text(const std::uint8_t* data, std::size_t size) { return std::string(reinterpret_cast<const char*>(data), size); }

std::string packageFile(const std::string& relative) { return std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/" + relative; }

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

/// A scratch folder of this process with config/ and urdf/ beside each other, as the
/// package lays its model files out; removed when the process exits normally.
class ScratchFolder {
 public:
  ScratchFolder() {
    char pattern[] = "/tmp/marionette_morph_fuzz_XXXXXX";
    if (const char* made = ::mkdtemp(pattern)) {
      path_ = made;
      std::filesystem::create_directories(path_ + "/config");
      std::filesystem::create_directories(path_ + "/urdf");
    }
  }
  ~ScratchFolder() {
    std::error_code ignored;
    if (!path_.empty()) std::filesystem::remove_all(path_, ignored);
  }
  ScratchFolder(const ScratchFolder&) = delete;
  ScratchFolder& operator=(const ScratchFolder&) = delete;
  /// The folder ("/tmp" if none could be made: the harness then still runs).
  const std::string& path() const { return path_.empty() ? fallback_ : path_; }

 private:
  std::string path_;
  const std::string fallback_ = "/tmp";
};

const std::string& scratch() {
  static const ScratchFolder folder;
  return folder.path();
}

void write(const std::string& path, const std::string& content) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << content;
}

/// A model's two files written to the scratch folder as the package lays them out (the
/// YAML names ../urdf/paper_arm.urdf), both every time (the harnesses share the folder),
/// then loaded and made a Model (its checks).
int loadModelFiles(const std::string& model_yaml, const std::string& urdf) {
  const std::string yaml_path = scratch() + "/config/paper_arm.model.yaml";
  write(yaml_path, model_yaml);
  write(scratch() + "/urdf/paper_arm.urdf", urdf);
  try {
    Model model(loadModelDescription(yaml_path));
  } catch (const MorphError&) {
  }
  return 0;
}

/// Bytes read as the fields of a message: little-endian numbers, length-prefixed text.
class Bytes {
 public:
  Bytes(const std::uint8_t* data, std::size_t size) : data_(data), size_(size) {}
  std::uint8_t byte() { return pos_ < size_ ? data_[pos_++] : 0; }
  std::uint32_t u32() {
    std::uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v |= static_cast<std::uint32_t>(byte()) << (8 * i);
    return v;
  }
  double number() {
    // Half the time a value from a short list of awkward ones, else raw bits.
    static const double awkward[] = {0.0, -0.0, 1.0, -1.0, 0.01, 1e-300, 1e300, -1e300, 120.0, 1e9,
                                     std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                                     -std::numeric_limits<double>::infinity(), std::numeric_limits<double>::denorm_min()};
    const std::uint8_t pick = byte();
    if (pick < 128) return awkward[pick % (sizeof awkward / sizeof awkward[0])];
    std::uint64_t bits = 0;
    for (int i = 0; i < 8; ++i) bits |= static_cast<std::uint64_t>(byte()) << (8 * i);
    double v;
    std::memcpy(&v, &bits, sizeof v);
    return v;
  }
  std::string name() {
    static const char* names[] = {"shoulder", "elbow", "", "paper_arm", "paper_arm_gentle", "puppet", "../paper_arm",
                                  "given", "string_tracking", "/etc/passwd", "string_x"};
    const std::uint8_t pick = byte();
    if (pick < 200) return names[pick % (sizeof names / sizeof names[0])];
    std::string s;
    for (std::uint8_t n = byte() % 16; n > 0; --n) s += static_cast<char>(byte());
    return s;
  }
  std::size_t count(std::size_t most) { return byte() % (most + 1); }
  bool done() const { return pos_ >= size_; }

 private:
  const std::uint8_t* data_;
  std::size_t size_, pos_ = 0;
};

/// Whether every array and string length in a serialized Morph goal fits in the bytes
/// that follow it (the goal's wire layout, in the order of Morph.action). roscpp sizes
/// each array by its length field before it reads the elements and finds the message
/// short: a message of a few bytes can make it allocate gigabytes before it refuses
/// it (ROS 1's transport; see the README's trust model). Such inputs are left out here,
/// so that the fuzzer spends its time on goals that roscpp can deliver.
class WireScan {
 public:
  WireScan(const std::uint8_t* data, std::size_t size) : left_(size), data_(data) {}
  bool goal() {
    return text() && header() && array(4, [&] { return text(); }) && array(24, [&] { return point(); }) && text() &&
           skip(4 + 8) && text() && header() && array(4, [&] { return text(); }) && array(4, [&] { return skip(4); }) &&
           array(12, [&] { return skip(8) && array(24, [&] { return skip(24); }); }) && skip(8);
  }

 private:
  bool skip(std::size_t n) {
    if (n > left_) return false;
    left_ -= n;
    data_ += n;
    return true;
  }
  bool length(std::uint32_t& n) {
    if (left_ < 4) return false;
    n = static_cast<std::uint32_t>(data_[0]) | static_cast<std::uint32_t>(data_[1]) << 8 |
        static_cast<std::uint32_t>(data_[2]) << 16 | static_cast<std::uint32_t>(data_[3]) << 24;
    return skip(4);
  }
  bool text() {
    std::uint32_t n = 0;
    return length(n) && skip(n);
  }
  bool header() { return skip(12) && text(); }
  /// An array of elements of at least `least` bytes each, each read by `element`.
  template <class Element>
  bool array(std::size_t least, Element element) {
    std::uint32_t n = 0;
    if (!length(n) || static_cast<std::uint64_t>(n) * least > left_) return false;
    for (std::uint32_t i = 0; i < n; ++i)
      if (!element()) return false;
    return true;
  }
  bool numbers() { return array(8, [&] { return skip(8); }); }
  bool point() { return numbers() && numbers() && numbers() && numbers() && skip(8); }

  std::size_t left_;
  const std::uint8_t* data_;
};

/// The models a server serves (read once).
const std::map<std::string, MorphConfig>& servedConfigs() {
  static const std::map<std::string, MorphConfig> configs = {{"paper_arm", loadMorphConfig("paper_arm")}};
  return configs;
}

/// Limits small enough that a valid goal costs little beyond reading (the horizon
/// within 5 s: the desired trajectory is built for it).
GoalLimits fuzzLimits() {
  GoalLimits limits;
  limits.max_horizon = 5.0;
  limits.max_source_points = 2000;
  return limits;
}

int checkGoal(const MorphGoal& goal) {
  try {
    readMorphGoal(goal, servedConfigs(), fuzzLimits());
  } catch (const MorphError&) {
  }
  return 0;
}
}  // namespace

int bvh(const std::uint8_t* data, std::size_t size) {
  static const BvhMapDescription map = loadBvhMap(defaultConfigPath("puppet"));
  InputLimits limits;
  limits.max_samples = 5000;  // a valid file is mapped: its frames bound the work
  try {
    const BvhMotion motion = parseBvh(text(data, size), "fuzz.bvh", limits);
    detectLeadingPose(motion);
    mapBvh(motion, map);
  } catch (const MorphError&) {
  }
  return 0;
}

int csv(const std::uint8_t* data, std::size_t size) {
  try {
    parseSourceCsv(text(data, size), "fuzz.csv");
  } catch (const MorphError&) {
  }
  return 0;
}

int modelYaml(const std::uint8_t* data, std::size_t size) {
  static const std::string arm_urdf = slurp(packageFile("urdf/paper_arm.urdf"));
  return loadModelFiles(text(data, size), arm_urdf);
}

int urdf(const std::uint8_t* data, std::size_t size) {
  static const std::string arm_yaml = slurp(packageFile("config/paper_arm.model.yaml"));
  return loadModelFiles(arm_yaml, text(data, size));
}

int config(const std::uint8_t* data, std::size_t size) {
  try {
    parseMorphConfig("paper_arm", text(data, size), "fuzz.yaml");
  } catch (const MorphError&) {
  }
  return 0;
}

int options(const std::uint8_t* data, std::size_t size) {
  try {
    YAML::Node node;
    try {
      node = YAML::Load(text(data, size));
    } catch (const YAML::Exception&) {
      return 0;  // not YAML: the options reader's own file loader names it (loadYamlFile)
    }
    SolverOptions o;
    applyOptions(node, o, "fuzz.yaml");
  } catch (const MorphError&) {
  }
  return 0;
}

int goalMessage(const std::uint8_t* data, std::size_t size) {
  if (!WireScan(data, size).goal()) return 0;
  MorphGoal goal;
  try {
    ros::serialization::IStream stream(const_cast<std::uint8_t*>(data), static_cast<std::uint32_t>(size));
    ros::serialization::deserialize(stream, goal);
  } catch (const ros::Exception&) {
    return 0;  // roscpp refuses it before any subscriber callback
  }
  return checkGoal(goal);
}

int goalFields(const std::uint8_t* data, std::size_t size) {
  Bytes in(data, size);
  MorphGoal goal;
  goal.model = in.name();
  goal.map = in.name();
  goal.max_iterations = static_cast<std::int32_t>(in.u32());
  goal.tolerance = in.number();
  goal.initial_guess = in.name();
  goal.max_wall_time = in.number();
  for (std::size_t n = in.count(3); n > 0; --n) goal.source.joint_names.push_back(in.name());
  const std::size_t points = in.byte() < 16 ? in.u32() % 3000 : in.count(40);
  double t = 0.0;
  for (std::size_t k = 0; k < points && !(in.done() && k > 4); ++k) {
    trajectory_msgs::JointTrajectoryPoint p;
    for (std::size_t j = in.byte() < 240 ? goal.source.joint_names.size() : in.count(4); j > 0; --j)
      p.positions.push_back(in.byte() < 220 ? 0.01 * (in.byte() - 128) : in.number());
    t += in.byte() < 230 ? 0.01 : in.number();
    if (std::isfinite(t) && std::abs(t) < 1e8) p.time_from_start = ros::Duration(t);
    goal.source.points.push_back(p);
  }
  for (std::size_t n = in.count(3); n > 0; --n) goal.source_skeleton.point_names.push_back(in.name());
  for (std::size_t n = in.count(4); n > 0; --n) goal.source_skeleton.segments.push_back(in.u32() % 8);
  for (std::size_t n = in.count(3); n > 0; --n) {
    SkeletonFrame frame;
    const double at = in.number();
    if (std::isfinite(at) && std::abs(at) < 1e8) frame.time_from_start = ros::Duration(at);
    for (std::size_t m = in.count(4); m > 0; --m) {
      geometry_msgs::Point point;
      point.x = in.number();
      frame.points.push_back(point);
    }
    goal.source_skeleton.frames.push_back(frame);
  }
  return checkGoal(goal);
}

const std::vector<Harness>& harnesses() {
  static const std::vector<Harness> all = {{"bvh", bvh},       {"csv", csv},           {"modelYaml", modelYaml},
                                           {"urdf", urdf},     {"config", config},     {"options", options},
                                           {"goalMessage", goalMessage}, {"goalFields", goalFields}};
  return all;
}

}  // namespace fuzz
}  // namespace marionette_morph
