// Tests that run programs: a command's exit code and output, and a file's text.
#pragma once

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>

namespace marionette_morph {
namespace testing {

struct CommandRun {
  int exit_code = -1;  ///< -1 if it could not be run or did not exit
  std::string output;  ///< stdout and stderr
};

/// `command` through /bin/sh, its stderr with its stdout.
inline CommandRun runCommand(const std::string& command) {
  CommandRun run;
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  if (!pipe) return run;
  std::array<char, 4096> buffer;
  for (size_t n; (n = std::fread(buffer.data(), 1, buffer.size(), pipe)) > 0;) run.output.append(buffer.data(), n);
  const int status = ::pclose(pipe);
  run.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return run;
}

inline std::string readFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

inline bool fileExists(const std::string& path) { return std::ifstream(path).good(); }

}  // namespace testing
}  // namespace marionette_morph
