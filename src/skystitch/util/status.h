// Status and Result: how recoverable failures travel (bad input, missing files, failed stages).
// Broken programmer contracts throw std::logic_error instead; see DESIGN.md.
#pragma once

#include <stdexcept>
#include <string>
#include <utility>
#include <variant>

namespace skystitch {

class Status {
 public:
  Status() = default;  // OK
  static Status ok_status() { return Status(); }
  static Status error(std::string message) { return Status(std::move(message), true); }

  bool ok() const { return !failed_; }
  explicit operator bool() const { return ok(); }
  const std::string& message() const { return message_; }

 private:
  Status(std::string message, bool failed) : message_(std::move(message)), failed_(failed) {}
  std::string message_;
  bool failed_ = false;
};

// A value or the Status that says why there is none.
template <typename T>
class Result {
 public:
  Result(T value) : data_(std::move(value)) {}  // NOLINT: implicit by design
  Result(Status status) : data_(std::move(status)) {  // NOLINT: implicit by design
    if (std::get<Status>(data_).ok()) throw std::logic_error("Result constructed from an OK Status");
  }

  bool ok() const { return std::holds_alternative<T>(data_); }
  explicit operator bool() const { return ok(); }

  const Status& status() const {
    static const Status kOk;
    return ok() ? kOk : std::get<Status>(data_);
  }
  const T& value() const& { return checked(); }
  T& value() & { return checked(); }
  T&& value() && { return std::move(checked()); }
  const T& operator*() const& { return checked(); }
  T& operator*() & { return checked(); }
  const T* operator->() const { return &checked(); }
  T* operator->() { return &checked(); }

 private:
  T& checked() {
    if (!ok()) throw std::logic_error("Result::value() on an error: " + std::get<Status>(data_).message());
    return std::get<T>(data_);
  }
  const T& checked() const { return const_cast<Result*>(this)->checked(); }
  std::variant<T, Status> data_;
};

}  // namespace skystitch
