// Private helper of the library's YAML readers: a file loaded, its failures as one
// MorphError that names the file (and the line of a syntax error).
#pragma once

#include <yaml-cpp/yaml.h>

#include <string>

#include "marionette_morph/core/types.hpp"
#include "marionette_morph/io/input_limits.hpp"

namespace marionette_morph {

/// `what` names the file's role in the message ("the model file", ...). A file above
/// kMaxModelFileBytes is refused unread.
inline YAML::Node loadYamlFile(const std::string& path, const std::string& what) {
  const std::string text =
      readTextFile(path, what, kMaxModelFileBytes, "kMaxModelFileBytes: a model or configuration is a few kB");
  try {
    return YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw MorphError(path + ":" + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
}

}  // namespace marionette_morph
