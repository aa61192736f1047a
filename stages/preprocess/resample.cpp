// Isotropic grids and trilinear resampling between grids (thesis 3.1).
#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <sstream>
#include <thread>
#include <vector>

#include "pipeline/errors.h"
#include "pipeline/parallel.h"
#include "stages/preprocess/preprocess.h"

namespace psm {

Grid isotropic_grid(const Grid& in, double spacing_mm) {
  if (!std::isfinite(spacing_mm) || !(spacing_mm > 0.0)) {
    std::ostringstream s;
    s << "isotropic_grid: spacing " << spacing_mm << " mm (must be finite and > 0)";
    throw InvalidInput(s.str());
  }
  Grid out = in;
  Vec3 first_centre_local{0, 0, 0};  // new voxel 0's centre in the old grid's axis frame, mm from old voxel 0
  for (int a = 0; a < 3; ++a) {
    const double extent = static_cast<double>(in.size[a]) * in.spacing_mm[a];
    const std::int64_t n = std::max<std::int64_t>(1, std::llround(extent / spacing_mm));
    out.size[a] = n;
    out.spacing_mm[a] = spacing_mm;
    // Both boxes centred on the old box's centre, (size - 1) * spacing / 2 from old voxel 0. When n * new == extent
    // this equals (new - old) / 2, i.e. the outer faces coincide.
    first_centre_local[a] =
        0.5 * (static_cast<double>(in.size[a] - 1) * in.spacing_mm[a] - static_cast<double>(n - 1) * spacing_mm);
  }
  out.origin_mm = in.origin_mm + mul(in.direction, first_centre_local);
  return out;
}

namespace {

//! Continuous input index of an output voxel: A * ijk_out + b.
struct IndexMap {
  Mat3 A{};
  Vec3 b{};
};

IndexMap index_map(const Grid& in, const Grid& out) {
  const Mat3 Dt = transpose(in.direction);
  const Mat3 R = [&] {
    Mat3 M{};
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c)
        for (int t = 0; t < 3; ++t) M[r][c] += Dt[r][t] * out.direction[t][c];
    return M;
  }();
  IndexMap m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m.A[r][c] = R[r][c] * out.spacing_mm[c] / in.spacing_mm[r];
  const Vec3 d = mul(Dt, out.origin_mm - in.origin_mm);
  for (int r = 0; r < 3; ++r) m.b[r] = d[r] / in.spacing_mm[r];
  return m;
}

//! One axis of a trilinear sample: the lower neighbour, the weight of the upper one and its offset (0 at the edge).
//! Same arithmetic as psm::sample_trilinear, with the index snapped to the nearest integer when within 1e-9 of it
//! (so resampling onto the same grid, or onto a sub-grid, reproduces the voxel values exactly).
struct AxisSample {
  std::int64_t offset0 = 0;  //!< lower neighbour * stride
  std::int64_t step = 0;     //!< stride to the upper neighbour, 0 when clamped onto the last voxel
  double t = 0.0;
};

inline AxisSample axis_sample(double x, std::int64_t size, std::int64_t stride) {
  double v = std::clamp(x, 0.0, static_cast<double>(size - 1));
  const double r = std::nearbyint(v);
  if (std::abs(v - r) < 1e-9) v = r;
  const std::int64_t i0 = std::min(static_cast<std::int64_t>(std::floor(v)), std::max<std::int64_t>(size - 2, 0));
  return {i0 * stride, i0 + 1 < size ? stride : 0, v - static_cast<double>(i0)};
}

inline double lerp(double a, double b, double s) { return a + (b - a) * s; }

inline float sample(const float* data, const AxisSample& x, const AxisSample& y, const AxisSample& z) {
  const float* c = data + x.offset0 + y.offset0 + z.offset0;
  const std::int64_t dx = x.step, dy = y.step, dz = z.step;
  const double c00 = lerp(c[0], c[dx], x.t);
  const double c10 = lerp(c[dy], c[dy + dx], x.t);
  const double c01 = lerp(c[dz], c[dz + dx], x.t);
  const double c11 = lerp(c[dz + dy], c[dz + dy + dx], x.t);
  return static_cast<float>(lerp(lerp(c00, c10, y.t), lerp(c01, c11, y.t), z.t));
}

}  // namespace

//! As resample_trilinear with an explicit thread count (0 = hardware concurrency). Results do not depend on it.
Volume resample_trilinear_with_threads(const Volume& in, const Grid& out_grid, int threads, const Progress& progress) {
  validate_grid(in.grid, "resample_trilinear (input)");
  validate_grid(out_grid, "resample_trilinear (output)");
  if (in.voxels.size() != static_cast<std::size_t>(in.grid.voxel_count()))
    throw InvalidInput("resample_trilinear: input has " + std::to_string(in.voxels.size()) + " voxels, grid needs " +
                       std::to_string(in.grid.voxel_count()));
  progress.check_cancel();
  const IndexMap m = index_map(in.grid, out_grid);
  Volume out(out_grid);
  const Index3 n = out_grid.size;
  const Vec3 step_i{m.A[0][0], m.A[1][0], m.A[2][0]};
  const bool along_i_only = step_i[1] == 0.0 && step_i[2] == 0.0;  // axis-aligned grids (the usual case)
  const float* src = in.voxels.data();
  const std::int64_t sy = in.grid.size[0], sz = in.grid.size[0] * in.grid.size[1];

  threads = resolve_threads(threads, n[2]);

  std::atomic<std::int64_t> next_slice{0};
  std::atomic<std::int64_t> done_slices{0};
  std::atomic<bool> stop{false};
  run_workers(threads, stop, [&](int) {
    for (;;) {
      if (stop.load(std::memory_order_relaxed) || progress.cancelled()) return;
      const std::int64_t k = next_slice.fetch_add(1);
      if (k >= n[2]) return;
      float* dst = out.voxels.data() + static_cast<std::size_t>(k * n[0] * n[1]);
      for (std::int64_t j = 0; j < n[1]; ++j) {
        const double jd = static_cast<double>(j), kd = static_cast<double>(k);
        const Vec3 row{m.A[0][1] * jd + m.A[0][2] * kd + m.b[0], m.A[1][1] * jd + m.A[1][2] * kd + m.b[1],
                       m.A[2][1] * jd + m.A[2][2] * kd + m.b[2]};
        if (along_i_only) {  // j and k weights are the same along the whole row
          const AxisSample y = axis_sample(row[1], in.grid.size[1], sy), z = axis_sample(row[2], in.grid.size[2], sz);
          for (std::int64_t i = 0; i < n[0]; ++i)
            *dst++ = sample(src, axis_sample(row[0] + step_i[0] * static_cast<double>(i), in.grid.size[0], 1), y, z);
        } else {
          for (std::int64_t i = 0; i < n[0]; ++i) {
            const double id = static_cast<double>(i);
            *dst++ = sample(src, axis_sample(row[0] + step_i[0] * id, in.grid.size[0], 1),
                            axis_sample(row[1] + step_i[1] * id, in.grid.size[1], sy),
                            axis_sample(row[2] + step_i[2] * id, in.grid.size[2], sz));
          }
        }
      }
      progress.report(static_cast<double>(done_slices.fetch_add(1) + 1) / static_cast<double>(n[2]));
    }
  });
  progress.check_cancel();
  return out;
}

Volume resample_trilinear(const Volume& in, const Grid& out, const Progress& progress) {
  return resample_trilinear_with_threads(in, out, 0, progress);
}

}  // namespace psm
