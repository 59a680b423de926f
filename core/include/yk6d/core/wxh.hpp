// "640x480" -> {640, 480}: sizes and grids as the CLI and board descriptions write them.
#pragma once

#include <algorithm>
#include <cctype>
#include <optional>
#include <string>
#include <utility>

namespace yk6d {

// Two runs of 1-5 digits joined by one 'x', nothing else (no sign, space or unit). Callers check the range.
inline std::optional<std::pair<int, int>> parseWxH(const std::string& s) {
  const auto digits = [](const std::string& t) {
    return !t.empty() && t.size() <= 5 && std::all_of(t.begin(), t.end(), [](unsigned char c) { return std::isdigit(c) != 0; });
  };
  const auto x = s.find('x');
  if (x == std::string::npos || !digits(s.substr(0, x)) || !digits(s.substr(x + 1))) return std::nullopt;
  return std::make_pair(std::stoi(s.substr(0, x)), std::stoi(s.substr(x + 1)));
}

}  // namespace yk6d
