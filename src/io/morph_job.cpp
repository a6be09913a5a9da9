#include "marionette_morph/io/morph_job.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>

#include <dirent.h>

#include <Eigen/Geometry>

#include "marionette_morph/io/bvh_map.hpp"
#include "marionette_morph/io/csv.hpp"
#include "marionette_morph/io/model_file.hpp"
#include "marionette_morph/mapping/smoothing.hpp"
#include "../yaml_file.hpp"

namespace marionette_morph {

std::vector<std::string> builtinModelNames() {
  std::vector<std::string> names;
  const std::string dir = packageDirectory() + "/config";
  if (DIR* d = ::opendir(dir.c_str())) {
    const std::string suffix = ".model.yaml";
    while (const dirent* e = ::readdir(d)) {
      const std::string file = e->d_name;
      if (file.size() > suffix.size() && file.compare(file.size() - suffix.size(), suffix.size(), suffix) == 0)
        names.push_back(file.substr(0, file.size() - suffix.size()));
    }
    ::closedir(d);
  }
  std::sort(names.begin(), names.end());
  return names;
}

bool isPlainName(const std::string& name) {
  if (name.empty() || name.size() > 64) return false;
  for (const char c : name)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_' && c != '-') return false;
  return true;
}

std::shared_ptr<const Model> makeModel(const std::string& name) {
  if (!isPlainName(name))
    throw MorphError("'" + name + "' is not a model name (1 to 64 letters, digits, '_' and '-'; never a path)");
  const std::vector<std::string> names = builtinModelNames();
  if (std::find(names.begin(), names.end(), name) != names.end())
    return std::make_shared<const Model>(loadModelDescription(modelFilePath(name)));
  std::string known;
  for (const std::string& n : builtinModelNames()) known += (known.empty() ? "" : ", ") + n;
  throw MorphError("unknown model '" + name + "' (known models: " + known + ")");
}

std::string defaultConfigPath(const std::string& model_name) {
  return packageDirectory() + "/config/" + model_name + ".yaml";
}

namespace {
/// Reads a {name: weight} mapping into a vector over `names`; every name is required.
Vector namedWeights(const YAML::Node& node, const std::vector<std::string>& names, const std::string& where) {
  if (!node || !node.IsMap()) throw MorphError(where + ": missing (a mapping of variable name to weight)");
  Vector w(names.size());
  for (size_t i = 0; i < names.size(); ++i) {
    if (!node[names[i]]) throw MorphError(where + ": no weight for '" + names[i] + "'");
    try {
      w[i] = node[names[i]].as<double>();
    } catch (const YAML::Exception&) {
      throw MorphError(where + "." + names[i] + ": not a number");
    }
    if (!std::isfinite(w[i]) || w[i] < 0) throw MorphError(where + "." + names[i] + ": must be a finite weight >= 0");
  }
  for (const auto& kv : node) {
    const std::string key = kv.first.as<std::string>();
    if (std::find(names.begin(), names.end(), key) == names.end())
      throw MorphError(where + ": unknown variable '" + key + "'");
  }
  return w;
}
}  // namespace

namespace {
SourceMapDescription readMap(const YAML::Node& map, const std::string& default_name, const std::string& where) {
  if (!map.IsMap()) throw MorphError(where + ": must be a mapping with 'name' and 'joints'");
  SourceMapDescription description;
  description.name = map["name"] ? map["name"].as<std::string>() : default_name;
  if (!map["joints"] || !map["joints"].IsSequence()) throw MorphError(where + ".joints: missing (a list of {target, source})");
  for (const auto& j : map["joints"]) {
    JointMapEntry e;
    if (!j["target"] || !j["source"]) throw MorphError(where + ".joints: each entry needs 'target' and 'source'");
    e.target = j["target"].as<std::string>();
    e.source = j["source"].as<std::string>();
    if (j["scale"]) e.scale = j["scale"].as<double>();
    if (j["offset"]) e.offset = j["offset"].as<double>();
    description.joints.push_back(e);
  }
  return description;
}

/// `weights:`-style diagonal weights: position, velocity (every variable named), input,
/// terminal_scale.
CostWeights diagonalWeights(const Model& model, const YAML::Node& w, const std::string& where, double* terminal_scale) {
  std::vector<std::string> velocity_names;
  for (const std::string& n : model.configurationNames()) velocity_names.push_back(n + "_dot");
  CostWeights weights;
  const Vector position = namedWeights(w["position"], model.configurationNames(), where + ".position");
  const Vector velocity = namedWeights(w["velocity"], velocity_names, where + ".velocity");
  weights.state.resize(model.numState());
  weights.state << position, velocity;
  weights.input = namedWeights(w["input"], model.inputNames(), where + ".input");
  if ((weights.input.array() <= 0).any()) throw MorphError(where + ".input: every input weight must be > 0");
  double scale = 1.0;
  if (w["terminal_scale"]) scale = w["terminal_scale"].as<double>();
  if (!std::isfinite(scale) || scale < 0) throw MorphError(where + ".terminal_scale: must be a finite number >= 0");
  weights.terminal = weights.state * scale;
  for (const auto& kv : w) {
    const std::string key = kv.first.as<std::string>();
    if (key != "position" && key != "velocity" && key != "input" && key != "terminal_scale")
      throw MorphError(where + ": unknown key '" + key + "' (position, velocity, input, terminal_scale)");
  }
  if (terminal_scale) *terminal_scale = scale;
  return weights;
}

double finiteWeight(const YAML::Node& node, const std::string& where, double fallback) {
  if (!node) return fallback;
  double w;
  try {
    w = node.as<double>();
  } catch (const YAML::Exception&) {
    throw MorphError(where + ": not a number");
  }
  if (!std::isfinite(w) || w < 0) throw MorphError(where + ": must be a finite weight >= 0");
  return w;
}

/// `cost_terms:`: a list of {name, type: body_orientation | body_position, weight,
/// terminal_weight, bodies: {body: weight} (and metric: chordal | geodesic) | points:
/// [{name, body, offset, weight}]}.
std::vector<std::shared_ptr<const CostTerm>> costTerms(const Model& model, const YAML::Node& list,
                                                      const std::string& where, double terminal_scale) {
  if (!list.IsSequence()) throw MorphError(where + ": must be a list of terms");
  std::vector<std::shared_ptr<const CostTerm>> terms;
  for (size_t i = 0; i < list.size(); ++i) {
    const YAML::Node t = list[i];
    const std::string at = where + "[" + std::to_string(i) + "]";
    if (!t.IsMap() || !t["name"] || !t["type"]) throw MorphError(at + ": each term needs 'name' and 'type'");
    const std::string name = t["name"].as<std::string>(), type = t["type"].as<std::string>();
    const std::string here = where + "." + name;
    const double weight = finiteWeight(t["weight"], here + ".weight", 1.0);
    const double terminal = finiteWeight(t["terminal_weight"], here + ".terminal_weight", weight * terminal_scale);
    for (const auto& kv : t) {
      const std::string key = kv.first.as<std::string>();
      if (key != "name" && key != "type" && key != "weight" && key != "terminal_weight" && key != "bodies" &&
          key != "points" && key != "joints" && key != "margin_deg" && key != "scale" && key != "metric")
        throw MorphError(here + ": unknown key '" + key + "'");
    }
    try {
      if (type == "body_orientation") {
        if (!t["bodies"] || !t["bodies"].IsMap()) throw MorphError(here + ".bodies: missing (a mapping of body to weight)");
        std::vector<TrackedBody> bodies;
        for (const auto& kv : t["bodies"]) {
          const std::string body = kv.first.as<std::string>();
          bodies.push_back({body, finiteWeight(kv.second, here + ".bodies." + body, 1.0)});
        }
        OrientationMetric metric = OrientationMetric::kChordal;
        if (t["metric"]) {
          const std::string m = t["metric"].as<std::string>();
          if (m == "geodesic") metric = OrientationMetric::kGeodesic;
          else if (m != "chordal") throw MorphError(here + ".metric: '" + m + "' is not chordal or geodesic");
        }
        terms.push_back(makeBodyOrientation(model, name, bodies, weight, terminal, metric));
      } else if (type == "body_position") {
        if (!t["points"] || !t["points"].IsSequence()) throw MorphError(here + ".points: missing (a list of {name, body, offset, weight})");
        std::vector<TrackedPoint> points;
        for (size_t k = 0; k < t["points"].size(); ++k) {
          const YAML::Node p = t["points"][k];
          const std::string pat = here + ".points[" + std::to_string(k) + "]";
          if (!p.IsMap() || !p["name"] || !p["body"]) throw MorphError(pat + ": needs 'name' and 'body'");
          TrackedPoint point;
          point.name = p["name"].as<std::string>();
          point.body = p["body"].as<std::string>();
          if (p["offset"]) {
            if (!p["offset"].IsSequence() || p["offset"].size() != 3) throw MorphError(pat + ".offset: must be [x, y, z] (m)");
            for (int c = 0; c < 3; ++c) point.offset[c] = p["offset"][c].as<double>();
          }
          point.weight = finiteWeight(p["weight"], pat + ".weight", 1.0);
          points.push_back(point);
        }
        terms.push_back(makeBodyPosition(model, name, points, weight, terminal));
      } else if (type == "tension_effort") {
        if (!t["scale"]) throw MorphError(here + ".scale: missing (N)");
        terms.push_back(makeTensionEffort(model, name, t["scale"].as<double>(), weight));
      } else if (type == "singularity_guard") {
        if (!t["joints"] || !t["joints"].IsSequence()) throw MorphError(here + ".joints: missing (the chains' middle joints)");
        if (!t["margin_deg"]) throw MorphError(here + ".margin_deg: missing (degrees from the singular set)");
        terms.push_back(makeSingularityGuard(model, name, t["joints"].as<std::vector<std::string>>(),
                                             t["margin_deg"].as<double>() * M_PI / 180.0, weight));
      } else {
        throw MorphError(here + ".type: '" + type + "' is not body_orientation, body_position or singularity_guard");
      }
    } catch (const MorphError& e) {
      const std::string what = e.what();
      throw MorphError(what.rfind(where, 0) == 0 ? what : here + ": " + what);
    }
  }
  return terms;
}

MorphConfig configFromYaml(const std::string& model_name, const YAML::Node& root, const std::string& where) {
  MorphConfig config;
  config.model = makeModel(model_name);
  const Model& model = *config.model;
  const std::string& path = where;
  try {
    if (!root.IsMap()) throw MorphError(path + ": the configuration must be a mapping");
    if (root["model"] && root["model"].as<std::string>() != model_name)
      throw MorphError(path + ": configuration is for model '" + root["model"].as<std::string>() + "', not '" + model_name + "'");
    if (!root["map"]) throw MorphError(path + ": missing 'map'");
    config.map = readMap(root["map"], model_name + "_map", path + ": map");
    if (root["maps"]) {
      if (!root["maps"].IsSequence()) throw MorphError(path + ": maps: must be a list of maps");
      for (size_t i = 0; i < root["maps"].size(); ++i)
        config.alternative_maps.push_back(
            readMap(root["maps"][i], model_name + "_map_" + std::to_string(i + 1), path + ": maps[" + std::to_string(i) + "]"));
    }
    for (size_t i = 0; i < config.alternative_maps.size(); ++i) {
      const std::string& name = config.alternative_maps[i].name;
      bool repeated = name == config.map.name;
      for (size_t j = 0; j < i; ++j) repeated |= config.alternative_maps[j].name == name;
      if (repeated) throw MorphError(path + ": maps: the map name '" + name + "' is used twice");
    }
    const YAML::Node w = root["weights"];
    if (!w) throw MorphError(path + ": missing 'weights'");
    config.weights = diagonalWeights(model, w, path + ": weights", &config.terminal_scale);
    config.regulator_weights = root["regulator_weights"]
                                   ? diagonalWeights(model, root["regulator_weights"], path + ": regulator_weights", nullptr)
                                   : config.weights;
    if (root["cost_terms"]) config.cost_terms = costTerms(model, root["cost_terms"], path + ": cost_terms", config.terminal_scale);
    if (root["strings"]) {
      const std::string mode = root["strings"].as<std::string>();
      if (mode != "taut" && mode != "bilateral")
        throw MorphError(path + ": strings: must be 'taut' (they only pull: tension >= each string's min_tension) or "
                         "'bilateral' (they may push: the paper's problem), not '" + mode + "'");
      config.taut_strings = mode == "taut";
    }
    if (root["lead_in"]) config.lead_in = finiteWeight(root["lead_in"], path + ": lead_in", 0.0);
    if (root["output_rate"]) config.output_rate = root["output_rate"].as<double>();
    if (!(config.output_rate > 0 && std::isfinite(config.output_rate))) throw MorphError(path + ": output_rate must be > 0");
    if (root["source_smoothing_hz"]) config.source_smoothing_hz = root["source_smoothing_hz"].as<double>();
    if (!(config.source_smoothing_hz >= 0 && std::isfinite(config.source_smoothing_hz)))
      throw MorphError(path + ": source_smoothing_hz must be >= 0 (0: no smoothing)");
    if (root["optimizer"]) applyOptions(root["optimizer"], config.options, path + ": optimizer");
  } catch (const YAML::Exception& e) {
    throw MorphError(path + ":" + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  return config;
}
}  // namespace

MorphConfig loadMorphConfig(const std::string& model_name, const std::string& config_path) {
  makeModel(model_name);  // an unknown model is named before its file is looked for
  const std::string path = config_path.empty() ? defaultConfigPath(model_name) : config_path;
  const YAML::Node root = loadYamlFile(path, "the configuration file");
  return configFromYaml(model_name, root, path);
}

MorphConfig parseMorphConfig(const std::string& model_name, const std::string& yaml_text, const std::string& where) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw MorphError(where + ": " + e.msg);
  }
  return configFromYaml(model_name, root, where);
}

void MorphConfig::selectMap(const std::string& name) {
  if (name.empty() || name == map.name) return;
  for (SourceMapDescription& m : alternative_maps)
    if (m.name == name) {
      std::swap(map, m);
      return;
    }
  std::string known = map.name;
  for (const SourceMapDescription& m : alternative_maps) known += ", " + m.name;
  throw MorphError("unknown map '" + name + "' for model '" + model->name() + "' (known maps: " + known + ")");
}

namespace {
bool isBvh(const std::string& path) {
  return path.size() > 4 && (path.compare(path.size() - 4, 4, ".bvh") == 0 || path.compare(path.size() - 4, 4, ".BVH") == 0);
}

/// Frames [first, last] of a BVH motion in the window [start, start + duration).
void bvhWindow(const BvhMotion& motion, double start, double duration, int& first, int& last) {
  first = static_cast<int>(std::ceil(start / motion.frame_time - 1e-9));
  last = duration > 0 ? first + static_cast<int>(std::lround(duration / motion.frame_time)) - 1 : -1;
  if (first >= motion.numFrames()) throw MorphError(motion.origin + ": --start " + std::to_string(start) + " s is past the end");
  last = std::min(last, motion.numFrames() - 1);
}

void checkHorizon(const std::string& path, const SourceMotion& motion, const SourceReadOptions& options) {
  if (options.max_horizon > 0 && motion.duration() > options.max_horizon) {
    char text[200];
    std::snprintf(text, sizeof text,
                  ": the motion's %.3f s are beyond the limit of %.3g s (--max-horizon of morph and morph_client; or "
                  "a shorter window with --start and --duration)",
                  motion.duration(), options.max_horizon);
    throw MorphError(path + text);
  }
}

void applyLimitOption(SourceReadOptions& options, const std::string& key, const std::string& value) {
  char* end = nullptr;
  const double v = std::strtod(value.c_str(), &end);
  if (value.empty() || *end != '\0' || !(v > 0) || !std::isfinite(v))
    throw MorphError("--" + key + ": '" + value + "' is not a number > 0");
  auto count = [&](double limit) {
    if (v != std::floor(v) || v > limit)
      throw MorphError("--" + key + ": '" + value + "' is not a whole number up to " + std::to_string(static_cast<long>(limit)));
  };
  if (key == "max-file-mb") {
    if (v > 1e6) throw MorphError("--" + key + ": '" + value + "' MB is more than this machine can read");
    options.limits.max_file_bytes = static_cast<std::uint64_t>(v * (1 << 20));
  } else if (key == "max-samples") {
    count(1e12);
    options.limits.max_samples = static_cast<long>(v);
  } else if (key == "max-channels") {
    count(1e9);
    options.limits.max_channels = static_cast<int>(v);
  } else {
    options.max_horizon = v;  // max-horizon
  }
}
}  // namespace

void applyLimitOptions(SourceReadOptions& options, const std::map<std::string, std::string>& values) {
  for (const char* option : kLimitOptions) {
    const auto it = values.find(option + 2);
    if (it != values.end()) applyLimitOption(options, it->first, it->second);
  }
}

SourceRecording readSource(const std::string& path, const std::string& config_path, const SourceReadOptions& options) {
  const double start = options.start, duration = options.duration;
  SourceRecording recording;
  if (isBvh(path)) {
    BvhMotion motion = readBvh(path, options.limits);
    const BvhMapDescription map = loadBvhMap(config_path);
    if (!options.keep_leading_pose) {
      const LeadingPose pose = detectLeadingPose(motion);
      if (pose.frames > 0) {
        const std::string held = pose.frames == 1 ? "frame 0 holds" : "frames 0 to " + std::to_string(pose.frames - 1) + " hold";
        char text[400];
        std::snprintf(text, sizeof text,
                      "%s: %s a pose that the motion leaves in one frame (%s turns %.0f degrees, against at most "
                      "%.1f between frames over the next second): a calibration pose, dropped; time 0 is frame %d "
                      "(--keep-leading-pose keeps it)",
                      path.c_str(), held.c_str(), pose.joint.c_str(), pose.jump * 180.0 / M_PI,
                      pose.motion_turn * 180.0 / M_PI, pose.frames);
        recording.notes.push_back(text);
        motion.frames = motion.frames.bottomRows(motion.numFrames() - pose.frames).eval();
      }
    }
    int first, last;
    bvhWindow(motion, start, duration, first, last);
    recording.motion = mapBvh(motion, map, first, last);
    checkHorizon(path, recording.motion, options);
    recording.skeleton = actorSkeleton(motion, map, first, last);
    return recording;
  }
  SourceMotion& motion = recording.motion;
  motion = readSourceCsv(path, options.limits);
  if (start > 0 || duration > 0) {
    std::vector<int> keep;
    for (size_t k = 0; k < motion.times.size(); ++k)
      if (motion.times[k] >= start - 1e-12 && (duration <= 0 || motion.times[k] <= start + duration + 1e-12))
        keep.push_back(static_cast<int>(k));
    Matrix positions(keep.size(), motion.joints.size());
    std::vector<double> times;
    for (size_t i = 0; i < keep.size(); ++i) {
      positions.row(i) = motion.positions.row(keep[i]);
      times.push_back(motion.times[keep[i]]);
    }
    motion.times = times;
    motion.positions = positions;
    validateSourceMotion(motion);
  }
  checkHorizon(path, motion, options);
  return recording;
}

SourceMotion readSourceMotion(const std::string& path, const std::string& config_path, const SourceReadOptions& options) {
  return readSource(path, config_path, options).motion;
}

std::string unsmoothedSourceHint(const MorphConfig& config, const SolverResult& result) {
  const bool stalled = result.status == SolverStatus::kLineSearchFailed || result.status == SolverStatus::kIterationLimit ||
                       result.status == SolverStatus::kConstraintsViolated;
  if (!stalled || config.source_smoothing_hz > 0) return {};
  return " (the source is not smoothed: if it is noisy, e.g. motion capture, set source_smoothing_hz in the "
         "config, e.g. 5)";
}

std::shared_ptr<const CostModel> buildCostModel(const MorphConfig& config) {
  auto cost = std::make_shared<CostModel>();
  cost->terms.push_back(makeStateTracking("joints", config.weights.state, 1.0, config.terminal_scale));
  cost->terms.push_back(makeInputTracking("inputs", config.weights.input));
  cost->terms.insert(cost->terms.end(), config.cost_terms.begin(), config.cost_terms.end());
  cost->validate();
  return cost;
}

MorphProblem buildMorphProblem(const MorphConfig& config, const SourceMotion& recorded) {
  const Model& model = *config.model;
  SourceMotion motion = recorded;
  motion.times = unroundedSampleTimes(recorded.times);
  Matrix configurations =
      mapConfigurations(model, config.map, config.source_smoothing_hz > 0 ? smoothSourceMotion(motion, config.source_smoothing_hz) : motion);
  if (config.lead_in > 0.0) enterFromRest(model, motion.times, config.lead_in, configurations);
  MorphProblem problem;
  problem.model = config.model;
  problem.desired = std::make_shared<const DesiredTrajectory>(model, motion.times, configurations);
  problem.cost = buildCostModel(config);
  problem.regulator = config.regulator_weights;
  problem.start_time = motion.times.front();
  problem.end_time = motion.times.back();
  problem.initial_state = model.restState();
  auto constraints = std::make_shared<ConstraintSet>(modelConstraints(model, config.taut_strings));
  for (const VariableBound& b : constraints->bounds) {
    const double value = problem.initial_state[b.variable];
    if (value < b.lower || value > b.upper) {
      char text[300];
      std::snprintf(text, sizeof text,
                    "model '%s': its rest state has %s = %.6g m, outside its rig limit [%g, %g] m: no motion from there "
                    "can keep it (widen rig_limits, or move the rest pose)",
                    model.name().c_str(), model.configurationNames()[b.variable].c_str(), value, b.lower, b.upper);
      throw MorphError(text);
    }
  }
  if (!constraints->empty()) problem.constraints = std::move(constraints);
  problem.grid = uniformGrid(problem.start_time, problem.end_time, 1.0 / config.output_rate);
  problem.validate();
  return problem;
}

namespace {
/// Adds sample k (time t) to the last interval if it continues it, else starts one.
void markSample(std::vector<std::pair<double, double>>& intervals, const std::vector<double>& grid, int k) {
  if (!intervals.empty() && k > 0 && intervals.back().second == grid[k - 1]) intervals.back().second = grid[k];
  else intervals.emplace_back(grid[k], grid[k]);
}
}  // namespace

SampledResult sampleResult(const MorphProblem& problem, const TrajectoryPair& trajectory, double off_track_threshold) {
  const Model& model = *problem.model;
  const int n = static_cast<int>(problem.grid.size()), nx = model.numState(), nu = model.numInput(),
            nq = model.numConfiguration(), ns = model.numStrings();
  SampledResult s;
  s.times = problem.grid;
  s.states.resize(n, nx);
  s.inputs.resize(n, nu);
  s.tensions.resize(n, ns);
  s.accelerations.resize(n, nq);
  s.desired_accelerations.resize(n, nq);
  s.desired_states.resize(n, nx);
  s.desired_inputs.resize(n, nu);
  s.pushing_intervals.resize(ns);
  s.off_track_threshold = off_track_threshold;
  s.off_track_intervals.resize(model.numDynamic());
  s.max_position_error = Vector::Zero(nq);
  s.min_string_leverage = Vector::Constant(ns, std::numeric_limits<double>::infinity());
  s.min_string_leverage_time = Vector::Zero(ns);
  ModelData data(model);
  Vector x(nx), u(nu), xd(nx), ud(nu), qdd(nq);
  Vector squared = Vector::Zero(nq);
  // What the bodies show: each moving body's orientation, the cost's tracked points.
  struct Point {
    std::string name;
    int body;
    Vector3 offset;
  };
  // The cost's tracked bodies and points; without any, every moving body with mass
  // (the virtual links of a chain of hinges carry none) and its joint origin.
  std::vector<int> bodies;
  for (const TrackedBody& b : trackedBodies(*problem.cost)) bodies.push_back(model.bodyIndex(b.body));
  if (bodies.empty())
    for (int b = 0; b < model.numBodies(); ++b)
      if (!jointChain(model, b).empty() && model.description().bodies[b].mass > 0.0) bodies.push_back(b);
  for (const int b : bodies) s.orientation_bodies.push_back(model.description().bodies[b].name);
  std::vector<Point> points;
  for (const TrackedPoint& p : trackedPoints(*problem.cost)) points.push_back({p.name, model.bodyIndex(p.body), p.offset});
  if (points.empty())
    for (const int b : bodies) points.push_back({model.description().bodies[b].name, b, Vector3::Zero()});
  for (const Point& p : points) s.tracked_points.push_back(p.name);
  const int nbody = static_cast<int>(bodies.size()), npoint = static_cast<int>(points.size());
  Vector angle_squared = Vector::Zero(nbody), point_squared = Vector::Zero(npoint);
  s.max_orientation_error = s.max_orientation_error_time = Vector::Zero(nbody);
  s.max_point_error = s.max_point_error_time = Vector::Zero(npoint);
  BodyFrames frames, desired_frames;
  Cost cost = problem.makeCost();
  const int nterms = cost.numTerms();
  for (const auto& term : problem.cost->terms) s.cost_term_names.push_back(term->name());
  s.cost_term_running = Vector::Zero(nterms);
  Vector term_values(nterms), previous_values(nterms);
  for (int k = 0; k < n; ++k) {
    const double t = problem.grid[k];
    trajectory.x.evaluate(t, x);
    trajectory.u.evaluate(t, u);
    problem.desired->evaluate(t, xd, ud);
    problem.desired->evaluateAcceleration(t, qdd);
    s.desired_accelerations.row(k) = qdd.transpose();
    computeDynamics(model, data, x, u);
    cost.runningTerms(t, x, u, term_values);
    if (k > 0) s.cost_term_running += 0.5 * (t - problem.grid[k - 1]) * (term_values + previous_values);
    previous_values = term_values;
    if (k == n - 1) {
      s.cost_term_terminal.resize(nterms);
      cost.terminalTerms(x, s.cost_term_terminal);
    }
    computeBodyFrames(model, x.head(nq), frames);
    computeBodyFrames(model, xd.head(nq), desired_frames);
    for (int i = 0; i < nbody; ++i) {
      const int b = bodies[i];
      const double angle = Eigen::AngleAxisd(frames.rotation[b].transpose() * desired_frames.rotation[b]).angle();
      angle_squared[i] += angle * angle;
      if (angle > s.max_orientation_error[i]) {
        s.max_orientation_error[i] = angle;
        s.max_orientation_error_time[i] = t;
      }
    }
    for (int i = 0; i < npoint; ++i) {
      const Point& p = points[i];
      const double error = (attachedVector(frames, p.body, p.offset, Attachment::kPoint) -
                            attachedVector(desired_frames, p.body, p.offset, Attachment::kPoint))
                               .norm();
      point_squared[i] += error * error;
      if (error > s.max_point_error[i]) {
        s.max_point_error[i] = error;
        s.max_point_error_time[i] = t;
      }
    }
    s.states.row(k) = x.transpose();
    s.inputs.row(k) = u.transpose();
    s.tensions.row(k) = data.tension.transpose();
    s.accelerations.row(k) = data.xdot.tail(nq).transpose();
    s.desired_states.row(k) = xd.transpose();
    s.desired_inputs.row(k) = ud.transpose();
    const Vector error = (x.head(nq) - xd.head(nq)).cwiseAbs();
    squared += error.cwiseAbs2();
    s.max_position_error = s.max_position_error.cwiseMax(error);
    for (int i = 0; i < model.numDynamic(); ++i)
      if (error[i] > off_track_threshold) markSample(s.off_track_intervals[i], problem.grid, k);
    if (ns > 0) s.max_loop_residual = std::max(s.max_loop_residual, constraintResidual(model, x.head(nq)).lpNorm<Eigen::Infinity>());
    for (int j = 0; j < ns; ++j) {
      if (data.tension[j] < 0.0) markSample(s.pushing_intervals[j], problem.grid, k);
      const double leverage = data.constraint_jacobian.row(j).head(model.numDynamic()).norm();
      if (leverage < s.min_string_leverage[j]) {
        s.min_string_leverage[j] = leverage;
        s.min_string_leverage_time[j] = t;
      }
    }
  }
  // The strings and rig limits between the samples too (inputs linear between them).
  const ConstraintSet limits = modelConstraints(model, true);
  const ConstraintReport report = checkConstraints(model, limits, trajectory.x, trajectory.u, 4);
  s.taut_strings = problem.constraints && problem.constraints->min_tension.size() > 0;
  s.string_min_tension = limits.min_tension;
  s.least_tension = report.least_tension;
  s.least_tension_time = report.least_tension_time;
  s.below_min_tension_intervals = report.below_min_tension;
  s.rig_limit_margin = report.bound_margin;
  s.rms_position_error = (squared / n).cwiseSqrt();
  s.rms_orientation_error = (angle_squared / n).cwiseSqrt();
  s.rms_point_error = (point_squared / n).cwiseSqrt();
  return s;
}

}  // namespace marionette_morph
