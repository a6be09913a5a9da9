// Bounds on what the readers of outside files accept, so that no file makes the package
// use unbounded memory or time. A file beyond one is refused with an error that names
// the limit and how to raise it (the tools' options, or these fields).
#pragma once

#include <cstdint>
#include <string>

namespace marionette_morph {

struct InputLimits {
  /// Bytes of a source file (BVH, CSV): CMU's BVH files are 0.5 to 20 MB.
  std::uint64_t max_file_bytes = std::uint64_t{1} << 30;
  /// Frames of a BVH file, samples (rows) of a CSV file: at 120 Hz, 2.3 hours.
  long max_samples = 1000000;
  /// Channels of a BVH hierarchy, columns of a CSV file.
  int max_channels = 4096;
  /// Nesting depth of a BVH hierarchy (CMU's skeletons: 9).
  int max_depth = 256;
};

/// Bytes of a model or configuration file (URDF, YAML): the package's are a few kB.
inline constexpr std::uint64_t kMaxModelFileBytes = std::uint64_t{64} << 20;

/// The whole file as text; refuses a file above `max_bytes`, naming `raise_with`
/// (how to raise the limit) in the message. `what` names the file's role.
std::string readTextFile(const std::string& path, const std::string& what, std::uint64_t max_bytes,
                         const std::string& raise_with);

}  // namespace marionette_morph
