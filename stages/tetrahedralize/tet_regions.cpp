// Closed-surface checks, ray parity and interior region seeds (see tet_regions.h).
#include "stages/tetrahedralize/tet_regions.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <optional>
#include <tuple>
#include <vector>

#include "pipeline/errors.h"
#include "stages/segment/rasterize.h"  // enclosed_volume_mm3
#include "stages/validate/tet_quality.h"

namespace psm {
namespace {

std::string organ_label(const SurfaceMesh& s) { return s.organ.empty() ? std::string("(unnamed organ)") : s.organ; }

struct Hit {
  double t = 0;
};

//! Moller-Trumbore ray / triangle (edges included with a 1e-9 barycentric margin); nullopt when missed.
std::optional<Hit> ray_triangle(const Vec3& o, const Vec3& d, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 e1 = b - a, e2 = c - a;
  const Vec3 p = cross(d, e2);
  const double det = dot(e1, p);
  if (std::abs(det) < 1e-300) return std::nullopt;
  const double inv = 1.0 / det;
  const Vec3 s = o - a;
  const double u = dot(s, p) * inv;
  constexpr double kEps = 1e-9;
  if (u < -kEps || u > 1 + kEps) return std::nullopt;
  const Vec3 q = cross(s, e1);
  const double v = dot(d, q) * inv;
  if (v < -kEps || u + v > 1 + kEps) return std::nullopt;
  const double t = dot(e2, q) * inv;
  return Hit{t};
}

}  // namespace

void check_closed_surface(const SurfaceMesh& s, const std::string& what) {
  const std::string who = what + ": organ " + organ_label(s) + ": ";
  if (s.triangles.size() < 4) throw InvalidInput(who + "needs at least 4 triangles, got " + std::to_string(s.triangles.size()));
  const auto nv = static_cast<std::int64_t>(s.vertices_lps_mm.size());
  for (std::size_t i = 0; i < s.vertices_lps_mm.size(); ++i)
    if (!all_finite(s.vertices_lps_mm[i])) throw InvalidInput(who + "vertex " + std::to_string(i) + " is not finite");
  // Directed edges (from, to, triangle).
  std::vector<std::tuple<std::int32_t, std::int32_t, std::size_t>> edges;
  std::vector<std::array<std::int32_t, 3>> keys;
  edges.reserve(s.triangles.size() * 3);
  for (std::size_t t = 0; t < s.triangles.size(); ++t) {
    const auto& tri = s.triangles[t];
    for (std::int32_t v : tri)
      if (v < 0 || v >= nv)
        throw InvalidInput(who + "triangle " + std::to_string(t) + " has vertex index " + std::to_string(v) +
                           " out of range (" + std::to_string(nv) + " vertices)");
    const Vec3& a = s.vertices_lps_mm[tri[0]];
    if (tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] ||
        norm(cross(s.vertices_lps_mm[tri[1]] - a, s.vertices_lps_mm[tri[2]] - a)) == 0)
      throw InvalidInput(who + "triangle " + std::to_string(t) + " is degenerate (zero area)");
    for (int k = 0; k < 3; ++k) edges.emplace_back(tri[k], tri[(k + 1) % 3], t);
    auto key = tri;
    std::sort(key.begin(), key.end());
    keys.push_back(key);
  }
  std::sort(keys.begin(), keys.end());
  if (auto it = std::adjacent_find(keys.begin(), keys.end()); it != keys.end())
    throw InvalidInput(who + "triangle with vertices " + std::to_string((*it)[0]) + "-" + std::to_string((*it)[1]) +
                       "-" + std::to_string((*it)[2]) + " is given twice");
  // Each undirected edge must appear once in each direction.
  std::vector<std::tuple<std::int32_t, std::int32_t, int>> undirected;  // (lo, hi, +1 if lo->hi else -1)
  undirected.reserve(edges.size());
  for (const auto& [a, b, t] : edges) undirected.emplace_back(std::min(a, b), std::max(a, b), a < b ? 1 : -1);
  std::sort(undirected.begin(), undirected.end());
  std::size_t open = 0, nonmanifold = 0, flipped = 0;
  std::string first_open, first_nonmanifold, first_flipped;
  for (std::size_t i = 0; i < undirected.size();) {
    std::size_t j = i;
    int sum = 0;
    while (j < undirected.size() && std::get<0>(undirected[j]) == std::get<0>(undirected[i]) &&
           std::get<1>(undirected[j]) == std::get<1>(undirected[i]))
      sum += std::get<2>(undirected[j++]);
    const std::string e = std::to_string(std::get<0>(undirected[i])) + "-" + std::to_string(std::get<1>(undirected[i]));
    if (j - i == 1) {
      if (open++ == 0) first_open = e;
    } else if (j - i > 2) {
      if (nonmanifold++ == 0) first_nonmanifold = e;
    } else if (sum != 0) {
      if (flipped++ == 0) first_flipped = e;
    }
    i = j;
  }
  if (open > 0)
    throw InvalidInput(who + "surface is open: " + std::to_string(open) +
                       " boundary edges (used by one triangle), e.g. vertices " + first_open);
  if (nonmanifold > 0)
    throw InvalidInput(who + "surface is not manifold: " + std::to_string(nonmanifold) +
                       " edges used by more than two triangles, e.g. vertices " + first_nonmanifold);
  if (flipped > 0)
    throw InvalidInput(who + "triangles are not consistently oriented: " + std::to_string(flipped) +
                       " edges traversed twice in the same direction, e.g. vertices " + first_flipped);
  const double vol = enclosed_volume_mm3(s);
  if (!(vol > 0))
    throw InvalidInput(who + "enclosed volume is " + std::to_string(vol) +
                       " mm^3: triangles must be counter-clockwise seen from outside");
}

Vec3 interior_point(const SurfaceMesh& s) {
  const auto& X = s.vertices_lps_mm;
  std::vector<double> area(s.triangles.size());
  for (std::size_t t = 0; t < s.triangles.size(); ++t) {
    const auto& k = s.triangles[t];
    area[t] = norm(cross(X[k[1]] - X[k[0]], X[k[2]] - X[k[0]]));
  }
  std::vector<std::size_t> order(s.triangles.size());
  std::iota(order.begin(), order.end(), 0);
  const std::size_t n = std::min<std::size_t>(16, order.size());
  std::partial_sort(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(n), order.end(),
                    [&](std::size_t a, std::size_t b) { return area[a] > area[b]; });
  double best_len = -1;
  Vec3 best{0, 0, 0};
  for (std::size_t i = 0; i < n; ++i) {
    const auto& k = s.triangles[order[i]];
    const Vec3 c = (1.0 / 3.0) * (X[k[0]] + X[k[1]] + X[k[2]]);
    const Vec3 nrm = cross(X[k[1]] - X[k[0]], X[k[2]] - X[k[0]]);
    const Vec3 inward = (-1.0 / norm(nrm)) * nrm;
    double tmin = std::numeric_limits<double>::infinity();
    for (std::size_t t = 0; t < s.triangles.size(); ++t) {
      if (t == order[i]) continue;
      const auto& q = s.triangles[t];
      const auto h = ray_triangle(c, inward, X[q[0]], X[q[1]], X[q[2]]);
      if (h && h->t > 0) tmin = std::min(tmin, h->t);
    }
    if (!std::isfinite(tmin) || tmin <= best_len) continue;
    const Vec3 cand = c + (0.5 * tmin) * inward;
    if (point_inside(s, cand)) {
      best_len = tmin;
      best = cand;
    }
  }
  if (best_len < 0)
    throw InvalidInput("tetrahedralize: organ " + organ_label(s) +
                       ": found no interior point (is the surface closed and outward-oriented?)");
  return best;
}

}  // namespace psm
