// Seam relaxation; see seam_smoothing.h.
#include "stages/assemble/seam_smoothing.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "pipeline/errors.h"
#include "stages/assemble/mesh_checks.h"
#include "stages/validate/surface_intersections.h"
#include "stages/validate/surface_topology.h"

namespace psm {
namespace {

double smallest_angle_deg(const std::vector<Vec3>& p, const std::array<std::int32_t, 3>& t) {
  double best = 180.0;
  for (int k = 0; k < 3; ++k) {
    const Vec3& a = p[static_cast<std::size_t>(t[k])];
    const Vec3 u = p[static_cast<std::size_t>(t[(k + 1) % 3])] - a, w = p[static_cast<std::size_t>(t[(k + 2) % 3])] - a;
    const double nu = norm(u), nw = norm(w);
    if (!(nu > 0 && nw > 0)) return 0.0;
    best = std::min(best, std::acos(std::clamp(dot(u, w) / (nu * nw), -1.0, 1.0)) * 180.0 / M_PI);
  }
  return best;
}

//! Each vertex's edge neighbours, ascending. \throw psm::InvalidInput on an index out of range.
std::vector<std::vector<std::int32_t>> vertex_neighbours(const SurfaceMesh& mesh, const char* fn) {
  const std::size_t nv = mesh.vertices_lps_mm.size();
  std::vector<std::vector<std::int32_t>> nb(nv);
  for (const auto& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) {
      const auto a = t[k], b = t[(k + 1) % 3];
      if (a < 0 || b < 0 || static_cast<std::size_t>(a) >= nv || static_cast<std::size_t>(b) >= nv)
        throw InvalidInput(std::string(fn) + ": index out of range");
      nb[static_cast<std::size_t>(a)].push_back(b);
      nb[static_cast<std::size_t>(b)].push_back(a);
    }
  for (auto& n : nb) std::sort(n.begin(), n.end()), n.erase(std::unique(n.begin(), n.end()), n.end());
  return nb;
}

//! Flags the vertices up to `rings` edge rings beyond `front` (flagged already) in `active`; `front` is consumed.
void grow_by_rings(const std::vector<std::vector<std::int32_t>>& nb, int rings, std::vector<std::uint8_t>& active,
                   std::vector<std::int32_t>& front) {
  for (int r = 0; r < rings; ++r) {
    std::vector<std::int32_t> next;
    for (std::int32_t v : front)
      for (std::int32_t w : nb[static_cast<std::size_t>(v)])
        if (!active[static_cast<std::size_t>(w)]) active[static_cast<std::size_t>(w)] = 1, next.push_back(w);
    front = std::move(next);
  }
}

}  // namespace

SeamSmoothingResult smooth_seam(const SurfaceMesh& mesh, const std::vector<std::int32_t>& seam_vertices,
                                const SeamSmoothingOptions& options) {
  if (options.rings < 0 || options.iterations < 0 || !(options.step > 0 && options.step <= 1) ||
      !(options.taubin_mu > -1 && options.taubin_mu <= 0))
    throw InvalidInput("smooth_seam: rings " + std::to_string(options.rings) + ", iterations " +
                       std::to_string(options.iterations) + ", step " + std::to_string(options.step) +
                       ", mu " + std::to_string(options.taubin_mu) +
                       " (need rings, iterations >= 0, step in (0, 1] and mu in (-1, 0])");
  const std::size_t nv = mesh.vertices_lps_mm.size();
  const std::vector<std::vector<std::int32_t>> nb = vertex_neighbours(mesh, "smooth_seam");
  std::vector<std::uint8_t> active(nv, 0);
  std::vector<std::int32_t> front;
  for (std::int32_t v : seam_vertices) {
    if (v < 0 || static_cast<std::size_t>(v) >= nv) throw InvalidInput("smooth_seam: seam index out of range");
    if (!active[static_cast<std::size_t>(v)]) active[static_cast<std::size_t>(v)] = 1, front.push_back(v);
  }
  grow_by_rings(nb, options.rings, active, front);
  // Faces touching a moving vertex, and their bound: min(min_angle_deg, their smallest angle now).
  std::vector<std::size_t> watched;
  std::vector<double> bound;
  if (options.min_angle_deg > 0)
    for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
      const auto& t = mesh.triangles[f];
      if (!active[static_cast<std::size_t>(t[0])] && !active[static_cast<std::size_t>(t[1])] &&
          !active[static_cast<std::size_t>(t[2])])
        continue;
      watched.push_back(f);
      bound.push_back(std::min(options.min_angle_deg, smallest_angle_deg(mesh.vertices_lps_mm, t)));
    }
  // Sets the vertices of faces the step would thin back to `from` (a few passes, since a vertex set back changes
  // its other faces); true when some face is still too thin.
  auto set_back_thin = [&](std::vector<Vec3>& p, const std::vector<Vec3>& from) {
    for (int pass = 0; pass < 4; ++pass) {
      bool any = false;
      for (std::size_t i = 0; i < watched.size(); ++i) {
        const auto& t = mesh.triangles[watched[i]];
        if (smallest_angle_deg(p, t) >= bound[i]) continue;
        any = true;
        for (std::int32_t v : t) p[static_cast<std::size_t>(v)] = from[static_cast<std::size_t>(v)];
      }
      if (!any) return false;
    }
    for (std::size_t i = 0; i < watched.size(); ++i)
      if (smallest_angle_deg(p, mesh.triangles[watched[i]]) < bound[i]) return true;
    return false;
  };
  SeamSmoothingResult res;
  res.positions = mesh.vertices_lps_mm;
  res.moved_vertices = std::count(active.begin(), active.end(), std::uint8_t{1});
  // From an intersection-free start every accepted step keeps the surface intersection-free, so a step need only be
  // checked where it moved faces; a start that self-intersects is checked whole every step (as its verdict is).
  const bool clean_start = options.iterations == 0 || !self_intersects(res.positions, mesh.triangles);
  // The candidates are collected again when a vertex has moved more than the seam's median edge since.
  MovedFaceCheck check(mesh.triangles, active,
                       median_or(face_edge_lengths_mm(mesh.vertices_lps_mm, mesh.triangles, active), 0.0));
  auto crosses = [&](const std::vector<Vec3>& trial) {
    return clean_start ? check.intersects(trial) : self_intersects(trial, mesh.triangles);
  };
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
      if (!set_back_thin(trial, res.positions) && !crosses(trial)) {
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

UntangleResult untangle_surface(const SurfaceMesh& mesh, const UntangleOptions& options) {
  if (options.rings < 0 || options.max_rings < options.rings || options.iterations < 0 ||
      !(options.step > 0 && options.step <= 1))
    throw InvalidInput("untangle_surface: rings " + std::to_string(options.rings) + ", max_rings " +
                       std::to_string(options.max_rings) + ", iterations " + std::to_string(options.iterations) +
                       ", step " + std::to_string(options.step) +
                       " (need 0 <= rings <= max_rings, iterations >= 0, step in (0, 1])");
  const std::size_t nv = mesh.vertices_lps_mm.size();
  const std::vector<std::vector<std::int32_t>> nb = vertex_neighbours(mesh, "untangle_surface");
  const SurfaceTopology topo = analyze_topology(mesh);
  SurfaceMesh work = mesh;
  auto pairs_of = [&](const std::vector<Vec3>& p) {
    work.vertices_lps_mm = p;
    return find_surface_self_intersections(work, topo).pairs;
  };
  UntangleResult res;
  res.positions = mesh.vertices_lps_mm;
  std::vector<std::pair<std::int32_t, std::int32_t>> pairs = pairs_of(res.positions);
  res.pairs_before = res.pairs_after = static_cast<std::int64_t>(pairs.size());
  int rings = options.rings;
  std::vector<std::uint8_t> active(nv);
  for (int it = 0; it < options.iterations && !pairs.empty(); ++it) {
    std::fill(active.begin(), active.end(), 0);
    std::vector<std::int32_t> front;
    for (const auto& [a, b] : pairs)
      for (std::int32_t f : {a, b})
        for (std::int32_t v : mesh.triangles[static_cast<std::size_t>(f)])
          if (!active[static_cast<std::size_t>(v)]) active[static_cast<std::size_t>(v)] = 1, front.push_back(v);
    grow_by_rings(nb, rings, active, front);
    std::vector<Vec3> trial = res.positions;
    for (std::size_t v = 0; v < nv; ++v) {
      if (!active[v] || nb[v].empty()) continue;
      Vec3 c{0, 0, 0};
      for (std::int32_t w : nb[v]) c = c + res.positions[static_cast<std::size_t>(w)];
      c = (1.0 / static_cast<double>(nb[v].size())) * c;
      trial[v] = res.positions[v] + options.step * (c - res.positions[v]);
    }
    std::vector<std::pair<std::int32_t, std::int32_t>> next = pairs_of(trial);
    if (next.size() <= pairs.size()) {
      if (next.size() == pairs.size()) rings = std::min(rings + 1, options.max_rings);
      res.positions = std::move(trial);
      pairs = std::move(next);
      ++res.iterations_done;
    } else {
      if (rings == options.max_rings) break;
      rings = std::min(rings + 1, options.max_rings);
    }
  }
  res.pairs_after = static_cast<std::int64_t>(pairs.size());
  for (std::size_t v = 0; v < nv; ++v)
    res.max_move_mm = std::max(res.max_move_mm, norm(res.positions[v] - mesh.vertices_lps_mm[v]));
  return res;
}

}  // namespace psm
