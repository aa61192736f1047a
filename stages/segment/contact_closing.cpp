#include "stages/segment/contact_closing.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <string>
#include <tuple>
#include <unordered_map>

#include "pipeline/errors.h"
#include "pipeline/parallel.h"

namespace psm {

Vec3 closest_point_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0.0 && d2 <= 0.0) return a;
  const Vec3 bp = p - b;
  const double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0.0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) return a + (d1 / (d1 - d3)) * ab;
  const Vec3 cp = p - c;
  const double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0.0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) return a + (d2 / (d2 - d6)) * ac;
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) return b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b);
  const double denom = 1.0 / (va + vb + vc);
  return a + (vb * denom) * ab + (vc * denom) * ac;
}

namespace {

//! Vertex -> incident faces (CSR).
struct Incidence {
  std::vector<std::int32_t> start, faces;
};

Incidence incidence(std::span<const std::array<std::int32_t, 3>> triangles, std::size_t vertex_count) {
  Incidence inc;
  inc.start.assign(vertex_count + 1, 0);
  for (const auto& t : triangles)
    for (const std::int32_t v : t) ++inc.start[static_cast<std::size_t>(v) + 1];
  for (std::size_t i = 0; i < vertex_count; ++i) inc.start[i + 1] += inc.start[i];
  inc.faces.resize(static_cast<std::size_t>(inc.start.back()));
  std::vector<std::int32_t> fill(inc.start.begin(), inc.start.end() - 1);
  for (std::size_t f = 0; f < triangles.size(); ++f)
    for (const std::int32_t v : triangles[f])
      inc.faces[static_cast<std::size_t>(fill[static_cast<std::size_t>(v)]++)] = static_cast<std::int32_t>(f);
  return inc;
}

struct Entry {
  std::int32_t mesh, vertex;
};

//! Vertices of the meshes in a uniform hash grid, entries sorted by cell (then mesh, vertex).
class VertexGrid {
 public:
  VertexGrid(const std::vector<ClosingMesh>& meshes, const std::vector<std::uint8_t>& include, double cell_mm)
      : cell_(cell_mm) {
    std::vector<std::pair<std::uint64_t, Entry>> all;
    for (std::size_t m = 0; m < meshes.size(); ++m) {
      if (!include[m]) continue;
      for (std::size_t i = 0; i < meshes[m].positions_lps_mm.size(); ++i)
        all.push_back({key(cell_of(meshes[m].positions_lps_mm[i])),
                       {static_cast<std::int32_t>(m), static_cast<std::int32_t>(i)}});
    }
    std::sort(all.begin(), all.end(), [](const auto& a, const auto& b) {
      return std::tie(a.first, a.second.mesh, a.second.vertex) < std::tie(b.first, b.second.mesh, b.second.vertex);
    });
    entries_.reserve(all.size());
    for (std::size_t k = 0; k < all.size(); ++k) {
      if (k == 0 || all[k].first != all[k - 1].first) ranges_[all[k].first] = {k, k};
      ranges_[all[k].first].second = k + 1;
      entries_.push_back(all[k].second);
    }
  }

  Index3 cell_of(const Vec3& p) const {
    return {static_cast<std::int64_t>(std::floor(p[0] / cell_)), static_cast<std::int64_t>(std::floor(p[1] / cell_)),
            static_cast<std::int64_t>(std::floor(p[2] / cell_))};
  }
  static std::uint64_t key(const Index3& c) {
    constexpr std::int64_t off = 1 << 20;  // cells of >= 0.01 mm cover +-10 km... far beyond any exam
    return (static_cast<std::uint64_t>(c[0] + off) << 42) | (static_cast<std::uint64_t>(c[1] + off) << 21) |
           static_cast<std::uint64_t>(c[2] + off);
  }
  //! Calls fn(entry) for each entry in cell c.
  template <class Fn>
  void for_cell(const Index3& c, const Fn& fn) const {
    const auto it = ranges_.find(key(c));
    if (it == ranges_.end()) return;
    for (std::size_t k = it->second.first; k < it->second.second; ++k) fn(entries_[k]);
  }
  double cell_mm() const { return cell_; }

 private:
  double cell_;
  std::vector<Entry> entries_;
  std::unordered_map<std::uint64_t, std::pair<std::size_t, std::size_t>> ranges_;
};

void validate(const std::vector<ClosingMesh>& meshes) {
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    const ClosingMesh& mesh = meshes[m];
    if (mesh.is_static.size() != mesh.positions_lps_mm.size())
      throw InvalidInput("contact closing: mesh " + std::to_string(m) + " has " +
                         std::to_string(mesh.positions_lps_mm.size()) + " positions but " +
                         std::to_string(mesh.is_static.size()) + " static flags");
    for (const auto& t : mesh.triangles)
      for (const std::int32_t v : t)
        if (v < 0 || static_cast<std::size_t>(v) >= mesh.positions_lps_mm.size())
          throw InvalidInput("contact closing: mesh " + std::to_string(m) + " has a triangle index " +
                             std::to_string(v) + " out of range");
    for (const Vec3& p : mesh.positions_lps_mm)
      if (!all_finite(p))
        throw InvalidInput("contact closing: mesh " + std::to_string(m) + " has a non-finite position");
  }
}

}  // namespace

std::vector<std::vector<NearestOnOther>> nearest_on_other_meshes(const std::vector<ClosingMesh>& meshes,
                                                                 double reach_mm, bool statics_only, int threads) {
  validate(meshes);
  if (!(reach_mm > 0.0) || !std::isfinite(reach_mm))
    throw InvalidInput("contact closing: reach_mm must be > 0, got " + std::to_string(reach_mm));
  std::vector<std::vector<NearestOnOther>> out(meshes.size());
  for (std::size_t m = 0; m < meshes.size(); ++m) out[m].resize(meshes[m].positions_lps_mm.size());

  // Meshes whose organ has another mesh; their (static) vertices are the queries.
  std::unordered_map<std::int32_t, int> per_organ;
  for (const ClosingMesh& m : meshes) ++per_organ[m.organ];
  std::vector<std::uint8_t> include(meshes.size(), 0);
  std::vector<Entry> queries;
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    if (per_organ[meshes[m].organ] < 2) continue;
    include[m] = 1;
    for (std::size_t i = 0; i < meshes[m].positions_lps_mm.size(); ++i)
      if (!statics_only || meshes[m].is_static[i])
        queries.push_back({static_cast<std::int32_t>(m), static_cast<std::int32_t>(i)});
  }
  if (queries.empty()) return out;

  std::vector<Incidence> inc(meshes.size());
  for (std::size_t m = 0; m < meshes.size(); ++m)
    if (include[m]) {
      // Meshes sharing one triangle list (the segment stage's quad-spheres) share the incidence.
      std::size_t same = m;
      for (std::size_t k = 0; k < m; ++k)
        if (include[k] && meshes[k].triangles.data() == meshes[m].triangles.data() &&
            meshes[k].triangles.size() == meshes[m].triangles.size() &&
            meshes[k].positions_lps_mm.size() == meshes[m].positions_lps_mm.size()) {
          same = k;
          break;
        }
      inc[m] = same == m ? incidence(meshes[m].triangles, meshes[m].positions_lps_mm.size()) : inc[same];
    }

  const int rings = 3;
  const VertexGrid grid(meshes, include, reach_mm / rings);
  constexpr std::size_t kChunk = 256;
  const std::size_t chunks = (queries.size() + kChunk - 1) / kChunk;
  std::atomic<std::size_t> next{0};
  std::atomic<bool> stop{false};
  run_workers(resolve_threads(threads, static_cast<std::int64_t>(chunks)), stop, [&](int) {
    for (std::size_t c = next++; c < chunks && !stop; c = next++)
      for (std::size_t q = c * kChunk; q < std::min(queries.size(), (c + 1) * kChunk); ++q) {
        const ClosingMesh& self = meshes[static_cast<std::size_t>(queries[q].mesh)];
        const Vec3 p = self.positions_lps_mm[static_cast<std::size_t>(queries[q].vertex)];
        const Index3 home = grid.cell_of(p);
        double best2 = reach_mm * reach_mm;
        Entry best{-1, -1};
        for (int r = 0; r <= rings; ++r) {
          for (std::int64_t dx = -r; dx <= r; ++dx)
            for (std::int64_t dy = -r; dy <= r; ++dy)
              for (std::int64_t dz = -r; dz <= r; ++dz) {
                if (std::max({std::abs(dx), std::abs(dy), std::abs(dz)}) != r) continue;
                grid.for_cell({home[0] + dx, home[1] + dy, home[2] + dz}, [&](const Entry& e) {
                  if (e.mesh == queries[q].mesh || meshes[static_cast<std::size_t>(e.mesh)].organ != self.organ) return;
                  const Vec3 d =
                      meshes[static_cast<std::size_t>(e.mesh)].positions_lps_mm[static_cast<std::size_t>(e.vertex)] - p;
                  const double d2 = dot(d, d);
                  if (d2 < best2 || (d2 == best2 && std::tie(e.mesh, e.vertex) < std::tie(best.mesh, best.vertex))) {
                    best2 = d2;
                    best = e;
                  }
                });
              }
          // Cells of the next ring are more than r cells away along some axis.
          const double covered = static_cast<double>(r) * grid.cell_mm();
          if (best.mesh >= 0 && best2 <= covered * covered) break;
        }
        if (best.mesh < 0) continue;
        const ClosingMesh& other = meshes[static_cast<std::size_t>(best.mesh)];
        const Incidence& in = inc[static_cast<std::size_t>(best.mesh)];
        NearestOnOther& n = out[static_cast<std::size_t>(queries[q].mesh)][static_cast<std::size_t>(queries[q].vertex)];
        double near2 = std::numeric_limits<double>::infinity();
        for (std::int32_t k = in.start[static_cast<std::size_t>(best.vertex)];
             k < in.start[static_cast<std::size_t>(best.vertex) + 1]; ++k) {
          const auto& t = other.triangles[static_cast<std::size_t>(in.faces[static_cast<std::size_t>(k)])];
          const Vec3 y = closest_point_on_triangle(p, other.positions_lps_mm[static_cast<std::size_t>(t[0])],
                                                   other.positions_lps_mm[static_cast<std::size_t>(t[1])],
                                                   other.positions_lps_mm[static_cast<std::size_t>(t[2])]);
          const double d2 = dot(y - p, y - p);
          if (d2 < near2) {
            near2 = d2;
            n.point_lps_mm = y;
          }
        }
        n.distance_mm = std::sqrt(near2);
        n.mesh = best.mesh;
      }
  });
  return out;
}

ContactClosingResult close_contact_gaps(const std::vector<ClosingMesh>& meshes, const ContactClosingOptions& options) {
  if (!(options.gap_mm >= 0.0) || !std::isfinite(options.gap_mm))
    throw InvalidInput("contact closing: gap_mm must be >= 0, got " + std::to_string(options.gap_mm));
  if (!(options.share > 0.0 && options.share <= 0.5))
    throw InvalidInput("contact closing: share must be in (0, 0.5], got " + std::to_string(options.share));
  if (!(options.max_step_mm > 0.0) || !std::isfinite(options.max_step_mm))
    throw InvalidInput("contact closing: max_step_mm must be > 0, got " + std::to_string(options.max_step_mm));
  const auto nearest = nearest_on_other_meshes(meshes, options.reach_mm, true, options.threads);
  ContactClosingResult result;
  result.moves.resize(meshes.size());
  double gap_sum = 0.0;
  std::int64_t within = 0;
  for (std::size_t m = 0; m < meshes.size(); ++m)
    for (std::size_t i = 0; i < meshes[m].is_static.size(); ++i) {
      if (!meshes[m].is_static[i]) continue;
      ++result.static_vertices;
      const NearestOnOther& n = nearest[m][i];
      if (n.mesh < 0) {
        ++result.out_of_reach;
        continue;
      }
      ++within;
      gap_sum += n.distance_mm;
      const double move = std::min(options.max_step_mm, options.share * (n.distance_mm - options.gap_mm));
      if (!(move > 0.0)) continue;
      const Vec3& p = meshes[m].positions_lps_mm[i];
      result.moves[m].push_back({static_cast<std::int32_t>(i), p + (move / n.distance_mm) * (n.point_lps_mm - p)});
      ++result.moved;
    }
  if (within > 0) result.mean_gap_mm = gap_sum / static_cast<double>(within);
  return result;
}

}  // namespace psm
