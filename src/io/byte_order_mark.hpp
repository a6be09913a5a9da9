// Private: text files written by spreadsheet programs and some exporters (Windows'
// "CSV UTF-8", several motion-capture tools) begin with a UTF-8 byte-order mark.
#pragma once

#include <string>

namespace marionette_morph {

/// Removes a leading UTF-8 byte-order mark (EF BB BF) from `text`, if any.
inline void stripByteOrderMark(std::string& text) {
  if (text.size() >= 3 && text.compare(0, 3, "\xEF\xBB\xBF") == 0) text.erase(0, 3);
}

}  // namespace marionette_morph
