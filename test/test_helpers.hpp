// Shared set-up of the tests: the paper arm's waving morph.
#pragma once

#include <string>

#include "marionette_morph/io/csv.hpp"
#include "marionette_morph/io/morph_job.hpp"

namespace marionette_morph {
namespace testing {

inline std::string packagePath(const std::string& relative) {
  return std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/" + relative;
}

struct WavingMorph {
  MorphConfig config = loadMorphConfig("paper_arm");
  SourceMotion motion = readSourceCsv(packagePath("data/waving-arm.csv"));
  MorphProblem problem = buildMorphProblem(config, motion);
  TrajectoryPair initial = constantTrajectory(problem.start_time, problem.end_time, problem.initial_state,
                                              Vector::Zero(problem.model->numInput()));
};

}  // namespace testing
}  // namespace marionette_morph
