// --help for the package's programs: whether it was asked for.
#pragma once

#include <cstring>

namespace marionette_morph {

/// True when any argument is --help or -h.
inline bool helpRequested(int argc, char** argv) {
  for (int i = 1; i < argc; ++i)
    if (std::strcmp(argv[i], "--help") == 0 || std::strcmp(argv[i], "-h") == 0) return true;
  return false;
}

}  // namespace marionette_morph
