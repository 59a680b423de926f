// Result<T>: a value or an error message, in the spirit of vk-bootstrap's Result. Errors are one line that
// names the file (or object) and the problem; the CLI prints them and exits with code 2.
#pragma once

#include <stdexcept>
#include <string>
#include <utility>
#include <variant>

namespace yk6d {

// Messages quote what the user wrote (keys, values, paths, a parser's complaint about a byte): a newline or other
// control character in it would break the one-line rule, so each is shown as a space.
inline std::string oneLine(std::string s) {
  for (char& c : s)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = ' ';
  return s;
}

// At most `max` characters of user text for a message, with "..." when cut (a key can be a whole file).
inline std::string clipped(const std::string& s, size_t max = 80) {
  return s.size() > max ? s.substr(0, max - 3) + "..." : s;
}

struct Error {
  Error(std::string msg) : message(oneLine(std::move(msg))) {}  // NOLINT(google-explicit-constructor)
  std::string message;  // one line: "<file or thing>: <problem>"
};

// Thrown where a Result cannot be returned (constructors, deep call chains); caught at the CLI boundary.
class Failure : public std::runtime_error {
 public:
  explicit Failure(const std::string& msg) : std::runtime_error(oneLine(msg)) {}
};

template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : v_(std::move(value)) {}    // NOLINT(google-explicit-constructor)
  Result(Error err) : v_(std::move(err)) {}    // NOLINT(google-explicit-constructor)

  bool ok() const { return std::holds_alternative<T>(v_); }
  explicit operator bool() const { return ok(); }
  const std::string& error() const { return std::get<Error>(v_).message; }

  T& value() & { check(); return std::get<T>(v_); }
  const T& value() const& { check(); return std::get<T>(v_); }
  T&& value() && { check(); return std::get<T>(std::move(v_)); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }

  // Value or throw Failure (for code paths that propagate by exception).
  T take() && {
    if (!ok()) throw Failure(error());
    return std::get<T>(std::move(v_));
  }

 private:
  void check() const {
    if (!ok()) throw Failure(std::get<Error>(v_).message);
  }
  std::variant<T, Error> v_;
};

inline Error makeError(const std::string& where, const std::string& what) { return Error{where + ": " + what}; }
// A message that already says where (or concerns no single file).
inline Error makeError(const std::string& message) { return Error{message}; }

}  // namespace yk6d
