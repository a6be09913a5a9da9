// Writers of a morph's results. Every file is written to a temporary name beside the
// target and renamed into place when complete: no partial file is left behind.
#pragma once

#include <string>

#include "marionette_morph/io/morph_job.hpp"

namespace marionette_morph {

/// Throws MorphError if `path` cannot be created (checked before a long run).
void checkWritable(const std::string& path);

/// result.csv: `time`, each configuration variable, each `<name>_dot`, each input,
/// then `<string>_tension` (N); one row per sample.
void writeResultCsv(const std::string& path, const Model& model, const SampledResult& samples);

/// The same layout for the desired trajectory (tensions omitted).
void writeDesiredCsv(const std::string& path, const Model& model, const SampledResult& samples);

/// report.json: iterations, converged, status, message, final_cost, wall_time_s,
/// history (cost, descent, method, step per iteration), tracking RMS errors, loop
/// residual, tensions and pushing intervals.
void writeReportJson(const std::string& path, const Model& model, const std::string& source,
                     const SolverResult& result, const SampledResult& samples);

/// Line segments (links, hooks, strings; world x, y, z of both ends) of the result and
/// of the desired configuration at every sample: for the plots' frames.
void writeDrawingCsv(const std::string& path, const Model& model, const SampledResult& samples);

/// The plots of a morph in `dir`: result.csv, desired.csv and drawing.csv from the
/// samples, then scripts/plot_morph.py over them and the report.json the caller has
/// written there. Throws MorphError if plotting fails.
void writePlots(const std::string& dir, const Model& model, const SampledResult& samples);

/// An animation of the morph at `path` (.gif; .mp4 where ffmpeg is installed): the
/// marionette beside the source pose (the marionette at the desired configuration) over
/// time, its strings coloured by tension (red where one pushes); the arm from the side,
/// a marionette that moves in 3D from the front and the side; 20 frames a second of the
/// morph. Drawn by scripts/plot_morph.py from files in a temporary folder. Throws
/// MorphError if drawing fails.
void writeAnimation(const std::string& path, const Model& model, const SampledResult& samples);
/// Refuses, before any work, an animation path that is neither .gif nor .mp4, an .mp4
/// without ffmpeg, or a path that cannot be written.
void checkAnimationPath(const std::string& path);

/// JSON text of a number (null for NaN or Inf) and of a string (quoted, escaped).
/// One line on the strings for the tools: the mode, and the least tension against its
/// min_tension of the string nearest its limit, or every string below its min_tension
/// and when ("strings taut: least tension 0.1 N (string at 2.03 s; min_tension 0.1 N)").
std::string stringsSummary(const Model& model, const SampledResult& samples);

std::string jsonNumber(double value);
std::string jsonString(const std::string& text);

/// Writes `text` atomically.
void writeFileAtomically(const std::string& path, const std::string& text);

}  // namespace marionette_morph
