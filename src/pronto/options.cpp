#include "marionette_morph/pronto/options.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <functional>
#include <map>
#include "../yaml_file.hpp"

namespace marionette_morph {

namespace {
void applyIntegration(const YAML::Node& node, IntegratorSettings& s, const std::string& where);

template <class T>
std::function<void(const YAML::Node&, const std::string&)> setter(T& field) {
  return [&field](const YAML::Node& n, const std::string& where) {
    try {
      field = n.as<T>();
    } catch (const YAML::Exception&) {
      throw MorphError(where + ": not a valid value");
    }
  };
}

void applyMap(const YAML::Node& node, const std::map<std::string, std::function<void(const YAML::Node&, const std::string&)>>& fields,
              const std::string& where) {
  if (!node.IsMap()) throw MorphError(where + ": expected a mapping");
  for (const auto& kv : node) {
    if (!kv.first.IsScalar()) throw MorphError(where + ": a key that is not a name (a list or a mapping)");
    const std::string key = kv.first.as<std::string>();
    const auto it = fields.find(key);
    if (it == fields.end()) throw MorphError(where + ": unknown option '" + key + "'");
    it->second(kv.second, where + "." + key);
  }
}

void applyIntegration(const YAML::Node& node, IntegratorSettings& s, const std::string& where) {
  applyMap(node,
           {{"relative_tolerance", setter(s.relative_tolerance)},
            {"absolute_tolerance", setter(s.absolute_tolerance)},
            {"max_step", setter(s.max_step)},
            {"max_steps_per_second", setter(s.max_steps_per_second)},
            {"max_steps", setter(s.max_steps)},
            {"prorated_budget_floor", setter(s.prorated_budget_floor)},
            {"blow_up_bound", setter(s.blow_up_bound)},
            {"stiff", setter(s.stiff)},
            {"structured_newton", setter(s.structured_newton)},
            {"explicit_runge_kutta", setter(s.explicit_runge_kutta)},
            {"steps_end_on_grid", setter(s.steps_end_on_grid)},
            {"report_every_step", setter(s.report_every_step)},
            {"record_refinement", setter(s.record_refinement)},
            {"quadrature_with_rhs", setter(s.quadrature_with_rhs)}},
           where);
  if (!(s.record_refinement >= 0)) throw MorphError(where + ".record_refinement: must be >= 0 (0: off)");
}
}  // namespace

bool isInitialGuess(const std::string& name) { return name == "given" || name == "string_tracking"; }

void applyOptions(const YAML::Node& node, SolverOptions& o, const std::string& where) {
  applyMap(node,
           {{"max_iterations", setter(o.max_iterations)},
            {"max_wall_time", setter(o.max_wall_time)},
            {"initial_guess", setter(o.initial_guess)},
            {"string_tracking_bandwidth", setter(o.string_tracking_bandwidth)},
            {"tolerance", setter(o.tolerance)},
            {"steepest_iterations", setter(o.steepest_iterations)},
            {"steepest_metric", setter(o.steepest_metric)},
            {"newton_start_descent", setter(o.newton_start_descent)},
            {"newton_regularization_first", setter(o.newton_regularization_first)},
            {"newton_regularization_retries", setter(o.newton_regularization_retries)},
            {"newton_regularization_segment", setter(o.newton_regularization_segment)},
            {"newton_costate", setter(o.newton_costate)},
            {"newton_convexify", setter(o.newton_convexify)},
            {"steepest_conjugate", setter(o.steepest_conjugate)},
            {"steepest_extrapolation", setter(o.steepest_extrapolation)},
            {"newton_gain_reuse_ratio", setter(o.newton_gain_reuse_ratio)},
            {"newton_gain_reuse_within", setter(o.newton_gain_reuse_within)},
            {"armijo_alpha", setter(o.armijo_alpha)},
            {"armijo_beta", setter(o.armijo_beta)},
            {"max_line_search_trials", setter(o.max_line_search_trials)},
            {"regulator_state_scale", setter(o.regulator_state_scale)},
            {"regulator_input_scale", setter(o.regulator_input_scale)},
            {"regulator_lead_time", setter(o.regulator_lead_time)},
            {"regulator_gain_spacing", setter(o.regulator_gain_spacing)},
            {"regulator_reuse_decrease", setter(o.regulator_reuse_decrease)},
            {"steepest_gain_reuse", setter(o.steepest_gain_reuse)},
            {"steepest_restart_after_armijo", setter(o.steepest_restart_after_armijo)},
            {"kept_regulator_trials", setter(o.kept_regulator_trials)},
            {"output_regulator_state_scale", setter(o.output_regulator_state_scale)},
            {"output_regulator_input_scale", setter(o.output_regulator_input_scale)},
            {"riccati_bound", setter(o.riccati_bound)},
            {"newton_riccati_step_factor", setter(o.newton_riccati_step_factor)},
            {"newton_riccati_budget_floor", setter(o.newton_riccati_budget_floor)},
            {"newton_riccati_structured", setter(o.newton_riccati_structured)},
            {"newton_table_spacing", setter(o.newton_table_spacing)},
            {"linearization_spacing", setter(o.linearization_spacing)},
            {"far_linearization_spacing", setter(o.far_linearization_spacing)},
            {"far_riccati_tolerance_scale", setter(o.far_riccati_tolerance_scale)},
            {"trial_tolerance_factor", setter(o.trial_tolerance_factor)},
            {"loosest_trial_tolerance", setter(o.loosest_trial_tolerance)},
            {"threads", setter(o.threads)},
            {"barrier_weight_start", setter(o.barrier_weight_start)},
            {"barrier_weight_end", setter(o.barrier_weight_end)},
            {"barrier_relaxation_start", setter(o.barrier_relaxation_start)},
            {"barrier_scale_state_error", setter(o.barrier_scale_state_error)},
            {"barrier_reduction", setter(o.barrier_reduction)},
            {"barrier_phase_tolerance", setter(o.barrier_phase_tolerance)},
            {"barrier_extra_phases", setter(o.barrier_extra_phases)},
            {"barrier_final_margin", setter(o.barrier_final_margin)},
            {"state_integration", [&o](const YAML::Node& n, const std::string& w) { applyIntegration(n, o.state_integration, w); }},
            {"riccati_integration", [&o](const YAML::Node& n, const std::string& w) { applyIntegration(n, o.riccati_integration, w); }},
            {"regulator_integration", [&o](const YAML::Node& n, const std::string& w) { applyIntegration(n, o.regulator_integration, w); }},
            {"direction_integration", [&o](const YAML::Node& n, const std::string& w) { applyIntegration(n, o.direction_integration, w); }},
            {"output_integration", [&o](const YAML::Node& n, const std::string& w) { applyIntegration(n, o.output_integration, w); }}},
           where);
  if (o.steepest_metric != "cost" && o.steepest_metric != "identity")
    throw MorphError(where + ".steepest_metric: must be 'cost' or 'identity'");
  if (!isInitialGuess(o.initial_guess))
    throw MorphError(where + ".initial_guess: must be 'given' or 'string_tracking'");
  if (!(o.string_tracking_bandwidth > 0)) throw MorphError(where + ".string_tracking_bandwidth: must be > 0 (rad/s)");
  if (o.max_iterations < 0) throw MorphError(where + ".max_iterations: must be >= 0");
  if (!(o.max_wall_time >= 0) || !std::isfinite(o.max_wall_time))
    throw MorphError(where + ".max_wall_time: must be a finite time >= 0 (s; 0: no limit)");
  if (!(o.tolerance > 0)) throw MorphError(where + ".tolerance: must be > 0");
  if (!(o.armijo_beta > 0 && o.armijo_beta < 1)) throw MorphError(where + ".armijo_beta: must be in (0, 1)");
  if (!(o.armijo_alpha > 0 && o.armijo_alpha < 0.5)) throw MorphError(where + ".armijo_alpha: must be in (0, 0.5)");
  if (!(o.linearization_spacing > 0)) throw MorphError(where + ".linearization_spacing: must be > 0");
  if (!(o.far_linearization_spacing > 0)) throw MorphError(where + ".far_linearization_spacing: must be > 0");
  if (!(o.far_riccati_tolerance_scale >= 1))
    throw MorphError(where + ".far_riccati_tolerance_scale: must be >= 1");
  if (!(o.newton_table_spacing > 0)) throw MorphError(where + ".newton_table_spacing: must be > 0");
  if (!(o.newton_riccati_budget_floor > 0 && o.newton_riccati_budget_floor <= 1))
    throw MorphError(where + ".newton_riccati_budget_floor: must be in (0, 1]");
  if (o.threads < 1) throw MorphError(where + ".threads: must be >= 1");
  if (!(o.trial_tolerance_factor >= 0)) throw MorphError(where + ".trial_tolerance_factor: must be >= 0");
  if (!(o.loosest_trial_tolerance > 0)) throw MorphError(where + ".loosest_trial_tolerance: must be > 0");
  if (!(o.newton_start_descent > 0)) throw MorphError(where + ".newton_start_descent: must be > 0");
  if (!(o.regulator_reuse_decrease >= 0)) throw MorphError(where + ".regulator_reuse_decrease: must be >= 0");
  if (!(o.regulator_gain_spacing >= 0)) throw MorphError(where + ".regulator_gain_spacing: must be >= 0");
  if (o.steepest_gain_reuse < 0) throw MorphError(where + ".steepest_gain_reuse: must be >= 0");
  if (!(o.newton_gain_reuse_ratio >= 0)) throw MorphError(where + ".newton_gain_reuse_ratio: must be >= 0");
  if (!(o.newton_gain_reuse_within >= 0)) throw MorphError(where + ".newton_gain_reuse_within: must be >= 0");
  if (o.kept_regulator_trials < 1) throw MorphError(where + ".kept_regulator_trials: must be >= 1");
  if (o.newton_regularization_retries < 0) throw MorphError(where + ".newton_regularization_retries: must be >= 0");
  if (!(o.newton_regularization_first > 0)) throw MorphError(where + ".newton_regularization_first: must be > 0");
  if (!(o.newton_regularization_segment > 0)) throw MorphError(where + ".newton_regularization_segment: must be > 0");
  if (!(o.barrier_weight_start > 0) || !(o.barrier_weight_end > 0) || !(o.barrier_weight_end <= o.barrier_weight_start) ||
      !std::isfinite(o.barrier_weight_start))
    throw MorphError(where + ": barrier weights must be finite with 0 < barrier_weight_end <= barrier_weight_start");
  if (!(o.barrier_scale_state_error > 0) || !std::isfinite(o.barrier_scale_state_error))
    throw MorphError(where + ".barrier_scale_state_error: must be > 0");
  if (!(o.barrier_relaxation_start > 0) || !std::isfinite(o.barrier_relaxation_start))
    throw MorphError(where + ".barrier_relaxation_start: must be > 0");
  if (!(o.barrier_reduction > 0 && o.barrier_reduction < 1))
    throw MorphError(where + ".barrier_reduction: must be in (0, 1)");
  if (!(o.barrier_phase_tolerance > 0)) throw MorphError(where + ".barrier_phase_tolerance: must be > 0");
  if (!(o.barrier_final_margin >= 0) || !std::isfinite(o.barrier_final_margin))
    throw MorphError(where + ".barrier_final_margin: must be a finite margin >= 0");
  if (o.barrier_extra_phases < 0) throw MorphError(where + ".barrier_extra_phases: must be >= 0");
  if (!(o.regulator_state_scale > 0 && o.regulator_input_scale > 0))
    throw MorphError(where + ": regulator scales must be > 0");
}

SolverOptions loadSolverOptions(const std::string& path, SolverOptions options) {
  const YAML::Node root = loadYamlFile(path, "the options file");
  if (root.IsNull()) return options;
  const YAML::Node node = root["optimizer"] ? root["optimizer"] : root;
  applyOptions(node, options, path);
  return options;
}

}  // namespace marionette_morph
