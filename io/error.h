#pragma once
// Error types shared by every iic library. The CLI maps them to exit codes:
// InputError -> 2 (bad usage, bad file, bad config value), anything else -> 1.
#include <stdexcept>
#include <string>

namespace iic {

// The user gave something we cannot use. The message names the file, the
// field and what was expected.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The computation itself failed (I/O failure while writing, divergence that
// left no usable iterate, ...).
class RunError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace iic
