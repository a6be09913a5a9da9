// A morph from configuration to sampled result, shared by the CLI, the benchmark,
// the tests (and the ROS server): which model, which map, which weights and options,
// and the conversion of the optimizer's result to fixed-rate samples.
#pragma once

#include <map>
#include <memory>
#include <string>

#include "marionette_morph/io/input_limits.hpp"
#include "marionette_morph/mapping/skeleton.hpp"
#include "marionette_morph/mapping/source_map.hpp"
#include "marionette_morph/pronto/solver.hpp"

namespace marionette_morph {

/// A model's or a map's name: 1 to 64 letters, digits, '_' and '-' (never a path).
bool isPlainName(const std::string& name);

/// Names of the package's models: every config/<name>.model.yaml.
std::vector<std::string> builtinModelNames();
/// A model by name, loaded from config/<name>.model.yaml (and its URDF); throws
/// MorphError naming the known ones.
std::shared_ptr<const Model> makeModel(const std::string& name);

struct MorphConfig {
  std::shared_ptr<const Model> model;
  SourceMapDescription map;                        ///< the map in use (the default: `map:`)
  std::vector<SourceMapDescription> alternative_maps;  ///< the others (`maps:`), by name
  /// `weights:` the joint tracking terms (state: positions and rates, input), the cost
  /// terms named "joints" and "inputs"; terminal = state * terminal_scale.
  CostWeights weights;
  double terminal_scale = 1.0;
  /// `cost_terms:` the terms beside them (body orientations and positions), in order.
  std::vector<std::shared_ptr<const CostTerm>> cost_terms;
  /// `lead_in:` (s) the entrance: the desired configuration eases from the marionette's
  /// rest into the mapped motion over this time (enterFromRest). 0: none.
  double lead_in = 0.0;
  /// `regulator_weights:` (same layout as `weights:`) the projection operator's base
  /// weights; `weights:` if absent.
  CostWeights regulator_weights;
  /// `strings:` "taut" (the default: every string's tension stays at or above its
  /// min_tension, a constraint of the optimization) or "bilateral" (strings may push,
  /// as rods: the paper's problem). The model's rig limits hold either way.
  bool taut_strings = true;
  SolverOptions options;
  double output_rate = 100.0;  ///< Hz: the knot grid and the result samples
  /// Hz: the source's joint values are low-pass filtered (zero phase, see
  /// smoothSamples) at this cutoff before the map; 0: taken as they are.
  double source_smoothing_hz = 0.0;

  /// Makes the map called `name` the one in use ("" keeps the default); throws
  /// MorphError naming the known maps.
  void selectMap(const std::string& name);
};

/// The package's default configuration file of a model: config/<model>.yaml.
std::string defaultConfigPath(const std::string& model_name);
/// Loads model, map, weights (by variable name) and optimizer options from YAML.
/// Layout: see config/paper_arm.yaml. Errors name the file and the key.
MorphConfig loadMorphConfig(const std::string& model_name, const std::string& config_path = "");
/// The same from YAML text (e.g. the ROS parameters of a model); `where` names the
/// source in error messages.
MorphConfig parseMorphConfig(const std::string& model_name, const std::string& yaml_text, const std::string& where);

/// A source read from a file: its motion, and its own skeleton for drawing beside the
/// marionette (the actor's for BVH, see actorSkeleton; no frames for CSV).
struct SourceRecording {
  SourceMotion motion;
  Skeleton skeleton;
  /// What the reader did that the user should know of (e.g. a leading calibration
  /// pose dropped), one sentence each, for the tools to print.
  std::vector<std::string> notes;
};

/// How a source file is read.
struct SourceReadOptions {
  double start = 0.0;     ///< s: the window's start in the recording (after a dropped leading pose)
  double duration = 0.0;  ///< s: its length (<= 0: to the end)
  /// BVH: a pose the recording leaves in one frame at its start (a calibration T-pose,
  /// detectLeadingPose) is dropped, and time 0 is the frame after it, unless this is set.
  bool keep_leading_pose = false;
  /// What the file may hold (size, samples, channels): InputLimits.
  InputLimits limits{};
  /// s: the longest window accepted (the optimizer's memory and time grow with it: the
  /// puppet's 10 s windows peak near 0.5 GB); 0: no limit.
  double max_horizon = 600.0;
};

/// The tools' limit options (morph, morph_client), as they accept them.
inline constexpr const char* kLimitOptions[] = {"--max-file-mb", "--max-samples", "--max-channels", "--max-horizon"};
/// Sets the limits that `values` (a tool's options by name without the dashes, e.g.
/// "max-samples" -> "5000") gives. Throws MorphError naming the option for a value that
/// is not a number > 0 (a whole one for counts).
void applyLimitOptions(SourceReadOptions& options, const std::map<std::string, std::string>& values);

/// Reads a CSV (time,<joint>...) or BVH motion-capture file; BVH goes through the
/// `bvh_map:` of the configuration at `config_path`. The window [start, start + duration)
/// in seconds selects frames of a BVH file (a duration of 10 s at 120 Hz is 1200 frames)
/// and samples of a CSV file.
SourceRecording readSource(const std::string& path, const std::string& config_path,
                           const SourceReadOptions& options = SourceReadOptions());
/// The motion only (readSource(...).motion).
SourceMotion readSourceMotion(const std::string& path, const std::string& config_path,
                              const SourceReadOptions& options = SourceReadOptions());

/// The cost model of a configuration: "joints" (state tracking by `weights:`), "inputs"
/// (input tracking), then the `cost_terms:`.
std::shared_ptr<const CostModel> buildCostModel(const MorphConfig& config);

/// The problem of morphing `motion` (its whole time span) with `config`: desired
/// trajectory from the map (sample times unrounded: unroundedSampleTimes), cost,
/// regulator weights, the rest state as initial state.
MorphProblem buildMorphProblem(const MorphConfig& config, const SourceMotion& motion);

/// Advice appended to the message of a solve that stalled (`line_search_failed`), hit
/// the iteration limit or could not meet a constraint on a source the config does not smooth: noise that the desired
/// string accelerations amplify is a common cause. Empty otherwise.
std::string unsmoothedSourceHint(const MorphConfig& config, const SolverResult& result);

/// The result at fixed-rate samples (the problem grid).
struct SampledResult {
  std::vector<double> times;
  Matrix states, inputs, tensions;           ///< samples x (nx | nu | nstrings)
  Matrix accelerations;                      ///< samples x nq: q_ddot (kinematic part = inputs)
  Matrix desired_states, desired_inputs;     ///< samples x (nx | nu)
  Matrix desired_accelerations;              ///< samples x nq: q_d''
  Vector rms_position_error;                 ///< per configuration variable, over the samples
  Vector max_position_error;                 ///< per configuration variable, max |q - q_d|
  /// Where the marionette could not follow: per dynamic variable, the sample intervals
  /// [first, last] (s) where |q - q_d| exceeds off_track_threshold (rad or m).
  double off_track_threshold = 0.1;
  std::vector<std::vector<std::pair<double, double>>> off_track_intervals;
  double max_loop_residual = 0.0;            ///< max |phi| over samples (m)
  /// Sample intervals [first, last] (seconds) where a string would have to push.
  std::vector<std::vector<std::pair<double, double>>> pushing_intervals;  // per string
  /// Per string: its min_tension (N, the model's; kept by the optimizer unless the
  /// config says `strings: bilateral`), its least tension (N) and when (s), checked at the
  /// samples and at four points between each pair, and the intervals [first, last] (s)
  /// of those times where it is below min_tension (empty for a performable result).
  bool taut_strings = true;
  Vector string_min_tension, least_tension, least_tension_time;
  std::vector<std::vector<std::pair<double, double>>> below_min_tension_intervals;
  /// Per rig limit of the model (ModelDescription::rig_limits order): the least distance
  /// (m) inside it over the same times (negative: outside).
  Vector rig_limit_margin;
  /// Per string, the least leverage over the samples and when: the norm of its loop
  /// closure's gradient in the joint variables, |d phi / d q_dyn| (m per rad; m per m for
  /// prismatic joints), the work its tension does per unit of joint motion. Near zero
  /// the string cannot act on the joints (the loop closure is singular there: e.g. the
  /// arm straight, with the string along it), and its tension can run away.
  Vector min_string_leverage, min_string_leverage_time;

  /// Per cost term of the problem, in order: its name and its share of the cost from
  /// the samples (the running integral by the trapezoidal rule, and the terminal part).
  std::vector<std::string> cost_term_names;
  Vector cost_term_running, cost_term_terminal;
  /// Per tracked body of the cost's body_orientation terms (without any: every moving
  /// body with mass): the angle (rad) between its orientation and its orientation at the
  /// desired configuration, RMS and largest over the samples, and when.
  std::vector<std::string> orientation_bodies;
  Vector rms_orientation_error, max_orientation_error, max_orientation_error_time;
  /// Per tracked point of the cost's body_position terms (without any: the joint origin
  /// of each body above): |p(q) - p(q_d)| (m), RMS and largest, and when.
  std::vector<std::string> tracked_points;
  Vector rms_point_error, max_point_error, max_point_error_time;
};
SampledResult sampleResult(const MorphProblem& problem, const TrajectoryPair& trajectory,
                           double off_track_threshold = 0.1);

}  // namespace marionette_morph
