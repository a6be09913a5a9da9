#include "marionette_morph/io/result_writer.hpp"

#include "marionette_morph/io/model_file.hpp"

#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <vector>
#include <sstream>

namespace marionette_morph {

namespace {
std::string temporaryName(const std::string& path) { return path + ".tmp" + std::to_string(::getpid()); }


/// [[a, b], ...] of sample intervals (s).
std::string jsonIntervals(const std::vector<std::pair<double, double>>& intervals) {
  std::string out = "[";
  for (size_t i = 0; i < intervals.size(); ++i)
    out += (i ? ", [" : "[") + jsonNumber(intervals[i].first) + ", " + jsonNumber(intervals[i].second) + "]";
  return out + "]";
}

void writeTable(std::ostringstream& out, const std::vector<std::string>& header, const std::vector<double>& times,
                const std::vector<const Matrix*>& blocks) {
  for (size_t i = 0; i < header.size(); ++i) out << (i ? "," : "") << header[i];
  out << "\n" << std::setprecision(12);
  for (size_t k = 0; k < times.size(); ++k) {
    out << times[k];
    for (const Matrix* m : blocks)
      for (int j = 0; j < m->cols(); ++j) out << "," << (*m)(k, j);
    out << "\n";
  }
}

std::vector<std::string> stateInputHeader(const Model& model) {
  std::vector<std::string> h{"time"};
  for (const std::string& n : model.configurationNames()) h.push_back(n);
  for (const std::string& n : model.configurationNames()) h.push_back(n + "_dot");
  for (const std::string& n : model.inputNames()) h.push_back(n);
  return h;
}
}  // namespace

void checkWritable(const std::string& path) {
  const std::string tmp = temporaryName(path);
  std::FILE* f = std::fopen(tmp.c_str(), "w");
  if (!f) throw MorphError(path + ": cannot write the output file (" + std::strerror(errno) + ")");
  std::fclose(f);
  std::remove(tmp.c_str());
}

void writeFileAtomically(const std::string& path, const std::string& text) {
  const std::string tmp = temporaryName(path);
  {
    std::ofstream out(tmp);
    if (!out) throw MorphError(path + ": cannot write the output file (" + std::strerror(errno) + ")");
    out << text;
    out.close();
    if (!out) {
      std::remove(tmp.c_str());
      throw MorphError(path + ": writing failed");
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    throw MorphError(path + ": cannot move the output into place (" + std::strerror(errno) + ")");
  }
}

std::string jsonNumber(double v) {
  if (!std::isfinite(v)) return "null";
  std::ostringstream s;
  s << std::setprecision(12) << v;
  return s.str();
}

std::string jsonString(const std::string& text) {
  std::string out = "\"";
  for (char c : text) {
    if (c == '"' || c == '\\') out += '\\';
    if (c == '\n') { out += "\\n"; continue; }
    out += c;
  }
  return out + "\"";
}

namespace {
bool endsWith(const std::string& text, const std::string& tail) {
  return text.size() >= tail.size() && text.compare(text.size() - tail.size(), tail.size(), tail) == 0;
}
std::string shellQuoted(const std::string& text) {
  std::string out = "'";
  for (char c : text) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}
/// scripts/plot_morph.py with `arguments` (each quoted for the shell); its exit status.
int runPlotScript(const std::vector<std::string>& arguments) {
  std::string command = "/usr/bin/python3 " + shellQuoted(packageDirectory() + "/scripts/plot_morph.py");
  for (const std::string& argument : arguments) command += " " + shellQuoted(argument);
  return std::system(command.c_str());
}
}  // namespace

void writePlots(const std::string& dir, const Model& model, const SampledResult& samples) {
  writeResultCsv(dir + "/result.csv", model, samples);
  writeDesiredCsv(dir + "/desired.csv", model, samples);
  writeDrawingCsv(dir + "/drawing.csv", model, samples);
  if (runPlotScript({dir}) != 0) throw MorphError(dir + ": plotting failed (is python3-matplotlib installed?)");
}

void checkAnimationPath(const std::string& path) {
  if (!endsWith(path, ".gif") && !endsWith(path, ".mp4"))
    throw MorphError(path + ": an animation is FILE.gif or FILE.mp4");
  if (endsWith(path, ".mp4") && std::system("command -v ffmpeg > /dev/null 2>&1") != 0)
    throw MorphError(path + ": writing .mp4 needs ffmpeg (apt-get install ffmpeg); .gif needs nothing more");
  checkWritable(path);
}

void writeAnimation(const std::string& path, const Model& model, const SampledResult& samples) {
  char pattern[] = "/tmp/marionette_morph_animation_XXXXXX";
  const char* dir = ::mkdtemp(pattern);
  if (!dir) throw MorphError(path + ": no temporary folder for the animation's frames");
  const std::string folder = dir;
  writeResultCsv(folder + "/result.csv", model, samples);
  writeDrawingCsv(folder + "/drawing.csv", model, samples);
  writeFileAtomically(folder + "/report.json", "{\"model\": " + jsonString(model.name()) + "}\n");
  // Drawn beside the file under a temporary name of the same extension, then renamed:
  // no half-written animation is left at `path`.
  const std::string partial = temporaryName(path) + path.substr(path.size() - 4);
  int status = runPlotScript({"--animate", partial, folder});
  if (status == 0 && std::rename(partial.c_str(), path.c_str()) != 0) status = -1;
  std::remove(partial.c_str());
  if (std::system(("rm -rf " + shellQuoted(folder)).c_str()) != 0)
    std::fprintf(stderr, "marionette_morph: note: could not remove %s\n", folder.c_str());
  if (status != 0) throw MorphError(path + ": drawing the animation failed (is python3-matplotlib installed?)");
}

void writeResultCsv(const std::string& path, const Model& model, const SampledResult& s) {
  std::vector<std::string> header = stateInputHeader(model);
  for (const std::string& n : model.stringNames()) header.push_back(n + "_tension");
  std::ostringstream out;
  writeTable(out, header, s.times, {&s.states, &s.inputs, &s.tensions});
  writeFileAtomically(path, out.str());
}

void writeDesiredCsv(const std::string& path, const Model& model, const SampledResult& s) {
  std::ostringstream out;
  writeTable(out, stateInputHeader(model), s.times, {&s.desired_states, &s.desired_inputs});
  writeFileAtomically(path, out.str());
}

std::string stringsSummary(const Model& model, const SampledResult& s) {
  if (model.numStrings() == 0 || s.least_tension.size() == 0) return "";
  std::string text = std::string("strings ") + (s.taut_strings ? "taut" : "bilateral") + ": ";
  char part[200];
  bool below = false;
  for (int k = 0; k < model.numStrings(); ++k) {
    if (s.below_min_tension_intervals[k].empty()) continue;
    const auto& intervals = s.below_min_tension_intervals[k];
    std::snprintf(part, sizeof part, "%s'%s' below its min_tension %g N over %zu interval%s from %.3f s to %.3f s (least %.4g N at %.3f s)",
                  below ? "; " : "", model.stringNames()[k].c_str(), s.string_min_tension[k], intervals.size(),
                  intervals.size() == 1 ? "" : "s", intervals.front().first, intervals.back().second, s.least_tension[k],
                  s.least_tension_time[k]);
    text += part;
    below = true;
  }
  if (below) return text;
  int nearest = 0;
  for (int k = 1; k < model.numStrings(); ++k)
    if (s.least_tension[k] - s.string_min_tension[k] < s.least_tension[nearest] - s.string_min_tension[nearest])
      nearest = k;
  std::snprintf(part, sizeof part, "every tension at or above its min_tension; nearest: '%s' %.4g N at %.3f s (min_tension %g N)",
                model.stringNames()[nearest].c_str(), s.least_tension[nearest], s.least_tension_time[nearest],
                s.string_min_tension[nearest]);
  return text + part;
}

void writeReportJson(const std::string& path, const Model& model, const std::string& source, const SolverResult& r,
                     const SampledResult& s) {
  std::ostringstream j;
  j << "{\n";
  j << "  \"model\": " << jsonString(model.name()) << ",\n";
  j << "  \"source\": " << jsonString(source) << ",\n";
  j << "  \"iterations\": " << r.iterations << ",\n";
  j << "  \"converged\": " << (r.converged() ? "true" : "false") << ",\n";
  j << "  \"status\": " << jsonString(toString(r.status)) << ",\n";
  j << "  \"message\": " << jsonString(r.message) << ",\n";
  j << "  \"final_cost\": " << jsonNumber(r.cost) << ",\n";
  j << "  \"strings_mode\": " << jsonString(s.taut_strings ? "taut" : "bilateral") << ",\n";
  j << "  \"objective\": " << jsonNumber(r.objective()) << ",\n";
  j << "  \"constraint_cost\": " << jsonNumber(r.constraint_cost) << ",\n";
  j << "  \"barrier\": {\"phases\": " << r.barrier_phases << ", \"weight\": " << jsonNumber(r.barrier_weight)
    << ", \"relaxation\": " << jsonNumber(r.barrier_relaxation) << "},\n";
  j << "  \"initial_guess\": " << jsonString(r.initial_guess) << ",\n";
  j << "  \"wall_time_s\": " << jsonNumber(r.wall_time_s) << ",\n";
  j << "  \"horizon_s\": " << jsonNumber(s.times.back() - s.times.front()) << ",\n";
  j << "  \"samples\": " << s.times.size() << ",\n";
  j << "  \"max_loop_residual_m\": " << jsonNumber(s.max_loop_residual) << ",\n";
  j << "  \"rms_tracking_error\": {";
  for (int i = 0; i < model.numConfiguration(); ++i)
    j << (i ? ", " : "") << jsonString(model.configurationNames()[i]) << ": " << jsonNumber(s.rms_position_error[i]);
  j << "},\n  \"max_tracking_error\": {";
  for (int i = 0; i < model.numConfiguration(); ++i)
    j << (i ? ", " : "") << jsonString(model.configurationNames()[i]) << ": " << jsonNumber(s.max_position_error[i]);
  j << "},\n  \"off_track_threshold\": " << jsonNumber(s.off_track_threshold) << ",\n  \"off_track_intervals_s\": {";
  bool first = true;
  for (size_t i = 0; i < s.off_track_intervals.size(); ++i) {
    if (s.off_track_intervals[i].empty()) continue;
    j << (first ? "" : ", ") << jsonString(model.configurationNames()[i]) << ": " << jsonIntervals(s.off_track_intervals[i]);
    first = false;
  }
  j << "},\n  \"cost_terms\": {";
  for (size_t k = 0; k < s.cost_term_names.size(); ++k)
    j << (k ? ", " : "") << "\n    " << jsonString(s.cost_term_names[k]) << ": {\"running\": "
      << jsonNumber(s.cost_term_running[k]) << ", \"terminal\": " << jsonNumber(s.cost_term_terminal[k]) << "}";
  j << "\n  },\n  \"orientation_error_deg\": {";
  constexpr double kDegree = 180.0 / M_PI;
  for (size_t k = 0; k < s.orientation_bodies.size(); ++k)
    j << (k ? ", " : "") << "\n    " << jsonString(s.orientation_bodies[k])
      << ": {\"rms\": " << jsonNumber(kDegree * s.rms_orientation_error[k])
      << ", \"max\": " << jsonNumber(kDegree * s.max_orientation_error[k])
      << ", \"max_time_s\": " << jsonNumber(s.max_orientation_error_time[k]) << "}";
  j << "\n  },\n  \"position_error_m\": {";
  for (size_t k = 0; k < s.tracked_points.size(); ++k)
    j << (k ? ", " : "") << "\n    " << jsonString(s.tracked_points[k]) << ": {\"rms\": " << jsonNumber(s.rms_point_error[k])
      << ", \"max\": " << jsonNumber(s.max_point_error[k]) << ", \"max_time_s\": " << jsonNumber(s.max_point_error_time[k])
      << "}";
  j << "\n  },\n  \"strings\": [";
  for (int k = 0; k < model.numStrings(); ++k) {
    j << (k ? "," : "") << "\n    {\"name\": " << jsonString(model.stringNames()[k])
      << ", \"min_tension_n\": " << jsonNumber(s.string_min_tension[k])
      << ", \"least_tension_n\": " << jsonNumber(s.least_tension[k])
      << ", \"least_tension_time_s\": " << jsonNumber(s.least_tension_time[k])
      << ", \"below_min_tension_s\": " << jsonIntervals(s.below_min_tension_intervals[k])
      << ", \"max_tension_n\": " << jsonNumber(s.tensions.col(k).maxCoeff())
      << ", \"pushing_intervals_s\": " << jsonIntervals(s.pushing_intervals[k])
      << ", \"min_leverage\": " << jsonNumber(s.min_string_leverage[k])
      << ", \"min_leverage_time_s\": " << jsonNumber(s.min_string_leverage_time[k]) << "}";
  }
  j << "\n  ],\n  \"rig_limits\": [";
  const std::vector<RigLimit>& limits = model.description().rig_limits;
  for (size_t k = 0; k < limits.size(); ++k)
    j << (k ? "," : "") << "\n    {\"variable\": " << jsonString(limits[k].variable)
      << ", \"lower_m\": " << jsonNumber(limits[k].lower) << ", \"upper_m\": " << jsonNumber(limits[k].upper)
      << ", \"least_margin_m\": " << jsonNumber(s.rig_limit_margin[static_cast<int>(k)]) << "}";
  j << "\n  ],\n  \"history\": [";
  for (size_t i = 0; i < r.history.size(); ++i) {
    const IterationReport& h = r.history[i];
    j << (i ? "," : "") << "\n    {\"iteration\": " << h.iteration << ", \"cost\": " << jsonNumber(h.cost)
      << ", \"descent\": " << jsonNumber(h.descent) << ", \"method\": " << jsonString(toString(h.method))
      << ", \"step\": " << jsonNumber(h.step) << ", \"line_search_trials\": " << h.line_search_trials
      << ", \"trial_tolerance\": " << jsonNumber(h.trial_tolerance)
      << ", \"elapsed_s\": " << jsonNumber(h.elapsed_s) << ", \"barrier_phase\": " << h.barrier_phase
      << ", \"barrier_weight\": " << jsonNumber(h.barrier_weight);
    if (!h.note.empty()) j << ", \"note\": " << jsonString(h.note);
    j << "}";
  }
  j << "\n  ]\n}\n";
  writeFileAtomically(path, j.str());
}

void writeDrawingCsv(const std::string& path, const Model& model, const SampledResult& s) {
  // Segments: each body from its parent's joint origin to its own, each hook from its
  // body's origin, each string from hook to anchor. A prismatic joint's segment is left
  // out: it is a slide (a floating base's virtual links from the world origin), not a
  // bone.
  const int nq = model.numConfiguration(), nb = model.numBodies();
  std::vector<std::pair<int, int>> segments;  // point indices, -1 = world origin
  std::vector<std::string> names;
  for (int b = 0; b < nb; ++b) {
    if (model.description().bodies[b].joint_type == JointType::kPrismatic) continue;
    segments.emplace_back(model.description().bodies[b].parent, b);
    names.push_back("link_" + model.description().bodies[b].name);
  }
  for (int st = 0; st < model.numStrings(); ++st) {
    segments.emplace_back(model.stringBody(st), nb + 2 * st);
    names.push_back("link_" + model.stringNames()[st] + "_hook");
    segments.emplace_back(nb + 2 * st, nb + 2 * st + 1);
    names.push_back("string_" + model.stringNames()[st]);
  }
  std::ostringstream out;
  out << "time,which";
  for (const std::string& n : names)
    for (const char* c : {"x0", "y0", "z0", "x1", "y1", "z1"}) out << "," << n << "_" << c;
  out << "\n" << std::setprecision(9);
  for (size_t k = 0; k < s.times.size(); ++k) {
    for (int which = 0; which < 2; ++which) {
      const Matrix& m = which == 0 ? s.states : s.desired_states;
      const std::vector<Vector3> pts = drawingPoints(model, m.row(k).head(nq).transpose());
      out << s.times[k] << "," << (which == 0 ? "result" : "desired");
      for (const auto& [a, b] : segments) {
        const Vector3 pa = a < 0 ? Vector3::Zero() : pts[a];
        out << "," << pa.x() << "," << pa.y() << "," << pa.z() << "," << pts[b].x() << "," << pts[b].y() << ","
            << pts[b].z();
      }
      out << "\n";
    }
  }
  writeFileAtomically(path, out.str());
}

}  // namespace marionette_morph
