#include "marionette_morph/io/csv.hpp"

#include "byte_order_mark.hpp"
#include "marionette_morph/io/input_limits.hpp"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

namespace marionette_morph {

namespace {
std::vector<std::string> splitFields(const std::string& line) {
  std::vector<std::string> fields;
  std::string field;
  std::stringstream ss(line);
  while (std::getline(ss, field, ',')) {
    const size_t b = field.find_first_not_of(" \t\r");
    const size_t e = field.find_last_not_of(" \t\r");
    fields.push_back(b == std::string::npos ? "" : field.substr(b, e - b + 1));
  }
  if (!line.empty() && line.back() == ',') fields.push_back("");
  return fields;
}
}  // namespace

SourceMotion readSourceCsv(const std::string& path, const InputLimits& limits) {
  return parseSourceCsv(readTextFile(path, "the source file", limits.max_file_bytes,
                                     "--max-file-mb of morph and morph_client, InputLimits::max_file_bytes"),
                        path, limits);
}

SourceMotion parseSourceCsv(const std::string& text, const std::string& path, const InputLimits& limits) {
  std::istringstream in(text);
  SourceMotion motion;
  motion.origin = path;
  std::string line;
  int line_number = 0;
  std::vector<std::string> header;
  while (std::getline(in, line)) {
    if (++line_number == 1) line.erase(0, byteOrderMarkLength(line));
    if (line.find_first_not_of(" \t\r") == std::string::npos || line[0] == '#') continue;
    header = splitFields(line);
    break;
  }
  if (header.empty()) throw MorphError(path + ": the file is empty (expected a header 'time,<joint>,...')");
  const int header_line = line_number;
  const std::string at_header = path + ":" + std::to_string(header_line) + ": ";
  if (header.size() > static_cast<size_t>(limits.max_channels))
    throw MorphError(at_header + std::to_string(header.size()) + " columns, beyond the limit of " +
                     std::to_string(limits.max_channels) +
                     " (--max-channels of morph and morph_client, InputLimits::max_channels)");
  // Columns are read by their names: 'time' anywhere (spreadsheets and pandas may put
  // it in any place), every other column a joint, in the file's order.
  size_t time_column = header.size();
  for (size_t j = 0; j < header.size(); ++j) {
    if (header[j].empty())
      throw MorphError(at_header + "column " + std::to_string(j + 1) +
                       " has no name (every column needs one: 'time' or a joint's; a pandas index? write it with index=False)");
    for (size_t i = 0; i < j; ++i)
      if (header[i] == header[j]) throw MorphError(at_header + "column '" + header[j] + "' appears twice");
    if (header[j] == "time") time_column = j;
  }
  if (time_column == header.size())
    throw MorphError(at_header + "no column named 'time' (the header names 'time' and the joints, e.g. 'time,shoulder,elbow'; found '" +
                     header[0] + "'" + (header.size() > 1 ? ", ..." : "") + ")");
  if (header.size() < 2) throw MorphError(at_header + "no joint columns beside 'time'");
  for (size_t j = 0; j < header.size(); ++j)
    if (j != time_column) motion.joints.push_back(header[j]);
  std::vector<std::vector<double>> rows;
  while (std::getline(in, line)) {
    ++line_number;
    if (line.find_first_not_of(" \t\r") == std::string::npos || line[0] == '#') continue;
    const std::vector<std::string> fields = splitFields(line);
    const std::string at = path + ":" + std::to_string(line_number) + ": ";
    if (fields.size() != header.size())
      throw MorphError(at + "expected " + std::to_string(header.size()) + " fields, found " + std::to_string(fields.size()));
    std::vector<double> row(fields.size());
    for (size_t j = 0; j < fields.size(); ++j) {
      const char* text = fields[j].c_str();
      char* end = nullptr;
      row[j] = std::strtod(text, &end);
      if (fields[j].empty() || *end != '\0')
        throw MorphError(at + "field '" + header[j] + "': '" + fields[j] + "' is not a number");
      if (!std::isfinite(row[j])) throw MorphError(at + "field '" + header[j] + "': value is not finite (" + fields[j] + ")");
    }
    if (!rows.empty() && !(row[time_column] > rows.back()[time_column]))
      throw MorphError(at + "field 'time': " + fields[time_column] + " is not after the previous sample's time (" +
                       std::to_string(rows.back()[time_column]) + "): times must strictly increase");
    if (rows.size() >= static_cast<size_t>(limits.max_samples))
      throw MorphError(at + "more than " + std::to_string(limits.max_samples) +
                       " samples, the limit (--max-samples of morph and morph_client, InputLimits::max_samples)");
    rows.push_back(std::move(row));
  }
  if (rows.size() < 2)
    throw MorphError(path + ": needs at least two samples, found " + std::to_string(rows.size()));
  motion.positions.resize(rows.size(), motion.joints.size());
  for (size_t k = 0; k < rows.size(); ++k) {
    motion.times.push_back(rows[k][time_column]);
    for (size_t j = 0, joint = 0; j < header.size(); ++j)
      if (j != time_column) motion.positions(k, joint++) = rows[k][j];
  }
  return motion;
}

}  // namespace marionette_morph
