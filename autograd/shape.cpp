// Shape helpers; see shape.h.
#include "autograd/shape.h"

#include <sstream>

#include "autograd/error.h"

namespace pnp {

std::string shape_str(const Shape& shape) {
  std::ostringstream out;
  out << '[';
  for (size_t i = 0; i < shape.size(); ++i) out << (i ? ", " : "") << shape[i];
  out << ']';
  return out.str();
}

int64_t shape_numel(const Shape& shape) {
  int64_t n = 1;
  for (int64_t extent : shape) n *= extent;
  return n;
}

Shape row_major_strides(const Shape& shape) {
  Shape strides(shape.size());
  int64_t stride = 1;
  for (size_t i = shape.size(); i-- > 0;) {
    strides[i] = stride;
    stride *= shape[i];
  }
  return strides;
}

int64_t normalize_axis(int64_t axis, int64_t dim, const char* op) {
  PNP_CHECK(axis >= -dim && axis < dim, op, ": axis ", axis, " is out of range for a tensor of rank ", dim);
  return axis < 0 ? axis + dim : axis;
}

Shape broadcast_shapes(const Shape& a, const Shape& b, const char* op) {
  const size_t rank = std::max(a.size(), b.size());
  Shape out(rank);
  for (size_t i = 0; i < rank; ++i) {
    const int64_t ea = i < rank - a.size() ? 1 : a[i - (rank - a.size())];
    const int64_t eb = i < rank - b.size() ? 1 : b[i - (rank - b.size())];
    PNP_CHECK(ea == eb || ea == 1 || eb == 1, op, ": shapes ", shape_str(a), " and ", shape_str(b), " do not broadcast (axis ", i, ": ", ea,
              " vs ", eb, ")");
    out[i] = ea == 1 ? eb : ea;
  }
  return out;
}

std::vector<int64_t> broadcast_strides(const Shape& shape, const Shape& target) {
  const size_t rank = target.size();
  std::vector<int64_t> strides(rank, 0);
  const Shape own = row_major_strides(shape);
  const size_t offset = rank - shape.size();
  for (size_t i = 0; i < shape.size(); ++i) {
    strides[offset + i] = shape[i] == 1 && target[offset + i] != 1 ? 0 : own[i];
  }
  return strides;
}

}  // namespace pnp
