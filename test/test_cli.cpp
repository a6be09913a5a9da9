// scripts/morph end to end: a good run's files, and every bad input's one-line error
// naming the file, the line and the field, with a non-zero exit and no output left.
#include <gtest/gtest.h>


#include <cmath>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "command.hpp"
#include "test_helpers.hpp"

namespace marionette_morph {
namespace {

using testing::readFile;
using CliRun = testing::CommandRun;

CliRun morph(const std::string& args) { return testing::runCommand(std::string(MORPH_EXECUTABLE) + " " + args); }

bool exists(const std::string& path) { return testing::fileExists(path); }

class TempDir {
 public:
  TempDir() {
    char name[] = "/tmp/morph_cli_XXXXXX";
    path_ = mkdtemp(name);
  }
  ~TempDir() { std::system(("rm -rf '" + path_ + "'").c_str()); }
  std::string file(const std::string& name, const std::string& text = "") const {
    const std::string p = path_ + "/" + name;
    if (!text.empty()) std::ofstream(p) << text;
    return p;
  }

 private:
  std::string path_;
};

TEST(Cli, WavingMorphWritesResultReportAndPlots) {
  TempDir dir;
  const std::string out = dir.file("result.csv"), report = dir.file("report.json"), plots = dir.file("plots");
  const CliRun run = morph("--model paper_arm --source " + testing::packagePath("data/waving-arm.csv") + " --out " + out +
                        " --report " + report + " --plot " + plots);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("iter  0"), std::string::npos);  // progress lines on stderr
  std::ifstream csv(out);
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header,
            "time,shoulder,elbow,string_x,string_length,shoulder_dot,elbow_dot,string_x_dot,string_length_dot,"
            "string_x_ddot,string_length_ddot,string_tension");
  int rows = 0;
  for (std::string line; std::getline(csv, line);) ++rows;
  EXPECT_EQ(rows, 1001);  // 100 Hz over 10 s
  const std::string json = readFile(report);
  for (const char* key : {"\"iterations\"", "\"converged\": true", "\"final_cost\"", "\"wall_time_s\"", "\"history\"",
                          "\"method\": \"newton\"", "\"method\": \"steepest\"", "\"descent\"", "\"step\"",
                          "\"min_leverage\"", "\"min_leverage_time_s\""})
    EXPECT_NE(json.find(key), std::string::npos) << key;
  for (const char* png : {"joints_inputs.png", "cost.png", "frames.png"}) {
    struct stat st;
    ASSERT_EQ(::stat((plots + "/" + png).c_str(), &st), 0) << png;
    EXPECT_GT(st.st_size, 5000) << png;
  }
}

TEST(Cli, AnAnimationHasAFramePerTwentiethOfASecondAndTheyDiffer) {
  TempDir dir;
  const std::string gif = dir.file("waving.gif");
  const CliRun run = morph("--model paper_arm --source " + testing::packagePath("data/waving-arm.csv") +
                           " --duration 2 --quiet --animate " + gif);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  // Pillow (matplotlib's GIF writer) reads it back: the frame count, and how far the
  // first frame's pixels are from the frame 1 s later (the arm has moved; the clock too).
  const std::string script = dir.file("frames.py",
                                      "import sys\nfrom PIL import Image, ImageChops\n"
                                      "im = Image.open(sys.argv[1])\nframes = []\n"
                                      "for k in range(im.n_frames):\n    im.seek(k)\n    frames.append(im.convert('RGB'))\n"
                                      "diff = ImageChops.difference(frames[0], frames[20]).getbbox()\n"
                                      "print(im.n_frames, frames[0].size[0], 0 if diff is None else "
                                      "(diff[2] - diff[0]) * (diff[3] - diff[1]))\n");
  const CliRun counted = testing::runCommand("/usr/bin/python3 " + script + " " + gif);
  ASSERT_EQ(counted.exit_code, 0) << counted.output;
  int frames = 0, width = 0, changed_area = 0;
  const int read = std::sscanf(counted.output.c_str(), "%d %d %d", &frames, &width, &changed_area);
  ASSERT_EQ(read, 3);
  EXPECT_EQ(frames, 41);  // 0 to 2 s at 20 frames a second
  EXPECT_GT(width, 200);
  EXPECT_GT(changed_area, 2000) << "the frames 1 s apart barely differ";
}

TEST(Cli, AnAnimationIsAGifOrAnMp4) {
  TempDir dir;
  const CliRun run = morph("--model paper_arm --source " + testing::packagePath("data/waving-arm.csv") +
                           " --quiet --animate " + dir.file("waving.avi"));
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("waving.avi: an animation is FILE.gif or FILE.mp4"), std::string::npos) << run.output;
}

TEST(Cli, AnMp4IsWrittenWhereFfmpegIsAndRefusedUpFrontWhereNot) {
  TempDir dir;
  const std::string mp4 = dir.file("waving.mp4");
  const CliRun run = morph("--model paper_arm --source " + testing::packagePath("data/waving-arm.csv") +
                           " --duration 2 --quiet --animate " + mp4);
  if (std::system("command -v ffmpeg > /dev/null 2>&1") != 0) {
    EXPECT_EQ(run.exit_code, 2) << run.output;
    EXPECT_NE(run.output.find("waving.mp4: writing .mp4 needs ffmpeg"), std::string::npos) << run.output;
    EXPECT_FALSE(exists(mp4));
    return;
  }
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const CliRun probed = testing::runCommand(
      "ffprobe -v error -count_frames -select_streams v:0 -show_entries stream=nb_read_frames -of csv=p=0 " + mp4);
  ASSERT_EQ(probed.exit_code, 0) << probed.output;
  int frames = 0;
  const int read = std::sscanf(probed.output.c_str(), "%d", &frames);
  ASSERT_EQ(read, 1);
  EXPECT_EQ(frames, 41);  // as the GIF: 0 to 2 s at 20 frames a second
}

TEST(Cli, EveryToolHasHelpWithAnExample) {
  // No master is needed for --help, not even by the ROS nodes.
  std::stringstream tools(TOOL_EXECUTABLES);
  int count = 0;
  for (std::string tool; std::getline(tools, tool, ','); ++count) {
    const CliRun help = testing::runCommand(tool + " --help");
    const std::string& text = help.output;
    EXPECT_EQ(help.exit_code, 0) << tool << ": " << text;
    EXPECT_EQ(text.rfind("usage: ", 0), 0u) << tool << ": " << text;
    EXPECT_NE(text.find("example"), std::string::npos) << tool << ": " << text;
  }
  EXPECT_EQ(count, 5);
}

TEST(Cli, QuietSilencesProgress) {
  TempDir dir;
  const std::string src = dir.file("short.csv", "time,shoulder,elbow\n0,0,0.5\n0.5,0.01,0.5\n1.0,0,0.5\n");
  const CliRun run = morph("--model paper_arm --source " + src + " --quiet");
  EXPECT_EQ(run.exit_code, 0) << run.output;
  EXPECT_EQ(run.output, "");
}

struct BadInput {
  std::string name, csv, expected;  // expected: substrings of the one-line error, '|' separated
};

class CliBadInput : public ::testing::TestWithParam<BadInput> {};

TEST_P(CliBadInput, GivesOneLineErrorNonZeroExitAndNoOutputFile) {
  const BadInput& bad = GetParam();
  TempDir dir;
  const std::string src = bad.csv == "<missing>" ? dir.file("absent.csv") : dir.file("source.csv", bad.csv);
  const std::string out = dir.file("result.csv"), report = dir.file("report.json");
  const CliRun run = morph("--model paper_arm --source " + src + " --out " + out + " --report " + report + " --quiet");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_EQ(std::count(run.output.begin(), run.output.end(), '\n'), 1) << run.output;
  std::stringstream expected(bad.expected);
  for (std::string part; std::getline(expected, part, '|');)
    EXPECT_NE(run.output.find(part), std::string::npos) << "missing '" << part << "' in: " << run.output;
  EXPECT_FALSE(exists(out));
  EXPECT_FALSE(exists(report));
}

INSTANTIATE_TEST_SUITE_P(
    Cases, CliBadInput,
    ::testing::Values(
        BadInput{"MissingFile", "<missing>", "absent.csv|cannot open"},
        BadInput{"MissingColumn", "time,shoulder\n0,0\n1,0.1\n", "source.csv|missing joint 'elbow'"},
        BadInput{"NonIncreasingTime", "time,shoulder,elbow\n0,0,0.5\n0.2,0,0.5\n0.1,0,0.5\n",
                 "source.csv:4|field 'time'|strictly increase"},
        BadInput{"RepeatedTime", "time,shoulder,elbow\n0,0,0.5\n0.1,0,0.5\n0.1,0,0.5\n",
                 "source.csv:4|field 'time'"},
        BadInput{"NaN", "time,shoulder,elbow\n0,0,0.5\n0.1,nan,0.5\n0.2,0,0.5\n",
                 "source.csv:3|field 'shoulder'|not finite"},
        BadInput{"NotANumber", "time,shoulder,elbow\n0,0,0.5\n0.1,abc,0.5\n", "source.csv:3|field 'shoulder'|not a number"},
        BadInput{"OneSample", "time,shoulder,elbow\n0,0,0.5\n", "source.csv|at least two samples"},
        BadInput{"MissingField", "time,shoulder,elbow\n0,0,0.5\n0.1,0\n", "source.csv:3|expected 3 fields"},
        BadInput{"NoTimeColumn", "t,shoulder,elbow\n0,0,0.5\n0.1,0,0.5\n", "source.csv:1|no column named 'time'"},
        BadInput{"UnnamedIndexColumn", ",time,shoulder,elbow\n0,0,0,0.5\n1,0.1,0,0.5\n",
                 "source.csv:1|column 1 has no name|index=False"}),
    [](const ::testing::TestParamInfo<BadInput>& info) { return info.param.name; });

TEST(Cli, AStallOnAnUnsmoothedSourceSuggestsSmoothing) {
  // A 0.8 rad jump of the shoulder, unsmoothed: the morph stalls (exit 3, files written)
  // and the report's message points at source_smoothing_hz.
  TempDir dir;
  std::string csv = "time,shoulder,elbow\n";
  for (int k = 0; k <= 300; ++k) csv += std::to_string(0.01 * k) + "," + (k < 100 ? "0" : "0.8") + ",0.5\n";
  const std::string src = dir.file("jump.csv", csv), report = dir.file("report.json");
  const CliRun run = morph("--model paper_arm --source " + src + " --report " + report + " --quiet");
  ASSERT_EQ(run.exit_code, 3) << run.output;
  const std::string json = readFile(report);
  EXPECT_NE(json.find("source_smoothing_hz"), std::string::npos) << json.substr(0, 600);
}

TEST(MorphJob, TheSmoothingHintIsGivenOnlyForStallsOnUnsmoothedSources) {
  MorphConfig config = loadMorphConfig("paper_arm");
  SolverResult result;
  for (SolverStatus status : {SolverStatus::kLineSearchFailed, SolverStatus::kIterationLimit}) {
    result.status = status;
    EXPECT_NE(unsmoothedSourceHint(config, result).find("source_smoothing_hz"), std::string::npos);
  }
  for (SolverStatus status : {SolverStatus::kConverged, SolverStatus::kCancelled, SolverStatus::kFailed}) {
    result.status = status;
    EXPECT_EQ(unsmoothedSourceHint(config, result), "");
  }
  config.source_smoothing_hz = 5.0;
  result.status = SolverStatus::kLineSearchFailed;
  EXPECT_EQ(unsmoothedSourceHint(config, result), "");
}

TEST(Cli, SourcesBeyondTheLimitsAreRefusedNamingTheOptionThatRaisesThem) {
  TempDir dir;
  const std::string waving = std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/data/waving-arm.csv";
  struct Case {
    std::string options, expected;
  };
  for (const Case& c : {Case{"--max-horizon 5", "beyond the limit of 5 s (--max-horizon"},
                        Case{"--max-samples 100", "more than 100 samples, the limit (--max-samples"},
                        Case{"--max-channels 2", "3 columns, beyond the limit of 2 (--max-channels"},
                        Case{"--max-file-mb 0.01", "above the limit of 0.0 MB (--max-file-mb"},
                        Case{"--max-samples 1.5", "--max-samples: '1.5' is not a whole number"},
                        Case{"--max-horizon -1", "--max-horizon: '-1' is not a number > 0"}}) {
    const CliRun run = morph("--model paper_arm --source " + waving + " " + c.options + " --quiet");
    EXPECT_EQ(run.exit_code, 2) << c.options << ": " << run.output;
    EXPECT_NE(run.output.find(c.expected), std::string::npos) << c.options << ": " << run.output;
  }
  // Raised, the same file is read (the 10 s motion within 20 s; one iteration).
  const std::string options = dir.file("options.yaml", "max_iterations: 1\n");
  const CliRun run = morph("--model paper_arm --source " + waving + " --max-horizon 20 --options " + options + " --quiet");
  EXPECT_EQ(run.exit_code, 3) << run.output;  // the iteration limit: read and morphed
}

TEST(Cli, ModelNamesThatArePathsAreRefused) {
  const CliRun run = morph("--model ../config/paper_arm --source x.csv --quiet");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("'../config/paper_arm' is not a model name"), std::string::npos) << run.output;
}

TEST(Cli, UnknownModelIsNamed) {
  const CliRun run = morph("--model paper_leg --source " + testing::packagePath("data/waving-arm.csv"));
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_NE(run.output.find("unknown model 'paper_leg'"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("paper_arm"), std::string::npos) << run.output;
}

TEST(Cli, UnwritableOutputFailsBeforeWorking) {
  const CliRun run = morph("--model paper_arm --source " + testing::packagePath("data/waving-arm.csv") +
                        " --out /nonexistent/dir/result.csv");
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_NE(run.output.find("/nonexistent/dir/result.csv"), std::string::npos) << run.output;
  EXPECT_EQ(run.output.find("iter"), std::string::npos) << "it optimized before checking the output";
}

TEST(Cli, BadOptionsFileNamesTheKey) {
  TempDir dir;
  const std::string options = dir.file("options.yaml", "optimizer:\n  max_iteration: 3\n");
  const CliRun run = morph("--model paper_arm --source " + testing::packagePath("data/waving-arm.csv") + " --options " + options);
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_NE(run.output.find("max_iteration"), std::string::npos) << run.output;
}

TEST(Cli, AStringTrackingStartThatFailsIsNamedOnStderrAndInTheReport) {
  // The step budget that the quiet rest trajectory fits in and the string tracking does
  // not (test_pronto: AStringTrackingThatFailsFallsBackToTheGivenCurveAndSaysWhy).
  TempDir dir;
  const std::string options = dir.file(
      "options.yaml", "initial_guess: string_tracking\nmax_iterations: 0\nstate_integration: {max_steps: 700}\n");
  const CliRun run = morph("--model paper_arm --source " + testing::packagePath("data/waving-arm.csv") + " --options " +
                           options + " --report " + dir.file("report.json"));
  EXPECT_EQ(run.exit_code, 3) << run.output;  // the iteration limit (0)
  EXPECT_NE(run.output.find("morph: note: started from the given curve (the marionette held still): string tracking "
                            "projection: more than 700 steps"),
            std::string::npos)
      << run.output;
  EXPECT_NE(readFile(dir.file("report.json")).find("\"initial_guess\": \"given\""), std::string::npos);
  // Asked for (here by the flag, over the options' `given`) and possible: the report names
  // it, no note.
  const std::string one = dir.file("one.yaml", "initial_guess: given\nmax_iterations: 0\n");
  const CliRun ok = morph("--model paper_arm --source " + testing::packagePath("data/waving-arm.csv") + " --options " +
                          one + " --initial-guess string_tracking --report " + dir.file("report.json"));
  EXPECT_EQ(ok.output.find("morph: note:"), std::string::npos) << ok.output;
  EXPECT_NE(readFile(dir.file("report.json")).find("\"initial_guess\": \"string_tracking\""), std::string::npos);
  const CliRun bad = morph("--model paper_arm --source " + testing::packagePath("data/waving-arm.csv") +
                           " --initial-guess rest --report " + dir.file("bad.json"));
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.output.find("--initial-guess: 'rest' is not 'given' or 'string_tracking'"), std::string::npos)
      << bad.output;
  EXPECT_FALSE(exists(dir.file("bad.json")));
}

}  // namespace
/// One optimizer iteration of the puppet on a window of the CMU recording (seconds),
/// writing result.csv and report.json in `dir`.
CliRun morphPuppetWindow(const TempDir& dir, const std::string& start, const std::string& duration) {
  const std::string options = dir.file("options.yaml", "max_iterations: 1\n");
  return morph("--model puppet --source " + std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/data/mocap/cmu-01_01.bvh --start " +
               start + " --duration " + duration + " --options " + options + " --out " + dir.file("result.csv") +
               " --report " + dir.file("report.json") + " --quiet");
}

TEST(Cli, PuppetFromMotionCaptureWindowRunsAndReportsPushingStrings) {
  // A 0.5 s window of the CMU recording, one iteration: the pipeline from BVH to result
  // on the full puppet (not the benchmark: see benchmark/ for the 10 s morph). (A 0.2 s
  // window lies where the puppet's entrance has barely left its rest: it converges in
  // the one iteration.)
  TempDir dir;
  const CliRun run = morphPuppetWindow(dir, "1", "0.5");
  EXPECT_EQ(run.exit_code, 3) << run.output;  // stopped at the iteration limit
  const std::string out = dir.file("result.csv"), report = dir.file("report.json");
  const std::string csv = readFile(out);
  EXPECT_EQ(csv.rfind("time,torso_tx,torso_ty,torso_tz,torso_rz", 0), 0u) << csv.substr(0, 200);
  EXPECT_NE(csv.find("left_arm_string_length_ddot"), std::string::npos);
  EXPECT_NE(csv.find("right_leg_string_tension"), std::string::npos);
  const std::string json = readFile(report);
  EXPECT_NE(json.find("\"pushing_intervals_s\""), std::string::npos);
  EXPECT_NE(json.find("\"lknee_rx\""), std::string::npos);  // per-joint RMS tracking error
  // The strings: the mode, each one's min_tension, least tension (between the samples
  // too), when, and where below min_tension; the objective beside the tracking cost.
  for (const char* key : {"\"strings_mode\": \"bilateral\"", "\"objective\"", "\"constraint_cost\"", "\"min_tension_n\": 0.1",
                          "\"least_tension_n\"", "\"least_tension_time_s\"", "\"below_min_tension_s\"", "\"rig_limits\": ["})
    EXPECT_NE(json.find(key), std::string::npos) << key;
  const CliRun bad = morph("--model puppet --source " + dir.file("bad.bvh", "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n}\n") +
                           " --out " + dir.file("bad.csv"));
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.output.find("bad.bvh:5: expected a number for the OFFSET of Hips, found '}'"), std::string::npos)
      << bad.output;
  EXPECT_FALSE(exists(dir.file("bad.csv")));
}

/// The number after "key": in a JSON text, from position `from` on (NaN if absent).
double jsonNumberAfter(const std::string& json, const std::string& key, size_t from = 0) {
  const size_t at = json.find("\"" + key + "\": ", from);
  return at == std::string::npos ? std::nan("") : std::stod(json.substr(at + key.size() + 4));
}

TEST(Cli, TautStringsAreReportedWithTheirLeastTensionAndTheObjective) {
  // The arm lowered faster than it falls (data/arm-fast-drop.csv): converged taut, every
  // tension at least min_tension, the barrier's phases and part reported.
  TempDir dir;
  const std::string report = dir.file("report.json");
  const std::string options = dir.file("options.yaml", "max_iterations: 200\n");
  const CliRun run =
      morph("--model paper_arm --source " + std::string(MARIONETTE_MORPH_SOURCE_DIR) + "/data/arm-fast-drop.csv --options " +
            options + " --report " + report);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("strings taut: every tension at or above its min_tension"), std::string::npos) << run.output;
  const std::string json = readFile(report);
  EXPECT_NE(json.find("\"strings_mode\": \"taut\""), std::string::npos);
  EXPECT_NE(json.find("\"below_min_tension_s\": []"), std::string::npos) << json.substr(0, 800);
  EXPECT_GE(jsonNumberAfter(json, "least_tension_n"), 0.1);
  EXPECT_GE(jsonNumberAfter(json, "phases"), 1.0);
  const double tracking = jsonNumberAfter(json, "final_cost"), objective = jsonNumberAfter(json, "objective");
  EXPECT_NEAR(objective, tracking + jsonNumberAfter(json, "constraint_cost"), 1e-9 * objective);
}

TEST(Cli, PuppetResultIsResampledNearTheOptimizersCost) {
  // The reported result has inputs linear between samples (re-projected with sampled
  // feedback). On the first 2 s of the CMU recording, with the puppet's fast start, a
  // too soft output regulator let that result drift to twice the optimizer's cost.
  TempDir dir;
  const CliRun run = morphPuppetWindow(dir, "0", "2");
  EXPECT_EQ(run.exit_code, 3) << run.output;  // stopped at the iteration limit
  const std::string json = readFile(dir.file("report.json"));
  EXPECT_EQ(json.find("inputs not resampled"), std::string::npos) << json.substr(0, 600);
  const double reported = jsonNumberAfter(json, "final_cost");
  const double optimizer = jsonNumberAfter(json, "cost", json.rfind("\"iteration\": "));  // the last iterate's
  ASSERT_TRUE(std::isfinite(reported) && std::isfinite(optimizer)) << json.substr(0, 600);
  EXPECT_NEAR(reported, optimizer, 0.02 * optimizer);
}

}  // namespace marionette_morph
