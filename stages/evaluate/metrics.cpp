#include "stages/evaluate/metrics.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "pipeline/errors.h"
#include "pipeline/parallel.h"

namespace psm {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
//! Grids match to 1e-6 mm plus 4 float32 epsilons of the values: NIfTI stores the origin and spacing in float32, so
//! a mask whose grid was computed in double (and the exam's, read back from its file) differ by up to 1.5e-5 mm at
//! 200 mm from the scanner's origin, which is no misalignment.
constexpr double kGridTolerance = 1e-6;
bool grid_values_differ(double x, double y) {
  const double tol = kGridTolerance + 4.0 * std::numeric_limits<float>::epsilon() * std::max(std::abs(x), std::abs(y));
  return !(std::abs(x - y) <= tol);
}

void check_mask(const Mask& m, const char* fn, const char* which) {
  if (m.grid.size[0] < 0 || m.grid.size[1] < 0 || m.grid.size[2] < 0 ||
      m.voxels.size() != static_cast<std::size_t>(m.grid.voxel_count())) {
    std::ostringstream s;
    s << fn << ": the " << which << " mask holds " << m.voxels.size() << " voxels but its grid " << m.grid.size[0]
      << " x " << m.grid.size[1] << " x " << m.grid.size[2] << " needs " << m.grid.voxel_count();
    throw InvalidInput(s.str());
  }
}

void check_label(int label, const char* fn, const char* which) {
  if (label < 0 || label > 255)
    throw InvalidInput(std::string(fn) + ": " + which + " is " + std::to_string(label) + " (must be 0..255)");
}

void check_threads(int threads, const char* fn) {
  if (threads < 0) throw InvalidInput(std::string(fn) + ": threads is " + std::to_string(threads) + " (must be >= 0)");
}

std::string vec_text(const Vec3& v) {
  std::ostringstream s;
  s.precision(10);
  s << "(" << v[0] << ", " << v[1] << ", " << v[2] << ")";
  return s.str();
}

void check_same_grid(const Grid& a, const Grid& b) {
  const char* fn = "compare_masks";
  if (a.size != b.size) {
    std::ostringstream s;
    s << fn << ": grid size differs: test " << a.size[0] << " x " << a.size[1] << " x " << a.size[2] << ", reference "
      << b.size[0] << " x " << b.size[1] << " x " << b.size[2];
    throw InvalidInput(s.str());
  }
  auto differ = [](const Vec3& x, const Vec3& y) {
    for (int c = 0; c < 3; ++c)
      if (grid_values_differ(x[c], y[c])) return true;
    return false;
  };
  if (differ(a.spacing_mm, b.spacing_mm))
    throw InvalidInput(std::string(fn) + ": grid spacing differs: test " + vec_text(a.spacing_mm) + " mm, reference " +
                       vec_text(b.spacing_mm) + " mm");
  if (differ(a.origin_mm, b.origin_mm))
    throw InvalidInput(std::string(fn) + ": grid origin differs: test " + vec_text(a.origin_mm) + " mm, reference " +
                       vec_text(b.origin_mm) + " mm");
  for (int r = 0; r < 3; ++r)
    if (differ(a.direction[r], b.direction[r]))
      throw InvalidInput(std::string(fn) + ": grid direction differs in row " + std::to_string(r) + ": test " +
                         vec_text(a.direction[r]) + ", reference " + vec_text(b.direction[r]));
}

bool is_object(std::uint8_t v, int label) { return label == 0 ? v != 0 : v == label; }

//! Object and surface voxels of one mask, found slice by slice. Surface voxels are listed by increasing linear
//! index (workers take contiguous k ranges and their lists are concatenated in order), whatever the thread count.
struct SurfaceScan {
  std::int64_t object_voxels = 0;
  std::vector<std::int64_t> surface;  //!< linear indices
};

//! Scans `m` (and, when `other` is given, counts the voxels that are object in both into `both`).
SurfaceScan scan_surface(const Mask& m, int label, const Mask* other, int other_label, std::int64_t* both,
                         int threads_requested) {
  const Grid& g = m.grid;
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  const int threads = resolve_threads(threads_requested, nz);
  std::vector<SurfaceScan> part(static_cast<std::size_t>(threads));
  std::vector<std::int64_t> part_both(static_cast<std::size_t>(threads), 0);
  std::atomic<bool> stop{false};
  run_workers(threads, stop, [&](int t) {
    const std::int64_t k0 = nz * t / threads, k1 = nz * (t + 1) / threads;
    SurfaceScan& out = part[static_cast<std::size_t>(t)];
    std::int64_t common = 0;
    auto obj = [&](std::int64_t i, std::int64_t j, std::int64_t k) { return is_object(m.at(i, j, k), label); };
    for (std::int64_t k = k0; k < k1; ++k)
      for (std::int64_t j = 0; j < ny; ++j)
        for (std::int64_t i = 0; i < nx; ++i) {
          if (!obj(i, j, k)) continue;
          ++out.object_voxels;
          if (other && is_object(other->at(i, j, k), other_label)) ++common;
          bool surface = i == 0 || j == 0 || k == 0 || i == nx - 1 || j == ny - 1 || k == nz - 1;
          for (std::int64_t dk = -1; dk <= 1 && !surface; ++dk)  // any of the 26 neighbours outside
            for (std::int64_t dj = -1; dj <= 1 && !surface; ++dj)
              for (std::int64_t di = -1; di <= 1 && !surface; ++di) surface = !obj(i + di, j + dj, k + dk);
          if (surface) out.surface.push_back(static_cast<std::int64_t>(m.linear(i, j, k)));
        }
    part_both[static_cast<std::size_t>(t)] = common;
  });
  SurfaceScan all;
  std::size_t total = 0;
  for (const auto& p : part) total += p.surface.size();
  all.surface.reserve(total);
  for (std::size_t t = 0; t < part.size(); ++t) {
    all.object_voxels += part[t].object_voxels;
    all.surface.insert(all.surface.end(), part[t].surface.begin(), part[t].surface.end());
    if (both) *both += part_both[t];
  }
  return all;
}

//! 1-D squared distance transform of f (n values, +inf = no site) with sample pitch^2 = w2: out[q] = min over p of
//! w2 (q - p)^2 + f[p], by the lower envelope of parabolas (Felzenszwalb & Huttenlocher). Only finite f take part,
//! so lines without any site stay +inf and inf - inf never occurs.
void transform_line(const double* f, double* out, std::int64_t n, double w2, std::int64_t* v, double* z) {
  std::int64_t k = -1;
  for (std::int64_t q = 0; q < n; ++q) {
    const double fq = f[q];
    if (!(fq < kInf)) continue;
    if (k < 0) {
      k = 0;
      v[0] = q;
      z[0] = -kInf;
      z[1] = kInf;
      continue;
    }
    const double dq = static_cast<double>(q);
    double s;
    for (;;) {  // z[0] is -inf and s is finite, so this stops at k == 0 at the latest
      const double dv = static_cast<double>(v[k]);
      s = ((fq + w2 * dq * dq) - (f[v[k]] + w2 * dv * dv)) / (2.0 * w2 * (dq - dv));
      if (s > z[k]) break;
      --k;
    }
    ++k;
    v[k] = q;
    z[k] = s;
    z[k + 1] = kInf;
  }
  if (k < 0) {
    std::fill(out, out + n, kInf);
    return;
  }
  k = 0;
  for (std::int64_t q = 0; q < n; ++q) {
    const double dq = static_cast<double>(q);
    while (z[k + 1] < dq) ++k;
    const double d = dq - static_cast<double>(v[k]);
    out[q] = w2 * d * d + f[v[k]];
  }
}

//! Lines gathered together along the strided axes: consecutive i, so every gather reads whole cache lines.
constexpr std::int64_t kBlock = 8;

//! In-place 3-D squared distance transform of d (n[0] x n[1] x n[2], i fastest; 0 at sites, +inf elsewhere), one
//! axis after the other. Along i the lines are contiguous and transformed in place; along j and k, blocks of kBlock
//! lines of consecutive i are copied into a contiguous buffer, transformed and copied back. Workers take contiguous
//! ranges of the outer axis; every line is computed the same way whichever worker takes it, so the result does not
//! depend on the thread count.
void transform_box(std::vector<double>& d, const Index3& n, const Vec3& spacing_mm, int threads_requested) {
  const std::int64_t stride[3] = {1, n[0], n[0] * n[1]};
  for (int axis = 0; axis < 3; ++axis) {
    const int u = axis == 0 ? 1 : 0, w = axis == 2 ? 1 : 2;  // the two other axes, u fastest in memory
    const std::int64_t len = n[axis], step = stride[axis];
    if (n[u] == 0 || n[w] == 0 || len == 0) continue;
    const double w2 = spacing_mm[axis] * spacing_mm[axis];
    const int threads = resolve_threads(threads_requested, n[w]);
    std::atomic<bool> stop{false};
    run_workers(threads, stop, [&](int t) {
      const std::size_t L = static_cast<std::size_t>(len);
      std::vector<double> in(L * kBlock), out(L * kBlock), z(L + 1);
      std::vector<std::int64_t> v(L);
      const std::int64_t y0 = n[w] * t / threads, y1 = n[w] * (t + 1) / threads;
      for (std::int64_t y = y0; y < y1; ++y) {
        if (axis == 0) {
          for (std::int64_t x = 0; x < n[u]; ++x) {
            double* line = d.data() + x * stride[u] + y * stride[w];
            transform_line(line, out.data(), len, w2, v.data(), z.data());
            std::copy(out.begin(), out.begin() + len, line);
          }
          continue;
        }
        for (std::int64_t x0 = 0; x0 < n[u]; x0 += kBlock) {  // u == 0 here: consecutive i are adjacent
          const std::int64_t nb = std::min(kBlock, n[u] - x0);
          double* base = d.data() + x0 + y * stride[w];
          for (std::int64_t q = 0; q < len; ++q)
            for (std::int64_t b = 0; b < nb; ++b) in[static_cast<std::size_t>(b * len + q)] = base[q * step + b];
          for (std::int64_t b = 0; b < nb; ++b)
            transform_line(in.data() + b * len, out.data() + b * len, len, w2, v.data(), z.data());
          for (std::int64_t q = 0; q < len; ++q)
            for (std::int64_t b = 0; b < nb; ++b) base[q * step + b] = out[static_cast<std::size_t>(b * len + q)];
        }
      }
    });
  }
}

Index3 index_of(const Grid& g, std::int64_t linear) {
  return {linear % g.size[0], (linear / g.size[0]) % g.size[1], linear / (g.size[0] * g.size[1])};
}

struct DistanceSums {
  double sum = 0, sum_squares = 0, max = 0;
};

//! Distances from each voxel of `from` to the nearest voxel of `to` (both non-empty surface lists on grid g), with
//! the transform restricted to `box` (which holds both sets, so the nearest site of every query lies in it).
DistanceSums surface_distances(const Grid& g, const std::vector<std::int64_t>& from,
                               const std::vector<std::int64_t>& to, const IndexBox& box, std::vector<double>& d,
                               int threads) {
  const Index3 n{box.size(0), box.size(1), box.size(2)};
  auto box_linear = [&](std::int64_t linear) {
    const Index3 c = index_of(g, linear);
    return static_cast<std::size_t>((c[0] - box.lo[0]) + n[0] * ((c[1] - box.lo[1]) + n[1] * (c[2] - box.lo[2])));
  };
  d.assign(static_cast<std::size_t>(n[0] * n[1] * n[2]), kInf);
  for (std::int64_t s : to) d[box_linear(s)] = 0.0;
  transform_box(d, n, g.spacing_mm, threads);
  DistanceSums r;
  for (std::int64_t q : from) {  // serial, in increasing index order: the sums do not depend on the thread count
    const double d2 = d[box_linear(q)];
    r.sum += std::sqrt(d2);
    r.sum_squares += d2;
    r.max = std::max(r.max, d2);
  }
  r.max = std::sqrt(r.max);
  return r;
}

double score(double value, double reference) {
  if (!std::isfinite(value)) return 0.0;
  return std::max(0.0, 100.0 - 25.0 * std::abs(value) / reference);
}

}  // namespace

Mask surface_voxels(const Mask& mask, int label) {
  check_mask(mask, "surface_voxels", "input");
  check_label(label, "surface_voxels", "label");
  Mask out(mask.grid, 0);
  for (std::int64_t v : scan_surface(mask, label, nullptr, 0, nullptr, 1).surface)
    out.voxels[static_cast<std::size_t>(v)] = 1;
  return out;
}

void squared_distance_transform_mm2(const Mask& sites, Image<double>& out, int threads) {
  check_mask(sites, "squared_distance_transform_mm2", "sites");
  check_threads(threads, "squared_distance_transform_mm2");
  out.grid = sites.grid;
  out.voxels.resize(sites.voxels.size());
  for (std::size_t v = 0; v < sites.voxels.size(); ++v) out.voxels[v] = sites.voxels[v] ? 0.0 : kInf;
  transform_box(out.voxels, sites.grid.size, sites.grid.spacing_mm, threads);
}

Image<double> squared_distance_transform_mm2(const Mask& sites, int threads) {
  Image<double> out;
  squared_distance_transform_mm2(sites, out, threads);
  return out;
}

SegmentationMetrics compare_masks(const Mask& test, const Mask& reference, const MetricOptions& options) {
  const char* fn = "compare_masks";
  check_label(options.test_label, fn, "test_label");
  check_label(options.reference_label, fn, "reference_label");
  check_threads(options.threads, fn);
  validate_grid(test.grid, "compare_masks: test mask");
  check_same_grid(test.grid, reference.grid);
  check_mask(test, fn, "test");
  check_mask(reference, fn, "reference");
  const Grid& g = test.grid;

  std::int64_t both = 0;
  const SurfaceScan a =
      scan_surface(test, options.test_label, &reference, options.reference_label, &both, options.threads);
  const SurfaceScan b = scan_surface(reference, options.reference_label, nullptr, 0, nullptr, options.threads);

  SegmentationMetrics m;
  const double voxel_ml = g.spacing_mm[0] * g.spacing_mm[1] * g.spacing_mm[2] / 1000.0;
  m.test_voxels = a.object_voxels;
  m.reference_voxels = b.object_voxels;
  m.test_surface_voxels = static_cast<std::int64_t>(a.surface.size());
  m.reference_surface_voxels = static_cast<std::int64_t>(b.surface.size());
  m.volume_test_ml = static_cast<double>(m.test_voxels) * voxel_ml;
  m.volume_reference_ml = static_cast<double>(m.reference_voxels) * voxel_ml;

  const double na = static_cast<double>(m.test_voxels), nb = static_cast<double>(m.reference_voxels);
  if (m.test_voxels == 0 && m.reference_voxels == 0) {
    m.dice = m.jaccard = 1.0;
    return m;  // voe, rvd and the distances stay 0
  }
  const double common = static_cast<double>(both), uni = na + nb - common;
  m.dice = 2.0 * common / (na + nb);
  m.jaccard = common / uni;
  m.voe_percent = 100.0 * (1.0 - m.jaccard);
  m.rvd_percent = m.reference_voxels > 0 ? 100.0 * (na - nb) / nb : kInf;
  if (m.test_voxels == 0 || m.reference_voxels == 0) {
    m.assd_mm = m.rmssd_mm = m.max_sd_mm = kInf;
    return m;
  }

  // The transform runs on the bounding box of both surfaces only: it holds every site and every query.
  IndexBox box{{g.size[0], g.size[1], g.size[2]}, {0, 0, 0}};
  for (const auto* list : {&a.surface, &b.surface})
    for (std::int64_t v : *list) {
      const Index3 c = index_of(g, v);
      for (int ax = 0; ax < 3; ++ax) {
        box.lo[ax] = std::min(box.lo[ax], c[ax]);
        box.hi[ax] = std::max(box.hi[ax], c[ax] + 1);
      }
    }
  std::vector<double> d;
  const DistanceSums ab = surface_distances(g, a.surface, b.surface, box, d, options.threads);
  const DistanceSums ba = surface_distances(g, b.surface, a.surface, box, d, options.threads);
  const double count = static_cast<double>(a.surface.size() + b.surface.size());
  m.assd_mm = (ab.sum + ba.sum) / count;
  m.rmssd_mm = std::sqrt((ab.sum_squares + ba.sum_squares) / count);
  m.max_sd_mm = std::max(ab.max, ba.max);
  return m;
}

Sliver07Scores sliver07_scores(const SegmentationMetrics& m) {
  Sliver07Scores s;
  s.voe = score(m.voe_percent, 6.4);
  s.rvd = score(m.rvd_percent, 4.7);
  s.assd = score(m.assd_mm, 1.0);
  s.rmssd = score(m.rmssd_mm, 1.8);
  s.max_sd = score(m.max_sd_mm, 19.0);
  s.total = (s.voe + s.rvd + s.assd + s.rmssd + s.max_sd) / 5.0;
  return s;
}

}  // namespace psm
