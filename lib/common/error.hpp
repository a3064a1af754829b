#pragma once
#include <stdexcept>
#include <string>

namespace scl {

/// Bad user input (config, CLI arguments, paths). Maps to exit code 2.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A run that could not complete (I/O failure, broken invariant). Maps to exit code 1.
class RunError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace scl
