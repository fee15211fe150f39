// The message of the exception a call throws, "" when it throws none: tests check that bad input
// stops with a message naming the file, key or token.
#pragma once

#include <exception>
#include <functional>
#include <string>

namespace pnp::testing {

inline std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

}  // namespace pnp::testing
