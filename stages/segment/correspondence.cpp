// Correspondence search along vertex normals (METHOD.md §3 step 1) and the search-length schedule.
#include "stages/segment/correspondence.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <thread>

#include "pipeline/errors.h"
#include "pipeline/parallel.h"

namespace psm {

RayHit search_along_normal(const FeatureModel& model, const Volume& volume, const Vec3& origin_lps,
                           const Vec3& unit_normal, double max_length_mm, const CorrespondenceOptions& options) {
  if (!all_finite(origin_lps) || !all_finite(unit_normal) || std::abs(norm(unit_normal) - 1.0) > 1e-6 ||
      !(max_length_mm >= 0.0)) {
    std::ostringstream s;
    s << "search_along_normal: origin (" << origin_lps[0] << ", " << origin_lps[1] << ", " << origin_lps[2]
      << "), normal length " << norm(unit_normal) << ", max length " << max_length_mm << " mm";
    throw InvalidInput(s.str());
  }
  const Grid& g = volume.grid;
  const double step = options.step_mm > 0.0 ? options.step_mm : 0.5 * g.min_spacing_mm();
  // March in index space: ijk(t) = o + t * d, linear in t because the grid map is affine.
  const Vec3 o = g.lps_to_index(origin_lps);
  const Vec3 d = g.lps_to_index(origin_lps + unit_normal) - o;
  auto at = [&](double t) { return o + t * d; };

  RayHit hit;
  hit.target_lps = origin_lps;
  double t_prev = 0.0;
  const auto n_steps = static_cast<long>(std::ceil(max_length_mm / step - 1e-9));
  const IntensityWindow range =
      options.skip_bright_mm > 0.0 ? organ_intensity_range(model) : IntensityWindow{0.0, 0.0};
  // Bright-run skipping: from the feature sample s, the run of feature samples must stay >= range.lo, exceed
  // range.hi somewhere, end within skip_bright_mm and be followed by resume_mm of non-feature samples (looked at even
  // beyond the search length). Returns the step index to continue from, or -1.
  auto passable_bright_run = [&](long s) -> long {
    const long max_run = static_cast<long>(std::floor(options.skip_bright_mm / step + 1e-9));
    const long resume = std::max(1L, static_cast<long>(std::ceil(options.resume_mm / step - 1e-9)));
    bool bright = false;
    long r = s;
    for (; r - s <= max_run; ++r) {
      const Vec3 p = at(static_cast<double>(r) * step);
      if (!g.contains_index(p)) return -1;
      if (!is_feature_index(model, volume, p)) break;
      const double v = sample_trilinear(volume, p);
      if (v < range.lo) return -1;
      bright = bright || v > range.hi;
    }
    if (!bright || r - s > max_run) return -1;
    for (long q = r; q < r + resume; ++q)
      if (is_feature_index(model, volume, at(static_cast<double>(q) * step))) return -1;
    return r + resume - 1;
  };
  const long persist = options.persist_voxels > 0.0
                           ? std::max(1L, static_cast<long>(std::ceil(options.persist_voxels * g.min_spacing_mm() / step - 1e-9)))
                           : 0;
  // Step-edge evidence (CorrespondenceOptions::step_edge_sigmas): block means of W samples behind / ahead of s.
  const bool step_edge = options.step_edge_sigmas > 0.0 && model.organ_sigma > 0.0;
  const long W = step_edge ? std::max(1L, static_cast<long>(std::lround(options.step_edge_voxels * g.min_spacing_mm() / step)))
                           : 0;
  const double ref = step_edge ? organ_reference_intensity(model) : 0.0;
  const double bright_hi = step_edge ? organ_intensity_range(model).hi : 0.0;
  const double min_rise = options.step_edge_sigmas * (model.step_noise > 0.0 ? model.step_noise : model.organ_sigma);
  std::vector<double> profile;  // profile[q + W] = value at sample q (q >= -W); NaN = not sampled yet / outside
  auto value_at = [&](long q) {
    const auto k = static_cast<std::size_t>(q + W);
    if (k >= profile.size()) profile.resize(k + 1 + static_cast<std::size_t>(2 * W), std::numeric_limits<double>::quiet_NaN());
    if (std::isnan(profile[k])) {
      const Vec3 p = at(static_cast<double>(q) * step);
      profile[k] = g.contains_index(p) ? sample_trilinear(volume, p) : std::numeric_limits<double>::infinity();
    }
    return profile[k];
  };
  // Mean |value - ref| of samples [a, a + W); +inf when a sample is outside the volume or brighter than the organ.
  auto block_departure = [&](long a) {
    double sum = 0.0;
    for (long q = a; q < a + W; ++q) {
      const double v = value_at(q);
      if (!std::isfinite(v) || v > bright_hi) return std::numeric_limits<double>::infinity();
      sum += v;
    }
    return std::abs(sum / static_cast<double>(W) - ref);
  };
  auto steps_up_at = [&](long s) {
    const double behind = block_departure(s - W);
    if (!std::isfinite(behind)) return false;
    const double a1 = block_departure(s), a2 = block_departure(s + W);
    return std::isfinite(a1) && std::isfinite(a2) && a1 - behind >= min_rise && a2 - behind >= min_rise;
  };

  long first = 1;
  if (is_feature_index(model, volume, o)) {
    // A vertex already inside a passable bright run (it was sent past a vessel) searches on beyond it.
    const long resume_at = options.skip_bright_mm > 0.0 && g.contains_index(o) ? passable_bright_run(0) : -1;
    if (resume_at < 0) {
      hit.outcome = g.contains_index(o) ? RayOutcome::Feature : RayOutcome::Border;
      hit.origin_is_feature = true;
      return hit;
    }
    if (resume_at >= n_steps) return hit;  // passes beyond the search length: solitary
    first = resume_at + 1;
    t_prev = std::min(max_length_mm, static_cast<double>(resume_at) * step);
  }
  for (long s = first; s <= n_steps; ++s) {
    const double t = std::min(max_length_mm, static_cast<double>(s) * step);
    if (!is_feature_index(model, volume, at(t))) {
      if (step_edge && steps_up_at(s)) {  // the step begins between samples s - 1 and s; placed as a window exit
        hit.target_lps = origin_lps + std::max(0.0, (static_cast<double>(s) - 0.5) * step) * unit_normal;
        if (options.edge_refine_voxels > 0.0) hit.target_lps = refine_edge(model, volume, hit.target_lps, unit_normal, options);
        hit.distance_mm = norm(hit.target_lps - origin_lps);
        hit.outcome = RayOutcome::Feature;
        return hit;
      }
      t_prev = t;
      continue;
    }
    if (persist > 0) {  // speckle: the run of feature samples ends within the persistence length
      bool transient = false;
      for (long q = s + 1; q <= s + persist; ++q)
        if (!is_feature_index(model, volume, at(static_cast<double>(q) * step))) {
          transient = true;
          break;
        }
      if (transient) {
        t_prev = t;
        continue;
      }
    }
    if (options.skip_bright_mm > 0.0 && s < n_steps) {
      const long resume_at = passable_bright_run(s);
      if (resume_at > 0) {
        if (resume_at >= n_steps) return hit;  // passes beyond the search length: solitary
        s = resume_at;
        t_prev = std::min(max_length_mm, static_cast<double>(s) * step);
        continue;
      }
    }
    double lo = t_prev, hi = t;  // lo: not a feature, hi: a feature
    for (int b = 0; b < options.bisection_steps; ++b) {
      const double mid = 0.5 * (lo + hi);
      (is_feature_index(model, volume, at(mid)) ? hi : lo) = mid;
    }
    hit.distance_mm = 0.5 * (lo + hi);
    hit.target_lps = origin_lps + hit.distance_mm * unit_normal;
    hit.outcome = g.contains_index(at(hi)) ? RayOutcome::Feature : RayOutcome::Border;
    if (hit.outcome == RayOutcome::Feature && options.edge_refine_voxels > 0.0) {
      hit.target_lps = refine_edge(model, volume, origin_lps + lo * unit_normal, unit_normal, options);
      hit.distance_mm = norm(hit.target_lps - origin_lps);
    }
    return hit;
  }
  return hit;  // solitary
}

double measure_step_noise(const FeatureModel& model, const Volume& volume, const CorrespondenceOptions& options) {
  const Grid& g = volume.grid;
  const double step = options.step_mm > 0.0 ? options.step_mm : 0.5 * g.min_spacing_mm();
  const long W = std::max(1L, static_cast<long>(std::lround(options.step_edge_voxels * g.min_spacing_mm() / step)));
  const double R = model.sphere_radius_mm;
  std::vector<double> diffs;
  constexpr int kDirections = 64;
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (const SeedSphereStats& seed : model.seeds)
    for (int d = 0; d < kDirections; ++d) {
      const double z = 1.0 - 2.0 * (d + 0.5) / kDirections, rxy = std::sqrt(1.0 - z * z);
      const Vec3 dir{rxy * std::cos(golden * d), rxy * std::sin(golden * d), z};
      // samples at t = (q + 0.5) * step for q in [-n, n), all within the sphere
      const long n = static_cast<long>(std::floor(R / step - 0.5));
      if (n < W) continue;
      std::vector<double> v;
      bool inside = true;
      for (long q = -n; q < n && inside; ++q) {
        const Vec3 p = g.lps_to_index(seed.centre_lps + ((static_cast<double>(q) + 0.5) * step) * dir);
        inside = g.contains_index(p);
        if (inside) v.push_back(sample_trilinear(volume, p));
      }
      if (!inside) continue;
      // non-overlapping pairs of adjacent blocks, so the differences are nearly independent
      for (std::size_t a = 0; a + 2 * static_cast<std::size_t>(W) <= v.size(); a += 2 * static_cast<std::size_t>(W)) {
        double behind = 0.0, ahead = 0.0;
        for (long q = 0; q < W; ++q) {
          behind += v[a + static_cast<std::size_t>(q)];
          ahead += v[a + static_cast<std::size_t>(W + q)];
        }
        diffs.push_back((ahead - behind) / static_cast<double>(W));
      }
    }
  if (diffs.size() < 16) return 0.0;
  std::sort(diffs.begin(), diffs.end());
  auto pct = [&](double p) {
    const double x = p * static_cast<double>(diffs.size() - 1);
    const auto i = static_cast<std::size_t>(x);
    const double f = x - static_cast<double>(i);
    return i + 1 < diffs.size() ? diffs[i] * (1 - f) + diffs[i + 1] * f : diffs[i];
  };
  return (pct(0.75) - pct(0.25)) / 1.349;
}

double edge_voxel_mm(const Grid& work_grid, const Vec3& unit_dir, const CorrespondenceOptions& options) {
  double sum = 0.0;
  for (const Vec3& axis : options.acquisition_axes_mm) sum += dot(axis, unit_dir) * dot(axis, unit_dir);
  return std::max(work_grid.min_spacing_mm(), std::sqrt(sum));
}

Vec3 refine_edge(const FeatureModel& model, const Volume& volume, const Vec3& inside_lps, const Vec3& unit_dir,
                 const CorrespondenceOptions& options) {
  const Grid& g = volume.grid;
  const double range_mm = options.edge_refine_voxels * edge_voxel_mm(g, unit_dir, options);
  if (!(range_mm > 0.0)) return inside_lps;
  const Vec3 o = g.lps_to_index(inside_lps);
  const Vec3 d = g.lps_to_index(inside_lps + unit_dir) - o;
  const double step = 0.25 * g.min_spacing_mm();
  const auto n = static_cast<long>(std::ceil(range_mm / step - 1e-9));
  const double in = organ_reference_intensity(model);
  double out = in;
  std::vector<double> profile(static_cast<std::size_t>(n + 1));
  long valid = -1;
  for (long s = 0; s <= n; ++s) {
    const Vec3 p = o + (static_cast<double>(s) * step) * d;
    if (!g.contains_index(p)) break;
    profile[static_cast<std::size_t>(s)] = sample_trilinear(volume, p);
    valid = s;
    if (std::abs(profile[static_cast<std::size_t>(s)] - in) > std::abs(out - in)) out = profile[static_cast<std::size_t>(s)];
  }
  if (valid < 1 || out == in) return inside_lps;
  // Something brighter than the organ within reach (edge_refine_bright off): the hit stays at the window exit.
  if (!options.edge_refine_bright && out > organ_intensity_range(model).hi) return inside_lps;
  const double half = 0.5 * (in + out);
  const double side = in - half;  // the organ side of the half level has (value - half) * side > 0
  for (long s = 0; s <= valid; ++s) {
    if ((profile[static_cast<std::size_t>(s)] - half) * side > 0.0) continue;
    if (s == 0) return inside_lps;  // already beyond the half level
    double lo = static_cast<double>(s - 1) * step, hi = static_cast<double>(s) * step;
    for (int b = 0; b < 6; ++b) {
      const double mid = 0.5 * (lo + hi);
      ((sample_trilinear(volume, o + mid * d) - half) * side > 0.0 ? lo : hi) = mid;
    }
    return inside_lps + (0.5 * (lo + hi)) * unit_dir;
  }
  return inside_lps;
}

std::vector<RayHit> search_all(const FeatureModel& model, const Volume& volume, const std::vector<Vec3>& origins_lps,
                               const std::vector<Vec3>& unit_normals, double max_length_mm,
                               const CorrespondenceOptions& options) {
  if (origins_lps.size() != unit_normals.size())
    throw InvalidInput("search_all: " + std::to_string(origins_lps.size()) + " origins but " +
                       std::to_string(unit_normals.size()) + " normals");
  const std::size_t n = origins_lps.size();
  std::vector<RayHit> hits(n);
  // at least 64 rays a thread; contiguous blocks, so the result does not depend on the thread count
  const int threads = resolve_threads(options.threads, static_cast<std::int64_t>(std::max<std::size_t>(1, n / 64)));
  std::atomic<bool> stop{false};
  run_workers(threads, stop, [&](int w) {
    const std::size_t a = n * static_cast<std::size_t>(w) / static_cast<std::size_t>(threads);
    const std::size_t b = n * static_cast<std::size_t>(w + 1) / static_cast<std::size_t>(threads);
    for (std::size_t i = a; i < b && !stop; ++i)
      hits[i] = search_along_normal(model, volume, origins_lps[i], unit_normals[i], max_length_mm, options);
  });
  return hits;
}

double search_length_mm(const Grid& grid, int iteration, const SearchScheduleOptions& options) {
  if (iteration < 0) throw InvalidInput("search_length_mm: iteration " + std::to_string(iteration) + " < 0");
  const Vec3 e = grid.extent_mm();
  const double l0 = options.initial_rel * std::max({e[0], e[1], e[2]});
  const double floor_mm = options.floor_voxels * grid.min_spacing_mm();
  return std::max(l0 * std::pow(options.decay, iteration), floor_mm);
}

}  // namespace psm
