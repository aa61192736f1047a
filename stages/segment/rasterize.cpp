// Scanline rasterisation of closed meshes and point-in-mesh by ray parity; see rasterize.h for the tie-breaking rule.
#include "stages/segment/rasterize.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <string>
#include <utility>

#include "pipeline/errors.h"
#include "pipeline/parallel.h"

namespace psm {
namespace {

using Tri = std::array<std::int32_t, 3>;

//! Side of the point (py, pz) w.r.t. the directed projected edge p -> q in the (y, z) plane. `raw` is the edge function
//! evaluated from the lower-numbered endpoint (so both triangles of an edge compute the same number, negated);
//! `sign` is its sign with zero resolved by perturbing the point to (py + e, pz + e^2); 0 only for an edge that
//! projects to a point.
struct EdgeSide {
  double raw;
  int sign;
};

EdgeSide edge_side(const Vec3& P, std::int32_t ip, const Vec3& Q, std::int32_t iq, double py, double pz) {
  const bool flip = ip > iq;
  const Vec3& U = flip ? Q : P;
  const Vec3& W = flip ? P : Q;
  const double dy = W[1] - U[1], dz = W[2] - U[2];
  const double w = dy * (pz - U[2]) - dz * (py - U[1]);
  // w(p + (e, e^2)) = w - dz * e + dy * e^2.
  const double resolved = w != 0.0 ? w : (dz != 0.0 ? -dz : dy);
  const int s = resolved > 0.0 ? 1 : (resolved < 0.0 ? -1 : 0);
  return flip ? EdgeSide{-w, -s} : EdgeSide{w, s};
}

//! Crossing of the line {(t, py, pz)} with triangle t of X (coordinates: x along the line). Returns false when the
//! (perturbed) line misses it; otherwise x at the crossing and the orientation sign (+1 when the projected triangle is
//! counter-clockwise in (y, z)).
bool line_crossing(const std::vector<Vec3>& X, const Tri& t, double py, double pz, double& x, int& sign) {
  const Vec3 &A = X[t[0]], &B = X[t[1]], &C = X[t[2]];
  const EdgeSide ab = edge_side(A, t[0], B, t[1], py, pz);
  if (ab.sign == 0) return false;
  const EdgeSide bc = edge_side(B, t[1], C, t[2], py, pz);
  if (bc.sign != ab.sign) return false;
  const EdgeSide ca = edge_side(C, t[2], A, t[0], py, pz);
  if (ca.sign != ab.sign) return false;
  const double sum = ab.raw + bc.raw + ca.raw;  // twice the projected area, same sign as ab.sign (or 0 if degenerate)
  // Barycentric weights of B and C are ca.raw / sum and ab.raw / sum; this form is exact for a face of constant x.
  x = sum != 0.0 ? A[0] + (ca.raw * (B[0] - A[0]) + ab.raw * (C[0] - A[0])) / sum : A[0];
  sign = ab.sign;
  return true;
}

void check_mesh(const SurfaceMesh& mesh, const char* fn, std::size_t m) {
  const auto n = static_cast<std::int64_t>(mesh.vertices_lps_mm.size());
  for (std::size_t v = 0; v < mesh.vertices_lps_mm.size(); ++v)
    if (!all_finite(mesh.vertices_lps_mm[v]))
      throw InvalidInput(std::string(fn) + ": mesh " + std::to_string(m) + " vertex " + std::to_string(v) +
                         " is not finite");
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f)
    for (std::int32_t id : mesh.triangles[f])
      if (id < 0 || id >= n)
        throw InvalidInput(std::string(fn) + ": mesh " + std::to_string(m) + " triangle " + std::to_string(f) +
                           " has vertex index " + std::to_string(id) + " outside [0, " + std::to_string(n) + ")");
}

//! A mesh in continuous index coordinates with its triangles bucketed by k slice (CSR).
struct IndexMesh {
  std::vector<Vec3> X;                    //!< vertices as (i, j, k)
  std::vector<std::int64_t> jlo, jhi;     //!< per triangle, clipped row range
  std::vector<std::int64_t> slice_start;  //!< size nk + 1
  std::vector<std::int32_t> slice_tris;
};

std::int64_t clamp64(double v, std::int64_t lo, std::int64_t hi) {
  if (!(v > static_cast<double>(lo))) return lo;
  if (!(v < static_cast<double>(hi))) return hi;
  return static_cast<std::int64_t>(v);
}

IndexMesh to_index_mesh(const SurfaceMesh& mesh, const Grid& grid) {
  IndexMesh im;
  im.X.reserve(mesh.vertices_lps_mm.size());
  for (const Vec3& p : mesh.vertices_lps_mm) im.X.push_back(grid.lps_to_index(p));
  const std::int64_t nj = grid.size[1], nk = grid.size[2];
  const std::size_t F = mesh.triangles.size();
  im.jlo.resize(F);
  im.jhi.resize(F);
  std::vector<std::int64_t> klo(F), khi(F);
  im.slice_start.assign(static_cast<std::size_t>(nk + 1), 0);
  for (std::size_t f = 0; f < F; ++f) {
    const Tri& t = mesh.triangles[f];
    double y0 = im.X[t[0]][1], y1 = y0, z0 = im.X[t[0]][2], z1 = z0;
    for (int c = 1; c < 3; ++c) {
      y0 = std::min(y0, im.X[t[c]][1]);
      y1 = std::max(y1, im.X[t[c]][1]);
      z0 = std::min(z0, im.X[t[c]][2]);
      z1 = std::max(z1, im.X[t[c]][2]);
    }
    // Conservative integer ranges (the edge tests decide exactly); empty when outside the grid.
    im.jlo[f] = clamp64(std::floor(y0), 0, nj);
    im.jhi[f] = clamp64(std::ceil(y1) + 1.0, 0, nj);
    klo[f] = clamp64(std::floor(z0), 0, nk);
    khi[f] = clamp64(std::ceil(z1) + 1.0, 0, nk);
    for (std::int64_t k = klo[f]; k < khi[f]; ++k) ++im.slice_start[static_cast<std::size_t>(k + 1)];
  }
  for (std::int64_t k = 0; k < nk; ++k)
    im.slice_start[static_cast<std::size_t>(k + 1)] += im.slice_start[static_cast<std::size_t>(k)];
  im.slice_tris.resize(static_cast<std::size_t>(im.slice_start.back()));
  std::vector<std::int64_t> fill(im.slice_start.begin(), im.slice_start.end() - 1);
  for (std::size_t f = 0; f < F; ++f)
    for (std::int64_t k = klo[f]; k < khi[f]; ++k)
      im.slice_tris[static_cast<std::size_t>(fill[static_cast<std::size_t>(k)]++)] = static_cast<std::int32_t>(f);
  return im;
}

}  // namespace

Mask rasterize_meshes(const std::vector<SurfaceMesh>& closed_meshes, const Grid& grid,
                      const RasterizeOptions& options) {
  validate_grid(grid, "rasterize_meshes");
  if (!options.labels.empty() && options.labels.size() != closed_meshes.size())
    throw InvalidInput("rasterize_meshes: " + std::to_string(options.labels.size()) + " labels for " +
                       std::to_string(closed_meshes.size()) + " meshes");
  for (std::size_t m = 0; m < options.labels.size(); ++m)
    if (options.labels[m] == 0) throw InvalidInput("rasterize_meshes: label of mesh " + std::to_string(m) + " is 0");
  for (std::size_t m = 0; m < closed_meshes.size(); ++m) check_mesh(closed_meshes[m], "rasterize_meshes", m);

  Mask mask(grid, 0);
  std::vector<IndexMesh> meshes;
  meshes.reserve(closed_meshes.size());
  for (const auto& mesh : closed_meshes) meshes.push_back(to_index_mesh(mesh, grid));

  const std::int64_t ni = grid.size[0], nj = grid.size[1], nk = grid.size[2];
  const int threads = resolve_threads(options.threads, nk);
  std::atomic<bool> stop{false};
  run_workers(threads, stop, [&](int w) {
    struct Crossing {
      double x;
      int sign;
    };
    std::vector<std::vector<Crossing>> rows(static_cast<std::size_t>(nj));
    std::vector<std::int64_t> touched;
    // Interleaved slices balance the load; every slice is computed the same way whatever the thread count.
    for (std::int64_t k = w; k < nk && !stop; k += threads) {
      for (std::size_t m = 0; m < meshes.size(); ++m) {
        const IndexMesh& im = meshes[m];
        const auto& tris = closed_meshes[m].triangles;
        const std::uint8_t label = options.labels.empty() ? std::uint8_t{1} : options.labels[m];
        touched.clear();
        const auto b = static_cast<std::size_t>(im.slice_start[static_cast<std::size_t>(k)]);
        const auto e = static_cast<std::size_t>(im.slice_start[static_cast<std::size_t>(k + 1)]);
        for (std::size_t s = b; s < e; ++s) {
          const std::int32_t f = im.slice_tris[s];
          for (std::int64_t j = im.jlo[f]; j < im.jhi[f]; ++j) {
            double x;
            int sign;
            if (!line_crossing(im.X, tris[f], static_cast<double>(j), static_cast<double>(k), x, sign)) continue;
            auto& row = rows[static_cast<std::size_t>(j)];
            if (row.empty()) touched.push_back(j);
            row.push_back({x, sign});
          }
        }
        std::sort(touched.begin(), touched.end());
        for (std::int64_t j : touched) {
          auto& row = rows[static_cast<std::size_t>(j)];
          std::sort(row.begin(), row.end(),
                    [](const Crossing& a, const Crossing& c) { return a.x < c.x || (a.x == c.x && a.sign < c.sign); });
          // Voxel i sees the crossings with x <= i (point at i + e'), i.e. ceil(x) <= i.
          int state = 0;  // crossing count (EvenOdd) or winding number (NonZero)
          std::int64_t from = 0;
          std::uint8_t* out = &mask.at(0, j, k);
          for (const Crossing& c : row) {
            const std::int64_t to = clamp64(std::ceil(c.x), 0, ni);
            const bool inside = options.fill_rule == FillRule::EvenOdd ? (state & 1) != 0 : state != 0;
            if (inside)
              for (std::int64_t i = from; i < to; ++i)
                if (out[i] == 0) out[i] = label;
            from = std::max(from, to);
            state += options.fill_rule == FillRule::EvenOdd ? 1 : c.sign;
          }
          row.clear();
        }
      }
    }
  });
  return mask;
}

bool point_inside(const SurfaceMesh& mesh, const Vec3& lps) {
  check_mesh(mesh, "point_inside", 0);
  if (!all_finite(lps)) throw InvalidInput("point_inside: the query point is not finite");
  int count = 0;
  for (const Tri& t : mesh.triangles) {
    double x;
    int sign;
    if (line_crossing(mesh.vertices_lps_mm, t, lps[1], lps[2], x, sign) && x <= lps[0]) ++count;
  }
  return (count & 1) != 0;
}

double enclosed_volume_mm3(const SurfaceMesh& mesh) { return enclosed_volume_mm3(mesh.vertices_lps_mm, mesh.triangles); }

double enclosed_volume_mm3(const std::vector<Vec3>& positions, const std::vector<std::array<std::int32_t, 3>>& triangles) {
  if (positions.empty()) return 0.0;
  const Vec3 o = positions.front();  // reference point: better conditioned than the LPS origin
  double v = 0.0;
  for (const Tri& t : triangles) {
    const Vec3 a = positions[t[0]] - o, b = positions[t[1]] - o, c = positions[t[2]] - o;
    v += dot(a, cross(b, c));
  }
  return v / 6.0;
}

}  // namespace psm
