// BEV occupancy voxels; see voxelize.h.
#include "data/voxelize.h"

#include <algorithm>
#include <cmath>

#include "autograd/error.h"

namespace pnp {

static int64_t bins(double lo, double hi, double size, const char* axis) {
  PNP_CHECK(hi > lo && size > 0, "VoxelGridConfig: ", axis, " range [", lo, ", ", hi, ") with voxel size ", size, " is empty");
  const double n = (hi - lo) / size;
  PNP_CHECK(std::abs(n - std::round(n)) < 1e-6, "VoxelGridConfig: ", axis, " range ", hi - lo, " m is not a whole number of ", size,
            " m voxels");
  return int64_t(std::llround(n));
}

int64_t VoxelGridConfig::columns() const { return bins(x_min, x_max, voxel_x, "x"); }
int64_t VoxelGridConfig::rows() const { return bins(y_min, y_max, voxel_y, "y"); }
int64_t VoxelGridConfig::height_bins() const { return bins(z_min, z_max, voxel_z, "z"); }

void VoxelGridConfig::validate() const {
  columns(), rows(), height_bins();
  PNP_CHECK(sweeps > 0, "VoxelGridConfig: sweeps must be positive, got ", sweeps);
}

namespace {

// Sorts flat cell indices: an LSD radix sort on 32-bit keys (three 11-bit digits) when every index
// fits, else std::sort. For 350k points (10 sweeps) the radix sort takes ~2 ms against ~15 ms.
void sort_cells(std::vector<int64_t>& cells, int64_t grid_size) {
  if (grid_size > (int64_t(1) << 32) || cells.size() < 4096) {
    std::sort(cells.begin(), cells.end());
    return;
  }
  const size_t n = cells.size();
  std::vector<uint32_t> a(n), b(n);
  for (size_t i = 0; i < n; ++i) a[i] = uint32_t(cells[i]);
  for (int shift = 0; shift < 33; shift += 11) {
    size_t count[2049] = {0};
    for (size_t i = 0; i < n; ++i) ++count[((a[i] >> shift) & 2047) + 1];
    if (count[((a[0] >> shift) & 2047) + 1] == n) continue;  // every key has this digit
    for (int d = 0; d < 2048; ++d) count[d + 1] += count[d];
    for (size_t i = 0; i < n; ++i) b[count[(a[i] >> shift) & 2047]++] = a[i];
    a.swap(b);
  }
  for (size_t i = 0; i < n; ++i) cells[i] = int64_t(a[i]);
}

}  // namespace

OccupiedVoxels voxelize(const Tensor<float>& points, const IndexTensor& sweep, const VoxelGridConfig& c) {
  c.validate();
  PNP_CHECK(points.dim() == 2 && points.size(1) >= 3, "voxelize: points must be [N, >= 3], got ", shape_str(points.shape()));
  const int64_t n = points.size(0), stride = points.size(1);
  PNP_CHECK(sweep.shape() == Shape{n}, "voxelize: sweep must be [", n, "], got ", shape_str(sweep.shape()));
  OccupiedVoxels out;
  out.channels = c.channels(), out.rows = c.rows(), out.columns = c.columns();
  const int64_t zb = c.height_bins();
  std::vector<int64_t> cells;
  cells.reserve(size_t(n));
  const float* p = points.data();
  for (int64_t i = 0; i < n; ++i) {
    const int64_t s = sweep[i];
    PNP_CHECK(s >= 0 && s < c.sweeps, "voxelize: point ", i, " has sweep index ", s, ", outside [0, ", c.sweeps, ")");
    const double x = p[i * stride], y = p[i * stride + 1], z = p[i * stride + 2];
    if (!(x >= c.x_min && x < c.x_max && y >= c.y_min && y < c.y_max && z >= c.z_min && z < c.z_max)) continue;
    const int64_t col = std::min(out.columns - 1, int64_t((x - c.x_min) / c.voxel_x));
    const int64_t row = std::min(out.rows - 1, int64_t((y - c.y_min) / c.voxel_y));
    const int64_t bin = std::min(zb - 1, int64_t((z - c.z_min) / c.voxel_z));
    cells.push_back(((s * zb + bin) * out.rows + row) * out.columns + col);
  }
  sort_cells(cells, out.channels * out.rows * out.columns);
  cells.erase(std::unique(cells.begin(), cells.end()), cells.end());
  out.cells = IndexTensor::from_data({int64_t(cells.size())}, cells);
  return out;
}

Tensor<float> OccupiedVoxels::dense() const {
  Tensor<float> grid = Tensor<float>::zeros({channels, rows, columns});
  for (int64_t k = 0; k < cells.numel(); ++k) grid[cells[k]] = 1.0f;
  return grid;
}

}  // namespace pnp
