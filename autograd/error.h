// Error reporting for the whole project: one exception type and a check macro whose message
// names what went wrong (op, shapes, file, key) and, where possible, what to do about it.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace pnp {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

namespace detail {
template <class... Args>
std::string concat(const Args&... args) {
  std::ostringstream out;
  (out << ... << args);
  return out.str();
}
}  // namespace detail

}  // namespace pnp

// PNP_CHECK(cond, parts...): throws pnp::Error with the streamed parts when cond is false.
#define PNP_CHECK(cond, ...)                                             \
  do {                                                                   \
    if (!(cond)) throw ::pnp::Error(::pnp::detail::concat(__VA_ARGS__)); \
  } while (0)
