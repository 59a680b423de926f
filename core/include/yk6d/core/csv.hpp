// The one CSV reader: comma-separated cells, each trimmed of blanks and of one pair of surrounding quotes
// (no quoted commas: yk6d's files and BOP's results never need them). Blank lines are skipped and a UTF-8
// byte-order mark is dropped, so files saved by spreadsheets read the same.
#pragma once

#include <charconv>
#include <cstdlib>
#include <fstream>
#include <istream>
#include <sstream>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include "yk6d/core/result.hpp"

namespace yk6d::csv {

struct Row {
  size_t line_no = 0;              // 1-based line in the file, for error messages
  std::vector<std::string> cells;  // trimmed
};

inline bool isBlank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }

inline std::string trim(std::string_view s) {
  size_t b = 0, e = s.size();
  while (b < e && isBlank(s[b])) ++b;
  while (e > b && isBlank(s[e - 1])) --e;
  s = s.substr(b, e - b);
  if (s.size() >= 2 && s.front() == '"' && s.back() == '"') return trim(s.substr(1, s.size() - 2));
  return std::string(s);
}

// "a, b,,c" -> {"a", "b", "", "c"}: empty cells are kept, so a short row shows as a wrong cell count.
inline std::vector<std::string> splitLine(std::string_view line) {
  std::vector<std::string> cells;
  for (size_t start = 0;;) {
    const size_t comma = line.find(',', start);
    cells.push_back(trim(line.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start)));
    if (comma == std::string_view::npos) return cells;
    start = comma + 1;
  }
}

// Every non-blank line of a stream, split into cells.
inline std::vector<Row> parse(std::istream& in) {
  std::vector<Row> rows;
  std::string line;
  for (size_t line_no = 1; std::getline(in, line); ++line_no) {
    if (line_no == 1 && line.compare(0, 3, "\xEF\xBB\xBF") == 0) line.erase(0, 3);  // UTF-8 byte-order mark
    if (trim(line).empty()) continue;
    rows.push_back({line_no, splitLine(line)});
  }
  return rows;
}

inline std::vector<Row> parse(const std::string& text) {
  std::istringstream in(text);
  return parse(in);
}

inline Result<std::vector<Row>> readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return makeError(path, "cannot open file");
  std::vector<Row> rows = parse(in);
  if (in.bad()) return makeError(path, "read error");
  return rows;
}

// A decimal number, the whole cell ("+1", "1e-3"; not "1x" or ""). Out-of-range values ("1e999") read as the
// infinity they stand for; callers that need finite values check std::isfinite.
inline bool parseNumber(std::string_view cell, double& v) {
  const char* b = cell.data();
  const char* e = b + cell.size();
  if (b != e && *b == '+') ++b;
  if (b == e) return false;
  const auto [ptr, ec] = std::from_chars(b, e, v);
  if (ec == std::errc::result_out_of_range && ptr == e) {
    v = std::strtod(std::string(cell).c_str(), nullptr);
    return true;
  }
  return ec == std::errc() && ptr == e;
}

inline bool parseInt(std::string_view cell, int& v) {
  if (cell.empty()) return false;
  const auto [ptr, ec] = std::from_chars(cell.data(), cell.data() + cell.size(), v);
  return ec == std::errc() && ptr == cell.data() + cell.size();
}

}  // namespace yk6d::csv
