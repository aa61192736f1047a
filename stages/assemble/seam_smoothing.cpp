// Seam relaxation; see seam_smoothing.h.
#include "stages/assemble/seam_smoothing.h"

#include <algorithm>
#include <set>
#include <string>

#include "pipeline/errors.h"
#include "stages/assemble/mesh_checks.h"

namespace psm {

SeamSmoothingResult smooth_seam(const SurfaceMesh& mesh, const std::vector<std::int32_t>& seam_vertices,
                                const SeamSmoothingOptions& options) {
  if (options.rings < 0 || options.iterations < 0 || !(options.step > 0 && options.step <= 1) ||
      !(options.taubin_mu > -1 && options.taubin_mu <= 0))
    throw InvalidInput("smooth_seam: rings " + std::to_string(options.rings) + ", iterations " +
                       std::to_string(options.iterations) + ", step " + std::to_string(options.step) +
                       ", mu " + std::to_string(options.taubin_mu) +
                       " (need rings, iterations >= 0, step in (0, 1] and mu in (-1, 0])");
  const std::size_t nv = mesh.vertices_lps_mm.size();
  std::vector<std::set<std::int32_t>> nb(nv);
  for (const auto& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) {
      const auto a = t[k], b = t[(k + 1) % 3];
      if (a < 0 || b < 0 || static_cast<std::size_t>(a) >= nv || static_cast<std::size_t>(b) >= nv)
        throw InvalidInput("smooth_seam: index out of range");
      nb[static_cast<std::size_t>(a)].insert(b);
      nb[static_cast<std::size_t>(b)].insert(a);
    }
  std::vector<std::uint8_t> active(nv, 0);
  std::vector<std::int32_t> front;
  for (std::int32_t v : seam_vertices) {
    if (v < 0 || static_cast<std::size_t>(v) >= nv) throw InvalidInput("smooth_seam: seam index out of range");
    if (!active[static_cast<std::size_t>(v)]) active[static_cast<std::size_t>(v)] = 1, front.push_back(v);
  }
  for (int r = 0; r < options.rings; ++r) {
    std::vector<std::int32_t> next;
    for (std::int32_t v : front)
      for (std::int32_t w : nb[static_cast<std::size_t>(v)])
        if (!active[static_cast<std::size_t>(w)]) active[static_cast<std::size_t>(w)] = 1, next.push_back(w);
    front = std::move(next);
  }
  SeamSmoothingResult res;
  res.positions = mesh.vertices_lps_mm;
  res.moved_vertices = std::count(active.begin(), active.end(), std::uint8_t{1});
  double step = options.step;
  for (int it = 0; it < options.iterations; ++it) {
    bool accepted = false;
    for (int attempt = 0; attempt < 4 && !accepted; ++attempt) {
      std::vector<Vec3> trial = res.positions;
      auto umbrella = [&](double factor) {
        const std::vector<Vec3> from = trial;
        for (std::size_t v = 0; v < nv; ++v) {
          if (!active[v] || nb[v].empty()) continue;
          Vec3 c{0, 0, 0};
          for (std::int32_t w : nb[v]) c = c + from[static_cast<std::size_t>(w)];
          c = (1.0 / static_cast<double>(nb[v].size())) * c;
          trial[v] = from[v] + factor * (c - from[v]);
        }
      };
      umbrella(step);
      if (options.taubin_mu < 0) umbrella(options.taubin_mu * step / options.step);
      if (!self_intersects(trial, mesh.triangles)) {
        res.positions = std::move(trial);
        accepted = true;
      } else {
        step *= 0.5;
        ++res.halvings;
      }
    }
    if (!accepted) break;
    ++res.iterations_done;
  }
  for (std::size_t v = 0; v < nv; ++v)
    res.max_move_mm = std::max(res.max_move_mm, norm(res.positions[v] - mesh.vertices_lps_mm[v]));
  return res;
}

}  // namespace psm
