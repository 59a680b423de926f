// One engine for the generator's and the trainer's `key: value` settings. A FieldTable binds each key to its
// field, in the bundled YAML's order, so that parsing a file, a `key=value` override and writing the settings back
// never disagree. Scalars are strict ("3.5" is not an int, "yes" and "on" are bools, "nan" is no number).
// Errors are one line naming where the value came from and the key:
//   "configs/x.yaml: unknown key 'colour' (see configs/generate.yaml)", "configs/x.yaml: width: 'wide' is not an integer".
#pragma once

#include <yaml-cpp/yaml.h>

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <initializer_list>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "yk6d/core/result.hpp"

namespace yk6d::config {

// A value a field cannot take; merge() prefixes where it came from and the key.
struct BadValue : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct Field {
  std::function<void(const YAML::Node&)> set;  // throws BadValue (or YAML::Exception)
  std::function<void(YAML::Emitter&)> emit;
};
using FieldTable = std::vector<std::pair<std::string, Field>>;

// "a, b,c" -> {"a", "b", "c"} (items trimmed, empty ones dropped).
inline std::vector<std::string> splitList(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, sep)) {
    const auto a = item.find_first_not_of(" \t"), b = item.find_last_not_of(" \t");
    if (a != std::string::npos) out.push_back(item.substr(a, b - a + 1));
  }
  return out;
}

inline std::string scalar(const YAML::Node& n) {
  if (n.IsNull()) return "";
  if (!n.IsScalar()) throw BadValue("must be a single value");
  return n.as<std::string>();
}

inline int toInt(const std::string& s) {
  char* end = nullptr;
  const long v = std::strtol(s.c_str(), &end, 10);
  if (s.empty() || *end != '\0' || v < -2147483647L || v > 2147483647L) throw BadValue("'" + s + "' is not an integer");
  return static_cast<int>(v);
}

inline double toDouble(const std::string& s) {
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || *end != '\0' || !std::isfinite(v)) throw BadValue("'" + s + "' is not a number");
  return v;
}

inline bool toBool(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (s == "true" || s == "1" || s == "yes" || s == "on") return true;
  if (s == "false" || s == "0" || s == "no" || s == "off") return false;
  throw BadValue("'" + s + "' is not true/false");
}

inline Field bind(int& v) {
  return {[&v](const YAML::Node& n) { v = toInt(scalar(n)); }, [&v](YAML::Emitter& e) { e << v; }};
}
inline Field bind(double& v) {
  return {[&v](const YAML::Node& n) { v = toDouble(scalar(n)); }, [&v](YAML::Emitter& e) { e << v; }};
}
inline Field bind(bool& v) {
  return {[&v](const YAML::Node& n) { v = toBool(scalar(n)); }, [&v](YAML::Emitter& e) { e << v; }};
}
inline Field bind(std::string& v) {
  return {[&v](const YAML::Node& n) { v = scalar(n); }, [&v](YAML::Emitter& e) { e << v; }};
}
// Lists: a YAML sequence, or one "a,b,c" scalar (the command line's form); null or "" is empty.
inline std::vector<int> intList(const YAML::Node& n) {
  std::vector<int> out;
  if (n.IsNull()) return out;
  if (n.IsSequence()) {
    for (const auto& x : n) out.push_back(toInt(scalar(x)));
  } else {
    for (const auto& s : splitList(scalar(n), ',')) out.push_back(toInt(s));
  }
  return out;
}
inline Field bind(std::vector<int>& v) {
  return {[&v](const YAML::Node& n) { v = intList(n); }, [&v](YAML::Emitter& e) { e << YAML::Flow << v; }};
}
inline Field bind(std::vector<std::string>& v) {
  return {[&v](const YAML::Node& n) {
            std::vector<std::string> out;
            if (n.IsSequence()) {
              for (const auto& x : n) out.push_back(scalar(x));
            } else {
              out = splitList(scalar(n), ',');
            }
            v = std::move(out);
          },
          [&v](YAML::Emitter& e) { e << YAML::Flow << v; }};
}

// An enumerated key, parsed once into its enum: each value's YAML name; anything else is "KEY must be A, B or C
// (got X)".
template <class E>
Field bindEnum(E& v, const char* key, std::initializer_list<std::pair<E, const char*>> names) {
  const std::vector<std::pair<E, const char*>> table(names);
  return {[&v, key, table](const YAML::Node& n) {
            const std::string s = scalar(n);
            std::string all;
            for (size_t i = 0; i < table.size(); ++i) {
              if (s == table[i].second) {
                v = table[i].first;
                return;
              }
              all += (i == 0 ? "" : i + 1 == table.size() ? " or " : ", ") + std::string(table[i].second);
            }
            throw BadValue(std::string(key) + " must be " + all + " (got " + s + ")");
          },
          [&v, table](YAML::Emitter& e) {
            for (const auto& [value, name] : table)
              if (value == v) e << name;
          }};
}

inline Field* find(FieldTable& table, const std::string& key) {
  for (auto& [k, f] : table)
    if (k == key) return &f;
  return nullptr;
}

namespace detail {
inline Result<bool> setKey(FieldTable& table, const std::string& key, const YAML::Node& value, const std::string& where, const std::string& defaults) {
  Field* f = find(table, key);
  if (!f) return makeError(where + ": unknown key '" + clipped(key) + "' (see " + defaults + ")");
  try {
    f->set(value);
  } catch (const BadValue& e) {
    return makeError(where + ": " + clipped(key) + ": " + e.what());
  } catch (const YAML::Exception& e) {
    return makeError(where + ": " + clipped(key) + ": " + e.msg);
  }
  return true;
}
}  // namespace detail

// Sets every key of a YAML map's text. `where` names the file (the errors start with it); `defaults` names the
// bundled YAML that lists the keys; `on_key(key)` is called for each key set.
inline Result<bool> mergeYaml(FieldTable& table, const std::string& text, const std::string& where, const std::string& defaults,
                              const std::function<void(const std::string&)>& on_key = {}) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    return makeError(where + ": invalid YAML (" + e.msg + ")");
  }
  if (root.IsNull()) return true;
  if (!root.IsMap()) return makeError(where + ": expected a YAML map of key: value");
  for (const auto& kv : root) {
    const std::string key = kv.first.as<std::string>();
    if (auto r = detail::setKey(table, key, kv.second, where, defaults); !r) return r;
    if (on_key) on_key(key);
  }
  return true;
}

// One "key=value" override; the value is read as YAML, so "[a, b]" is a list and "" is empty. Errors start with
// `where` (for example "command line" or "override 'k=v'").
inline Result<bool> applyOverride(FieldTable& table, const std::string& key_value, const std::string& where, const std::string& defaults) {
  const auto eq = key_value.find('=');
  if (eq == std::string::npos || eq == 0) return makeError(where + ": expected key=value, got '" + clipped(key_value) + "'");
  YAML::Node value;
  try {
    value = YAML::Load(key_value.substr(eq + 1));
  } catch (const YAML::Exception& e) {
    return makeError(where + ": " + clipped(key_value.substr(0, eq)) + ": invalid YAML (" + e.msg + ")");
  }
  return detail::setKey(table, key_value.substr(0, eq), value, where, defaults);
}

// The table's values as a YAML map, in table order.
inline std::string emitYaml(const FieldTable& table) {
  YAML::Emitter e;
  e << YAML::BeginMap;
  for (const auto& [key, f] : table) {
    e << YAML::Key << key << YAML::Value;
    f.emit(e);
  }
  e << YAML::EndMap;
  return std::string(e.c_str()) + "\n";
}

}  // namespace yk6d::config
