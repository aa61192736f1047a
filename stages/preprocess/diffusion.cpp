// Perona-Malik gradient anisotropic diffusion (thesis 3.1), psmesh's own implementation of the model of ITK's
// GradientAnisotropicDiffusionImageFilter (ITK 5.2, itkGradientNDAnisotropicDiffusionFunction.hxx): no ITK here.
//
// Per iteration, with s_a = 1 / spacing_a (ITK's UseImageSpacing) and u the previous image:
//   flux through the face between voxels p and p + e_a:
//     d = (u(p + e_a) - u(p)) s_a,  |grad|^2 = d^2 + sum_{b != a} ((c_b(p) + c_b(p + e_a)) / 2)^2,
//     F = d exp(-|grad|^2 / (2 C^2 <|grad u|^2>)),
//   with c_b the central difference (u(p + e_b) - u(p - e_b)) / 2 s_b, C = options.conductance and <|grad u|^2> the
//   mean over all voxels of sum_b c_b^2 (recomputed every iteration, as ITK does);
//   u'(p) = u(p) + dt sum_a (F(p + e_a / 2) - F(p - e_a / 2)).
// Out-of-grid neighbours are the nearest voxel (ITK's ZeroFluxNeumannBoundaryCondition), so boundary faces carry no
// flux. Each face flux is a pure function of the previous buffer, so the result does not depend on the thread count.
#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstdint>
#include <exception>
#include <thread>
#include <vector>

#include "pipeline/errors.h"
#include "pipeline/parallel.h"
#include "stages/preprocess/preprocess.h"

namespace psm {

namespace {

//! exp(x) for x <= 0 (clamped below at -87, where the result is ~1e-38), relative error ~2e-7 (Cephes expf
//! polynomial); branch-free so that the loops calling it vectorise. The clamp works on the bits of -x (the order of
//! non-negative floats is that of their bit patterns): a float compare would block if-conversion under trapping math.
inline float exp_nonpositive(float x) {
  constexpr std::int32_t kMinus87 = 0x42AE0000;  // bits of 87.0f
  const std::int32_t bits = std::bit_cast<std::int32_t>(-x);
  x = -std::bit_cast<float>(bits < kMinus87 ? bits : kMinus87);
  const float n = (x * 1.44269504088896341f + 12582912.0f) - 12582912.0f;  // round to nearest integer
  const float r = (x - n * 0.693359375f) + n * 2.12194440e-4f;             // x - n ln2, in [-ln2/2, ln2/2]
  float p = 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  p = p * (r * r) + r + 1.0f;
  const std::int32_t e = (static_cast<std::int32_t>(n) + 127) << 23;  // 2^n, n in [-126, 0]
  return p * std::bit_cast<float>(e);
}

struct Dims {
  std::int64_t nx, ny, nz, slice;  // slice = nx * ny
};

struct Coefficients {
  float s[3];       //!< 1 / spacing
  float half_s[3];  //!< 0.5 / spacing (central differences)
  float neg_inv_k;  //!< -1 / (2 C^2 <|grad u|^2>)
  float dt;
};

//! Central differences c_x, c_y, c_z of slice k (clamped neighbours).
void central_differences(const float* u, const Dims& d, const Coefficients& c, std::int64_t k, float* cx, float* cy,
                         float* cz) {
  const float* s = u + k * d.slice;
  const float* below = u + std::max<std::int64_t>(k - 1, 0) * d.slice;
  const float* above = u + std::min<std::int64_t>(k + 1, d.nz - 1) * d.slice;
  const std::int64_t nx = d.nx;
  const float hx = c.half_s[0], hy = c.half_s[1], hz = c.half_s[2];
  for (std::int64_t j = 0; j < d.ny; ++j) {
    const std::int64_t o = j * nx;
    const float* r = s + o;
    const float* rm = s + std::max<std::int64_t>(j - 1, 0) * nx;
    const float* rp = s + std::min<std::int64_t>(j + 1, d.ny - 1) * nx;
    const float* zb = below + o;
    const float* za = above + o;
    float* ox = cx + o;
    float* oy = cy + o;
    float* oz = cz + o;
    if (nx == 1) {
      ox[0] = 0.0f;
    } else {
      ox[0] = (r[1] - r[0]) * hx;
      for (std::int64_t i = 1; i < nx - 1; ++i) ox[i] = (r[i + 1] - r[i - 1]) * hx;
      ox[nx - 1] = (r[nx - 1] - r[nx - 2]) * hx;
    }
    for (std::int64_t i = 0; i < nx; ++i) oy[i] = (rp[i] - rm[i]) * hy;
    for (std::int64_t i = 0; i < nx; ++i) oz[i] = (za[i] - zb[i]) * hz;
  }
}

//! Face fluxes between slices k and k + 1 (n values), from the slices and their central differences.
void z_fluxes(const float* u0, const float* u1, const float* cx0, const float* cx1, const float* cy0, const float* cy1,
              std::int64_t n, const Coefficients& c, float* f) {
  const float sz = c.s[2], nik = c.neg_inv_k;
  for (std::int64_t i = 0; i < n; ++i) {
    const float dz = (u1[i] - u0[i]) * sz;
    const float a = cx0[i] + cx1[i], b = cy0[i] + cy1[i];
    const float g2 = dz * dz + (0.25f * (a * a) + 0.25f * (b * b));
    f[i] = dz * exp_nonpositive(g2 * nik);
  }
}

//! Per-thread scratch: central differences of two slices and the z-face fluxes below and above the current slice.
struct Scratch {
  std::vector<float> cd[2][3];  // [slot][axis]
  std::vector<float> fz[2];     // [below, above]
  std::vector<float> fy[2];     // [below, above] the current row
  std::vector<float> fx;        // nx + 1 faces of the current row

  explicit Scratch(const Dims& d) {
    for (auto& slot : cd)
      for (auto& a : slot) a.resize(static_cast<std::size_t>(d.slice));
    for (auto& p : fz) p.resize(static_cast<std::size_t>(d.slice));
    for (auto& r : fy) r.resize(static_cast<std::size_t>(d.nx));
    fx.resize(static_cast<std::size_t>(d.nx + 1));
  }
};

//! One diffusion step of the slices [k0, k1) from `src` into `dst`. Stops early (dst incomplete) when `stop` is set.
void diffuse_slab(const float* src, float* dst, const Dims& d, const Coefficients& c, std::int64_t k0, std::int64_t k1,
                  Scratch& w, const std::atomic<bool>& stop) {
  const std::int64_t nx = d.nx, ny = d.ny, n = d.slice;
  int cur = 0;  // slot holding the central differences of slice k
  float* fz_lo = w.fz[0].data();
  float* fz_hi = w.fz[1].data();
  auto cd = [&](int slot, int a) { return w.cd[slot][a].data(); };

  if (k0 > 0) {  // flux through the face below k0, from slices k0 - 1 and k0
    central_differences(src, d, c, k0 - 1, cd(1, 0), cd(1, 1), cd(1, 2));
    central_differences(src, d, c, k0, cd(0, 0), cd(0, 1), cd(0, 2));
    z_fluxes(src + (k0 - 1) * n, src + k0 * n, cd(1, 0), cd(0, 0), cd(1, 1), cd(0, 1), n, c, fz_lo);
  } else {
    central_differences(src, d, c, k0, cd(0, 0), cd(0, 1), cd(0, 2));
    std::fill(fz_lo, fz_lo + n, 0.0f);
  }

  const float sx = c.s[0], sy = c.s[1], nik = c.neg_inv_k, dt = c.dt;
  for (std::int64_t k = k0; k < k1; ++k) {
    if (stop.load(std::memory_order_relaxed)) return;
    const int nxt = 1 - cur;
    const float* s = src + k * n;
    if (k + 1 < d.nz) {
      central_differences(src, d, c, k + 1, cd(nxt, 0), cd(nxt, 1), cd(nxt, 2));
      z_fluxes(s, s + n, cd(cur, 0), cd(nxt, 0), cd(cur, 1), cd(nxt, 1), n, c, fz_hi);
    } else {
      std::fill(fz_hi, fz_hi + n, 0.0f);
    }
    const float* cx = cd(cur, 0);
    const float* cy = cd(cur, 1);
    const float* cz = cd(cur, 2);
    float* fy_lo = w.fy[0].data();
    float* fy_hi = w.fy[1].data();
    float* fx = w.fx.data();
    std::fill(fy_lo, fy_lo + nx, 0.0f);
    fx[0] = 0.0f;
    fx[nx] = 0.0f;
    for (std::int64_t j = 0; j < ny; ++j) {
      const std::int64_t o = j * nx;
      const float* r = s + o;
      // y faces between rows j and j + 1
      if (j + 1 < ny) {
        const float* r1 = r + nx;
        const float* ax0 = cx + o;
        const float* ax1 = cx + o + nx;
        const float* az0 = cz + o;
        const float* az1 = cz + o + nx;
        for (std::int64_t i = 0; i < nx; ++i) {
          const float dy = (r1[i] - r[i]) * sy;
          const float a = ax0[i] + ax1[i], b = az0[i] + az1[i];
          const float g2 = dy * dy + (0.25f * (a * a) + 0.25f * (b * b));
          fy_hi[i] = dy * exp_nonpositive(g2 * nik);
        }
      } else {
        std::fill(fy_hi, fy_hi + nx, 0.0f);
      }
      // x faces between i and i + 1 (fx[i + 1])
      const float* ry = cy + o;
      const float* rz = cz + o;
      for (std::int64_t i = 0; i + 1 < nx; ++i) {
        const float dx = (r[i + 1] - r[i]) * sx;
        const float a = ry[i] + ry[i + 1], b = rz[i] + rz[i + 1];
        const float g2 = dx * dx + (0.25f * (a * a) + 0.25f * (b * b));
        fx[i + 1] = dx * exp_nonpositive(g2 * nik);
      }
      const float* zl = fz_lo + o;
      const float* zh = fz_hi + o;
      float* out = dst + k * n + o;
      for (std::int64_t i = 0; i < nx; ++i) {
        const float delta = ((fx[i + 1] - fx[i]) + (fy_hi[i] - fy_lo[i])) + (zh[i] - zl[i]);
        out[i] = r[i] + dt * delta;
      }
      std::swap(fy_lo, fy_hi);
    }
    std::swap(fz_lo, fz_hi);
    cur = nxt;
  }
}

//! Runs fn(k0, k1, t) on `threads` contiguous slabs of [0, nz); rethrows the first exception of a worker.
template <class Fn>
void for_slabs(std::int64_t nz, int threads, std::atomic<bool>& stop, const Fn& fn) {
  run_workers(threads, stop, [&](int t) { fn(nz * t / threads, nz * (t + 1) / threads, t); });
}

//! Sum over all voxels of |grad u|^2 by central differences (ITK's CalculateAverageGradientMagnitudeSquared), as
//! per-slice double sums added in slice order.
double gradient_magnitude_sum(const float* u, const Dims& d, const Coefficients& c, int threads,
                              std::vector<Scratch>& scratch, std::atomic<bool>& stop) {
  std::vector<double> per_slice(static_cast<std::size_t>(d.nz), 0.0);
  for_slabs(d.nz, threads, stop, [&](std::int64_t k0, std::int64_t k1, int t) {
    Scratch& w = scratch[static_cast<std::size_t>(t)];
    float* cx = w.cd[0][0].data();
    float* cy = w.cd[0][1].data();
    float* cz = w.cd[0][2].data();
    for (std::int64_t k = k0; k < k1; ++k) {
      central_differences(u, d, c, k, cx, cy, cz);
      constexpr int kLanes = 8;  // fixed interleaving: deterministic, and shorter dependency chains
      double acc[kLanes] = {};
      std::int64_t i = 0;
      for (; i + kLanes <= d.slice; i += kLanes)
        for (int l = 0; l < kLanes; ++l) {
          const float x = cx[i + l], y = cy[i + l], z = cz[i + l];
          acc[l] += static_cast<double>(x * x + y * y + z * z);
        }
      for (; i < d.slice; ++i) acc[0] += static_cast<double>(cx[i] * cx[i] + cy[i] * cy[i] + cz[i] * cz[i]);
      double sum = 0.0;
      for (double a : acc) sum += a;
      per_slice[static_cast<std::size_t>(k)] = sum;
    }
  });
  double total = 0.0;
  for (double s : per_slice) total += s;
  return total;
}

}  // namespace

SmoothReport diffuse_perona_malik_with_threads(Volume& volume, const SmoothOptions& options, int threads,
                                               const Progress& progress) {
  progress.check_cancel();
  SmoothReport report;
  if (options.iterations <= 0) {
    progress.report(1.0);
    return report;
  }
  validate_grid(volume.grid, "diffuse_perona_malik");
  if (volume.voxels.size() != static_cast<std::size_t>(volume.grid.voxel_count()))
    throw InvalidInput("diffuse_perona_malik: volume has " + std::to_string(volume.voxels.size()) +
                       " voxels, its grid needs " + std::to_string(volume.grid.voxel_count()));
  if (!(options.conductance > 0.0) || !(options.time_step_rel > 0.0))
    throw InvalidInput("diffuse_perona_malik: conductance (" + std::to_string(options.conductance) +
                       ") and time_step_rel (" + std::to_string(options.time_step_rel) + ") must be > 0");
  report.iterations = options.iterations;
  report.conductance = options.conductance;
  const double stable = volume.grid.min_spacing_mm() / std::pow(2.0, 3.0 + 1.0);  // as ITK (UseImageSpacing)
  report.time_step = std::clamp(options.time_step_rel, 0.0, 1.0) * stable;

  const Grid& g = volume.grid;
  const Dims d{g.size[0], g.size[1], g.size[2], g.size[0] * g.size[1]};
  const std::size_t n = volume.voxels.size();
  threads = resolve_threads(threads, d.nz);

  Coefficients c{};
  for (int a = 0; a < 3; ++a) {
    c.s[a] = static_cast<float>(1.0 / g.spacing_mm[a]);
    c.half_s[a] = static_cast<float>(0.5 / g.spacing_mm[a]);
  }
  c.dt = static_cast<float>(report.time_step);

  std::vector<Scratch> scratch;
  scratch.reserve(static_cast<std::size_t>(threads));
  for (int t = 0; t < threads; ++t) scratch.emplace_back(d);
  // The input stays in volume.voxels until the end (for mean_abs_change); iterations alternate between two buffers.
  std::vector<float> buffers[2];
  buffers[0].resize(n);
  if (options.iterations > 1) buffers[1].resize(n);
  std::atomic<bool> stop{false};

  const float* src = volume.voxels.data();
  for (int it = 0; it < options.iterations; ++it) {
    progress.check_cancel();
    float* dst = buffers[it % 2].data();
    const double mean_g2 = gradient_magnitude_sum(src, d, c, threads, scratch, stop) / static_cast<double>(n);
    // ITK keeps K = -2 C^2 <|grad u|^2> as a float and sets the conductance to 0 when K is 0.
    const float k_itk = static_cast<float>(mean_g2 * options.conductance * options.conductance * -2.0);
    if (k_itk == 0.0f) {
      std::copy(src, src + n, dst);
    } else {
      c.neg_inv_k = 1.0f / k_itk;
      for_slabs(d.nz, threads, stop, [&](std::int64_t k0, std::int64_t k1, int t) {
        diffuse_slab(src, dst, d, c, k0, k1, scratch[static_cast<std::size_t>(t)], stop);
      });
    }
    progress.check_cancel();
    src = dst;
    progress.report(static_cast<double>(it + 1) / static_cast<double>(options.iterations));
  }

  // Copy back, with the mean change (per-slice sums in slice order).
  std::vector<double> change(static_cast<std::size_t>(d.nz), 0.0);
  for_slabs(d.nz, threads, stop, [&](std::int64_t k0, std::int64_t k1, int) {
    for (std::int64_t k = k0; k < k1; ++k) {
      double sum = 0.0;
      float* out = volume.voxels.data() + k * d.slice;
      const float* in = src + k * d.slice;
      for (std::int64_t i = 0; i < d.slice; ++i) {
        sum += std::abs(static_cast<double>(in[i]) - static_cast<double>(out[i]));
        out[i] = in[i];
      }
      change[static_cast<std::size_t>(k)] = sum;
    }
  });
  double total = 0.0;
  for (double s : change) total += s;
  report.mean_abs_change = total / static_cast<double>(n);
  progress.report(1.0);
  return report;
}

SmoothReport diffuse_perona_malik(Volume& volume, const SmoothOptions& options, const Progress& progress) {
  return diffuse_perona_malik_with_threads(volume, options, 0, progress);
}

}  // namespace psm
