// The package installed and used from its install space alone: `cmake --install` of
// this build, staged under a temporary DESTDIR (the configured prefix below it), then a
// clean environment that knows only the staged install's setup.bash runs the CLI through
// rosrun and the demo launch through roslaunch (its own master, on a port of its own).
// That the installed programs read the installed share folder, not the source tree the
// package was built from, is checked by changing the installed config: its effect shows.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <string>

#include "command.hpp"

namespace {

using marionette_morph::testing::CommandRun;
using marionette_morph::testing::fileExists;
using marionette_morph::testing::readFile;
using marionette_morph::testing::runCommand;

/// A command in a clean environment that has only the staged install's setup.bash (and
/// the sanitizers' options, when this is an instrumented build).
std::string inInstall(const std::string& root, const std::string& command) {
  std::string keep;
  for (const char* name : {"ASAN_OPTIONS", "LSAN_OPTIONS", "UBSAN_OPTIONS", "TSAN_OPTIONS"})
    if (const char* value = std::getenv(name)) keep += std::string(" ") + name + "='" + value + "'";
  return "env -i HOME=" + root + "/home PATH=/usr/bin:/bin ROS_HOME=" + root + "/home/.ros" + keep +
         " /bin/bash -c 'source " + root + "/setup.bash && " + command + "'";
}

class Installed : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    stage_ = std::string(std::getenv("ROS_HOME") ? std::getenv("ROS_HOME") : "/tmp") + "/install_" +
             std::to_string(::getpid());
    root_ = stage_ + MARIONETTE_MORPH_INSTALL_PREFIX;
    install_ = runCommand("rm -rf " + stage_ + " && DESTDIR=" + stage_ + " cmake --install " + BUILD_DIR +
                        " && mkdir -p " + root_ + "/home");
  }
  static void TearDownTestSuite() { runCommand("rm -rf " + stage_); }
  void SetUp() override { ASSERT_EQ(install_.exit_code, 0) << install_.output.substr(0, 3000); }

  static std::string stage_, root_;
  static CommandRun install_;
};
std::string Installed::stage_, Installed::root_;
CommandRun Installed::install_;

TEST_F(Installed, TheSetupFindsThePackageInTheInstallOnly) {
  const CommandRun found = runCommand(inInstall(root_, "rospack find marionette_morph && catkin_find --libexec marionette_morph"));
  ASSERT_EQ(found.exit_code, 0) << found.output;
  EXPECT_EQ(found.output, root_ + "/share/marionette_morph\n" + root_ + "/lib/marionette_morph\n");
}

TEST_F(Installed, TheDemoLaunchRunsFromTheInstallSpace) {
  const std::string port = std::to_string(22000 + ::getpid() % 20000);
  const std::string out = root_ + "/home/demo";
  const CommandRun demo = runCommand(inInstall(root_, "mkdir -p " + out + " && export ROS_MASTER_URI=http://localhost:" + port +
                                                  " && roslaunch -p " + port +
                                                  " marionette_morph demo.launch out_dir:=" + out));
  ASSERT_EQ(demo.exit_code, 0) << demo.output.substr(demo.output.size() > 4000 ? demo.output.size() - 4000 : 0);
  const std::string report = readFile(out + "/report.json");
  EXPECT_NE(report.find("\"converged\": true"), std::string::npos) << report.substr(0, 600);
  EXPECT_NE(report.find("\"model\": \"paper_arm\""), std::string::npos) << report.substr(0, 600);
  for (const char* file : {"result.csv", "result.bag", "plots/joints_inputs.png", "plots/frames.png"})
    EXPECT_TRUE(fileExists(out + "/" + file)) << file;
  EXPECT_NE(demo.output.find("performance"), std::string::npos) << "the client did not wait for the performance";
}

TEST_F(Installed, TheCliReadsTheInstalledShareFolder) {
  const std::string share = root_ + "/share/marionette_morph";
  const std::string morph = "rosrun marionette_morph morph --model paper_arm --source " + share +
                            "/data/waving-arm.csv --duration 2 --quiet --report " + root_ + "/home/report.json";
  const CommandRun as_shipped = runCommand(inInstall(root_, morph));
  EXPECT_EQ(as_shipped.exit_code, 0) << as_shipped.output;
  // The installed config allowed 2 iterations: only a program that reads it stops there.
  const std::string config = share + "/config/paper_arm.yaml";
  const std::string original = readFile(config);
  std::string text = original;
  const std::string key = "max_iterations: ";
  const size_t at = text.find(key);
  ASSERT_NE(at, std::string::npos) << config;
  const size_t value = at + key.size();
  text.replace(value, text.find_first_not_of("0123456789", value) - value, "2");
  std::ofstream(config) << text;
  const CommandRun limited = runCommand(inInstall(root_, morph));
  EXPECT_EQ(limited.exit_code, 3) << limited.output;  // finished without converging
  const std::string report = readFile(root_ + "/home/report.json");
  EXPECT_NE(report.find("\"iterations\": 2,"), std::string::npos) << report.substr(0, 400);
  EXPECT_NE(report.find("\"status\": \"iteration_limit\""), std::string::npos) << report.substr(0, 400);
  std::ofstream(config) << original;
}

}  // namespace
