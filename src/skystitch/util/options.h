// Option checks that name the field. Every options struct has `OptionProblems check() const`: one
// problem per field outside its range, with the field's path, its value and the range it must be
// in ("match.radius_px = 0: must be in [1, 10000]"). Nested structs add their problems under their
// own name (`nested("match", match.check())`). An empty list means the options are valid, and the
// list converts to true then, so `if (!options.check())` reads as before. The command line prints
// every problem; a library call given invalid options fails with all of them in its message.
// (COLMAP's CHECK_OPTION_GT and friends, collected instead of thrown.)
#pragma once

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "skystitch/util/status.h"

namespace skystitch {

struct OptionProblem {
  std::string field;  // path within the options, "match.radius_px"
  std::string value;  // the value as given, "0"
  std::string rule;   // what it must be, "must be in [1, 10000]"
  std::string text() const { return field + " = " + value + ": " + rule; }
};

class OptionProblems {
 public:
  bool ok() const { return problems_.empty(); }
  explicit operator bool() const { return ok(); }
  const std::vector<OptionProblem>& list() const { return problems_; }
  // Every problem, "; " between them (empty when there is none).
  std::string message() const {
    std::string out;
    for (const OptionProblem& p : problems_) out += (out.empty() ? "" : "; ") + p.text();
    return out;
  }
  // OK, or an error "<what>: invalid options: <message()>".
  Status status(const std::string& what) const {
    return ok() ? Status() : Status::error(what + ": invalid options: " + message());
  }

  // For a library call given invalid options (a broken contract): throws std::invalid_argument with
  // status(what)'s message.
  void throw_if_invalid(const std::string& what) const {
    if (!ok()) throw std::invalid_argument(status(what).message());
  }

  // The checks: each records a problem when it fails (NaN fails every one) and returns *this.
  template <class T>
  OptionProblems& at_least(const char* field, T value, T low) {
    return require(value >= low, field, value, "must be >= " + text_of(low));
  }
  template <class T>
  OptionProblems& above(const char* field, T value, T low) {
    return require(value > low, field, value, "must be > " + text_of(low));
  }
  template <class T>
  OptionProblems& at_most(const char* field, T value, T high) {
    return require(value <= high, field, value, "must be <= " + text_of(high));
  }
  // low <= value <= high
  template <class T>
  OptionProblems& in_range(const char* field, T value, T low, T high) {
    return require(value >= low && value <= high, field, value, "must be in [" + text_of(low) + ", " + text_of(high) + "]");
  }
  // low < value <= high
  template <class T>
  OptionProblems& above_at_most(const char* field, T value, T low, T high) {
    return require(value > low && value <= high, field, value, "must be in (" + text_of(low) + ", " + text_of(high) + "]");
  }
  // Any other rule: `ok` says whether it holds, `rule` what it asks ("must not be empty").
  template <class T>
  OptionProblems& require(bool ok, const char* field, const T& value, const std::string& rule) {
    if (!ok) problems_.push_back({field, text_of(value), rule});
    return *this;
  }
  // The problems of a nested options struct, under `field` ("match" gives "match.radius_px").
  OptionProblems& nested(const char* field, const OptionProblems& inner) {
    for (const OptionProblem& p : inner.list()) problems_.push_back({std::string(field) + "." + p.field, p.value, p.rule});
    return *this;
  }

  template <class T>
  static std::string text_of(const T& value) {
    if constexpr (std::is_same_v<T, bool>) {
      return value ? "true" : "false";
    } else if constexpr (std::is_enum_v<T>) {
      return std::to_string(static_cast<long long>(value));
    } else if constexpr (std::is_arithmetic_v<T>) {
      std::ostringstream s;
      s.precision(10);
      s << +value;
      return s.str();
    } else {
      return std::string(value);
    }
  }

 private:
  std::vector<OptionProblem> problems_;
};

}  // namespace skystitch
