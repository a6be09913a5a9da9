#include "marionette_morph/io/input_limits.hpp"

#include <sys/stat.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

#include "marionette_morph/core/types.hpp"

namespace marionette_morph {

namespace {
std::string megabytes(std::uint64_t bytes) {
  char text[32];
  std::snprintf(text, sizeof text, "%.1f MB", static_cast<double>(bytes) / (1 << 20));
  return text;
}
}  // namespace

std::string readTextFile(const std::string& path, const std::string& what, std::uint64_t max_bytes,
                         const std::string& raise_with) {
  struct stat info {};
  if (::stat(path.c_str(), &info) != 0)
    throw MorphError(path + ": cannot open " + what + " (" + std::strerror(errno) + ")");
  if (S_ISDIR(info.st_mode)) throw MorphError(path + ": cannot open " + what + " (it is a directory)");
  // A regular file's size is known before reading; anything else (a pipe, /dev/zero) is
  // read up to the limit and refused beyond it.
  if (S_ISREG(info.st_mode) && static_cast<std::uint64_t>(info.st_size) > max_bytes)
    throw MorphError(path + ": " + what + " is " + megabytes(info.st_size) + ", above the limit of " +
                     megabytes(max_bytes) + " (" + raise_with + ")");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw MorphError(path + ": cannot open " + what + " (" + std::strerror(errno) + ")");
  std::string text;
  char buffer[1 << 16];
  while (in.read(buffer, sizeof buffer) || in.gcount() > 0) {
    text.append(buffer, static_cast<size_t>(in.gcount()));
    if (text.size() > max_bytes)
      throw MorphError(path + ": " + what + " is longer than the limit of " + megabytes(max_bytes) + " (" +
                       raise_with + ")");
  }
  return text;
}

}  // namespace marionette_morph
