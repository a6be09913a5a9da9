// Private: text files written by spreadsheet programs and some exporters (Windows'
// "CSV UTF-8", several motion-capture tools) begin with a UTF-8 byte-order mark.
#pragma once

#include <string>

namespace marionette_morph {

/// The length of a leading UTF-8 byte-order mark (EF BB BF) in `text`: 3, or 0 if none.
inline size_t byteOrderMarkLength(const std::string& text) {
  return text.compare(0, 3, "\xEF\xBB\xBF") == 0 ? 3 : 0;
}

}  // namespace marionette_morph
