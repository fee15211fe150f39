// Shapes: row-major extents, element counts, axis normalisation and broadcasting rules
// (numpy/PyTorch semantics: align trailing axes; an extent of 1 stretches).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace pnp {

using Shape = std::vector<int64_t>;

std::string shape_str(const Shape& shape);  // "[2, 3, 4]"
int64_t shape_numel(const Shape& shape);
Shape row_major_strides(const Shape& shape);  // in elements
// Axis in [-dim, dim) -> [0, dim); throws naming `op` when out of range.
int64_t normalize_axis(int64_t axis, int64_t dim, const char* op);
// The broadcast of two shapes; throws naming `op` and both shapes when they do not broadcast.
Shape broadcast_shapes(const Shape& a, const Shape& b, const char* op);
// Strides (in elements) of `shape` read as if it had `target`'s rank and extents: broadcast
// axes get stride 0. `shape` must broadcast to `target`.
std::vector<int64_t> broadcast_strides(const Shape& shape, const Shape& target);

}  // namespace pnp
