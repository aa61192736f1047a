// Correspondence search along vertex normals (METHOD.md §3 step 1) and the search-length schedule.
#include "stages/segment/correspondence.h"

#include <algorithm>
#include <cmath>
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
  if (is_feature_index(model, volume, o)) {
    hit.outcome = g.contains_index(o) ? RayOutcome::Feature : RayOutcome::Border;
    hit.origin_is_feature = true;
    return hit;
  }
  double t_prev = 0.0;
  const auto n_steps = static_cast<long>(std::ceil(max_length_mm / step - 1e-9));
  for (long s = 1; s <= n_steps; ++s) {
    const double t = std::min(max_length_mm, static_cast<double>(s) * step);
    if (!is_feature_index(model, volume, at(t))) {
      t_prev = t;
      continue;
    }
    double lo = t_prev, hi = t;  // lo: not a feature, hi: a feature
    for (int b = 0; b < options.bisection_steps; ++b) {
      const double mid = 0.5 * (lo + hi);
      (is_feature_index(model, volume, at(mid)) ? hi : lo) = mid;
    }
    hit.distance_mm = 0.5 * (lo + hi);
    hit.target_lps = origin_lps + hit.distance_mm * unit_normal;
    hit.outcome = g.contains_index(at(hi)) ? RayOutcome::Feature : RayOutcome::Border;
    return hit;
  }
  return hit;  // solitary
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
