// Reading a JSON file into nlohmann::json with one-line errors that name the file.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <string>

#include "yk6d/core/result.hpp"

namespace yk6d {

inline Result<nlohmann::json> readJsonFile(const std::filesystem::path& p) {
  std::ifstream in(p);
  if (!in) return makeError(p.string(), "cannot open");
  try {
    return nlohmann::json::parse(in);
  } catch (const std::exception& e) {
    std::string what = e.what();
    for (char& c : what)
      if (c == '\n') c = ' ';
    return makeError(p.string(), "invalid JSON: " + what);
  }
}

}  // namespace yk6d
