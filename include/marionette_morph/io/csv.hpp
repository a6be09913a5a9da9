// Reading source motions from CSV: a header naming `time` and the joints, then one row
// per sample; times in seconds (strictly increasing, any rate), joint values in
// radians. Columns are found by their names, in any order (`elbow,time,shoulder`, as
// spreadsheets and pandas write them). Errors name the file, the line and the field.
#pragma once

#include <string>

#include "marionette_morph/io/input_limits.hpp"
#include "marionette_morph/mapping/source_map.hpp"

namespace marionette_morph {

/// A file beyond `limits` (size, samples, columns) is refused, naming the limit.
SourceMotion readSourceCsv(const std::string& path, const InputLimits& limits = InputLimits());
/// The same from text; `origin` names it in messages.
SourceMotion parseSourceCsv(const std::string& text, const std::string& origin, const InputLimits& limits = InputLimits());

}  // namespace marionette_morph
