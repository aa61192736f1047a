// Surface from the union mask; see mask_surface.h. CGAL Mesh_3 meshes the 0.5 level of the blurred mask as an implicit
// domain (negative inside); only the boundary facets are kept.
#include "stages/assemble/mask_surface.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Labeled_mesh_domain_3.h>
#include <CGAL/Mesh_complex_3_in_triangulation_3.h>
#include <CGAL/Mesh_criteria_3.h>
#include <CGAL/Mesh_triangulation_3.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/facets_in_complex_3_to_triangle_mesh.h>
#include <CGAL/make_mesh_3.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <functional>
#include <limits>
#include <numeric>

#include "pipeline/errors.h"
#include "pipeline/parallel.h"
#include "pipeline/volume.h"
#include "stages/assemble/contact_bridges.h"
#include "stages/evaluate/metrics.h"
#include "stages/segment/organ_mask.h"
#include "stages/segment/rasterize.h"

namespace psm {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Domain = CGAL::Labeled_mesh_domain_3<K>;
using Tr = CGAL::Mesh_triangulation_3<Domain, CGAL::Default, CGAL::Sequential_tag>::type;
using C3t3 = CGAL::Mesh_complex_3_in_triangulation_3<Tr>;
using Criteria = CGAL::Mesh_criteria_3<Tr>;

//! Separable Gaussian blur in place (sigma in voxels, kernel to 3 sigma, clamped borders). Each voxel's sum runs over
//! the kernel in one order, in double, whatever the axis or thread count; the strided axes are summed a whole row of
//! i at a time (cache lines, not single floats), and the rows are shared among the workers.
void blur(Volume& v, double sigma) {
  if (!(sigma > 0.0)) return;
  const int r = std::max(1, static_cast<int>(std::ceil(3.0 * sigma)));
  std::vector<double> w(2 * r + 1);
  for (int d = -r; d <= r; ++d) w[d + r] = std::exp(-0.5 * d * d / (sigma * sigma));
  const double total = std::accumulate(w.begin(), w.end(), 0.0);
  for (double& x : w) x /= total;
  const Index3 n = v.grid.size;
  const std::int64_t nx = n[0], ny = n[1], nz = n[2];
  if (nx == 0 || ny == 0 || nz == 0) return;
  float* data = v.voxels.data();
  auto clamp = [](std::int64_t s, std::int64_t len) { return std::clamp<std::int64_t>(s, 0, len - 1); };
  // Sums the lines src[clamp(s + d) * pitch + i], i < count, into dst[s * pitch + i] for s < len.
  auto sum_lines = [&](const float* src, float* dst, std::int64_t len, std::int64_t pitch, std::int64_t count,
                       std::vector<double>& acc) {
    acc.resize(static_cast<std::size_t>(count));
    for (std::int64_t s = 0; s < len; ++s) {
      std::fill(acc.begin(), acc.end(), 0.0);
      for (int d = -r; d <= r; ++d) {
        const float* line = src + clamp(s + d, len) * pitch;
        const double wd = w[d + r];
        for (std::int64_t i = 0; i < count; ++i) acc[static_cast<std::size_t>(i)] += wd * line[i];
      }
      float* out = dst + s * pitch;
      for (std::int64_t i = 0; i < count; ++i) out[i] = static_cast<float>(acc[static_cast<std::size_t>(i)]);
    }
  };
  std::atomic<bool> stop{false};
  // Along i: one row at a time, copied first.
  const int t0 = resolve_threads(0, nz);
  run_workers(t0, stop, [&](int t) {
    std::vector<float> line(static_cast<std::size_t>(nx));
    for (std::int64_t k = nz * t / t0; k < nz * (t + 1) / t0; ++k)
      for (std::int64_t j = 0; j < ny; ++j) {
        float* row = data + (k * ny + j) * nx;
        std::copy(row, row + nx, line.begin());
        for (std::int64_t s = 0; s < nx; ++s) {
          double acc = 0.0;
          for (int d = -r; d <= r; ++d) acc += w[d + r] * line[static_cast<std::size_t>(clamp(s + d, nx))];
          row[s] = static_cast<float>(acc);
        }
      }
  });
  // Along j: each slice k copied, then summed row by row.
  run_workers(t0, stop, [&](int t) {
    std::vector<float> slice(static_cast<std::size_t>(nx * ny));
    std::vector<double> acc;
    for (std::int64_t k = nz * t / t0; k < nz * (t + 1) / t0; ++k) {
      float* plane = data + k * ny * nx;
      std::copy(plane, plane + nx * ny, slice.begin());
      sum_lines(slice.data(), plane, ny, nx, nx, acc);
    }
  });
  // Along k: each (i, k) plane at one j gathered, then summed row by row.
  const int t2 = resolve_threads(0, ny);
  run_workers(t2, stop, [&](int t) {
    std::vector<float> plane(static_cast<std::size_t>(nx * nz)), out(plane.size());
    std::vector<double> acc;
    for (std::int64_t j = ny * t / t2; j < ny * (t + 1) / t2; ++j) {
      for (std::int64_t k = 0; k < nz; ++k) std::copy_n(data + (k * ny + j) * nx, nx, plane.data() + k * nx);
      sum_lines(plane.data(), out.data(), nz, nx, nx, acc);
      for (std::int64_t k = 0; k < nz; ++k) std::copy_n(out.data() + k * nx, nx, data + (k * ny + j) * nx);
    }
  });
}

}  // namespace

//! Working memory of the closed fields, kept in the union-mask cache between the closings and calls of one organ:
//! fresh grids per closing were paged in anew each time (MR05's liver, 79 M voxels: a quarter of the stage's time).
struct UnionMaskCache::Scratch {
  VoxelScratch voxels;
  //! the closed mask (then its level); the unclosed one with its cavities filled (thinning), then the thinned mask
  Mask mask, keep;
  Volume field, best_field;
};

namespace {

using ClosingScratch = UnionMaskCache::Scratch;

//! Keeps the face-connected component with the largest |enclosed volume|; returns the number dropped.
std::int64_t keep_largest_component(SurfaceMesh& m) {
  const auto nf = m.triangles.size();
  std::vector<std::int32_t> parent(m.vertices_lps_mm.size());
  std::iota(parent.begin(), parent.end(), 0);
  std::function<std::int32_t(std::int32_t)> find = [&](std::int32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (const auto& t : m.triangles) {
    parent[find(t[1])] = find(t[0]);
    parent[find(t[2])] = find(t[0]);
  }
  std::vector<double> volume(m.vertices_lps_mm.size(), 0.0);
  for (const auto& t : m.triangles) {
    const Vec3 &a = m.vertices_lps_mm[t[0]], &b = m.vertices_lps_mm[t[1]], &c = m.vertices_lps_mm[t[2]];
    volume[find(t[0])] += dot(a, cross(b, c)) / 6.0;
  }
  std::int32_t best = -1;
  std::int64_t roots = 0;
  for (std::size_t v = 0; v < parent.size(); ++v)
    if (find(static_cast<std::int32_t>(v)) == static_cast<std::int32_t>(v)) {
      ++roots;
      if (best < 0 || std::abs(volume[v]) > std::abs(volume[best])) best = static_cast<std::int32_t>(v);
    }
  SurfaceMesh out{m.organ, {}, {}};
  std::vector<std::int32_t> remap(m.vertices_lps_mm.size(), -1);
  for (std::size_t f = 0; f < nf; ++f) {
    auto t = m.triangles[f];
    if (find(t[0]) != best) continue;
    for (auto& i : t) {
      if (remap[i] < 0) {
        remap[i] = static_cast<std::int32_t>(out.vertices_lps_mm.size());
        out.vertices_lps_mm.push_back(m.vertices_lps_mm[i]);
      }
      i = remap[i];
    }
    out.triangles.push_back(t);
  }
  m = std::move(out);
  return std::max<std::int64_t>(0, roots - 1);
}

//! `f` (its storage reused) = `m` blurred; `m` becomes the voxels of its 0.5 level with their cavities filled, and f is
//! set to 1 in those (the blur can seal a narrow pocket into a cavity, which the Euler count would take for a handle
//! less, and the mesher would mesh as an inner wall).
void blur_to_level(Mask& m, const MaskSurfaceOptions& o, VoxelScratch& scratch, Volume& f) {
  f.grid = m.grid;
  f.voxels.resize(m.voxels.size());
  for (std::size_t i = 0; i < f.voxels.size(); ++i) f.voxels[i] = m.voxels[i] ? 1.0f : 0.0f;
  blur(f, o.blur_sigma_voxels);
  for (std::size_t i = 0; i < f.voxels.size(); ++i) m.voxels[i] = f.voxels[i] >= 0.5f ? 1 : 0;
  close_and_fill(m, 0.0, nullptr, scratch);
  for (std::size_t i = 0; i < f.voxels.size(); ++i)
    if (m.voxels[i] && f.voxels[i] < 0.5f) f.voxels[i] = 1.0f;
}

//! The field whose 0.5 level is meshed, into `field` (its storage reused): `in` closed by closing_mm (levels: its
//! dilations, when the caller has them) with cavities filled, then blurred; sets result.prescreen_genus (the screen of
//! its level), level_voxels and thinned. With thin (and thin_grow_voxels >= 0) the closing's fill is first thinned back
//! to `in` (thin_closing_fill: only the sheets that close tunnels stay, grown by thin_grow_voxels); the whole closing
//! is taken when the blurred thinned field keeps more handles by the screen (the blur can merge across the slits the
//! thinning opens again).
void closed_field(const Mask& in, const MaskSurfaceOptions& o, double closing_mm, const DilationLevels* levels,
                  ClosingScratch& scratch, Volume& field, MaskSurfaceResult& result, bool thin = false) {
  Mask& mask = scratch.mask;
  auto close = [&] {
    mask.grid = in.grid;
    mask.voxels.assign(in.voxels.begin(), in.voxels.end());
    close_and_fill(mask, closing_mm, levels, scratch.voxels);
  };
  auto screen = [&] {
    blur_to_level(mask, o, scratch.voxels, field);
    result.prescreen_genus = voxel_genus(mask, 26, scratch.voxels.seen);
    std::int64_t level_voxels = 0;
    for (const auto v : mask.voxels) level_voxels += v != 0;
    result.level_voxels = level_voxels;
  };
  close();
  result.thinned = false;
  if (thin && o.thin_grow_voxels >= 0 && closing_mm > 0.0) {
    Mask& keep = scratch.keep;  // `in` with its cavities filled
    keep.grid = in.grid;
    keep.voxels.assign(in.voxels.begin(), in.voxels.end());
    close_and_fill(keep, 0.0, nullptr, scratch.voxels);
    thin_closing_fill(mask, keep, o.thin_grow_voxels, scratch.voxels);
    keep.voxels = mask.voxels;  // keep has served: its storage holds the thinned mask (screen() levels `mask`)
    screen();
    if (result.prescreen_genus <= 0) {
      result.thinned = true;
      return;
    }
    const std::int64_t thinned_genus = result.prescreen_genus;
    close();
    screen();
    if (result.prescreen_genus < thinned_genus) return;
    // No fewer handles with the whole closing: the thinned field, which adds less, is taken.
    mask.voxels = keep.voxels;
    screen();
    result.thinned = true;
    return;
  }
  screen();
}

//! Meshes the 0.5 level of `field` inside the sphere around [lo, hi] (LPS mm) grown by `margin`; fills result.surface
//! (largest component, outward) and result.components_dropped.
void mesh_field(const Volume& field, const MaskSurfaceOptions& o, const Vec3& lo, const Vec3& hi, double margin,
                MaskSurfaceResult& result) {
  const Grid& grid = field.grid;
  const double h = std::min({grid.spacing_mm[0], grid.spacing_mm[1], grid.spacing_mm[2]});
  const std::function<double(const K::Point_3&)> f = [&](const K::Point_3& p) {
    const Vec3 ijk = grid.lps_to_index({p.x(), p.y(), p.z()});
    if (!grid.contains_index(ijk)) return 0.5;
    return 0.5 - static_cast<double>(sample_trilinear(field, ijk));
  };
  const Vec3 c = 0.5 * (lo + hi);
  const double radius = 0.5 * norm(hi - lo) + margin;
  const Domain domain = Domain::create_implicit_mesh_domain(
      f, K::Sphere_3(K::Point_3(c[0], c[1], c[2]), radius * radius), CGAL::parameters::relative_error_bound = 1e-6);
  namespace p = CGAL::parameters;
  const Criteria criteria(p::facet_angle = o.facet_angle_deg, p::facet_size = o.facet_size_rel * h,
                          p::facet_distance = o.facet_distance_rel * h, p::cell_radius_edge_ratio = 3.0);
  const C3t3 c3t3 = CGAL::make_mesh_3<C3t3>(domain, criteria, p::no_perturb(), p::no_exude(), p::no_lloyd(),
                                            p::no_odt(), p::manifold());
  CGAL::Surface_mesh<K::Point_3> sm;
  CGAL::facets_in_complex_3_to_triangle_mesh(c3t3, sm);
  SurfaceMesh& s = result.surface;
  std::vector<std::int32_t> index(sm.number_of_vertices(), -1);
  for (auto v : sm.vertices()) {
    index[v.idx()] = static_cast<std::int32_t>(s.vertices_lps_mm.size());
    const auto& p = sm.point(v);
    s.vertices_lps_mm.push_back(Vec3{p.x(), p.y(), p.z()});
  }
  for (auto fc : sm.faces()) {
    std::array<std::int32_t, 3> t{};
    int k = 0;
    for (auto v : CGAL::vertices_around_face(sm.halfedge(fc), sm)) t[k++] = index[v.idx()];
    s.triangles.push_back(t);
  }
  if (s.triangles.empty()) throw TopologyError("mask surface: the surface mesher produced no facet");
  result.components_dropped = keep_largest_component(s);
  if (enclosed_volume_mm3(s) < 0.0)
    for (auto& t : s.triangles) std::swap(t[1], t[2]);
}

}  // namespace

struct UnionMaskCache::Entry {
  Grid grid;
  double seam_gap_mm = 0.0, anchor_mm = -1.0, bridges_mm = 0.0;  //!< the fill (bridges_mm > 0: bridges only)
  OrganMaskResult om;
  //! om.mask's dilations by the closing radii of the call that made the entry (a later call's other radii are
  //! computed by close_and_fill itself)
  DilationLevels dilation;
};

namespace {

bool same_grid(const Grid& a, const Grid& b) {
  return a.size == b.size && a.origin_mm == b.origin_mm && a.spacing_mm == b.spacing_mm && a.direction == b.direction;
}

}  // namespace

MaskSurfaceResult surface_from_union_mask(const std::vector<PartialMesh>& meshes, const MaskSurfaceOptions& o,
                                          UnionMaskCache* cache) {
  if (meshes.empty()) throw InvalidInput("surface_from_union_mask: no meshes");
  if (!(o.voxel_mm > 0.0) || !(o.seam_gap_mm >= 0.0) || !(o.blur_sigma_voxels >= 0.0) || !(o.facet_size_rel > 0.0) ||
      !(o.facet_distance_rel > 0.0) || !(o.facet_angle_deg > 0.0 && o.facet_angle_deg <= 30.0))
    throw InvalidInput("surface_from_union_mask: options out of range (voxel_mm " + std::to_string(o.voxel_mm) +
                       ", facet_angle_deg " + std::to_string(o.facet_angle_deg) + ")");
  Vec3 lo{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
          std::numeric_limits<double>::infinity()};
  Vec3 hi{-lo[0], -lo[1], -lo[2]};
  std::vector<SurfaceMesh> closed;
  for (const PartialMesh& p : meshes) {
    for (const Vec3& v : p.vertices_lps_mm)
      for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], v[a]), hi[a] = std::max(hi[a], v[a]);
    closed.push_back({"", p.vertices_lps_mm, p.triangles});
  }
  std::vector<double> closings = o.closing_candidates_mm;
  if (closings.empty()) closings.push_back(o.closing_mm);
  for (double c : closings)
    if (!(c >= 0.0)) throw InvalidInput("surface_from_union_mask: closing radius " + std::to_string(c) + " mm");
  if (o.skip_if_handles && !std::is_sorted(closings.begin(), closings.end()))
    throw InvalidInput("surface_from_union_mask: the closing candidates must ascend with skip_if_handles");
  if (o.max_grid_voxels < 0)
    throw InvalidInput("surface_from_union_mask: max_grid_voxels " + std::to_string(o.max_grid_voxels) + " < 0");
  // The grid: the meshes' box plus a margin for the blur and the largest closing, at voxel_mm, or coarser when that
  // holds more than max_grid_voxels (the margin, partly in voxels, grows with the voxel: the count is recomputed).
  const double closing_max = std::max(*std::max_element(closings.begin(), closings.end()), o.grid_closing_mm);
  // As the voxel grows the count falls toward the margin's own share, (floor(2 k) + 2)^3 with k its voxels.
  const double smallest = std::pow(std::floor(2.0 * (3.0 + 3.0 * o.blur_sigma_voxels)) + 2.0, 3.0);
  if (o.max_grid_voxels > 0 && static_cast<double>(o.max_grid_voxels) < smallest)
    throw InvalidInput("surface_from_union_mask: no grid spacing fits " + std::to_string(o.max_grid_voxels) +
                       " voxels (the margin alone needs " + std::to_string(static_cast<std::int64_t>(smallest)) + ")");
  double h = o.voxel_mm, margin = 0.0;
  Grid grid;
  for (int attempt = 0;; ++attempt) {
    margin = 3.0 * h + 3.0 * o.blur_sigma_voxels * h + closing_max;
    grid.spacing_mm = {h, h, h};
    for (int a = 0; a < 3; ++a) {
      grid.origin_mm[a] = lo[a] - margin;
      grid.size[a] = static_cast<std::int64_t>(std::ceil((hi[a] - lo[a] + 2.0 * margin) / h)) + 1;
    }
    const double count =
        static_cast<double>(grid.size[0]) * static_cast<double>(grid.size[1]) * static_cast<double>(grid.size[2]);
    if (o.max_grid_voxels == 0 || count <= static_cast<double>(o.max_grid_voxels)) break;
    // Steps of at least 1 % cross the plateaus of the rounded sizes; a cap just above the margin's share may still
    // not be reached in 1000 of them.
    if (attempt == 1000 || !std::isfinite(h))
      throw InvalidInput("surface_from_union_mask: no grid spacing fits " + std::to_string(o.max_grid_voxels) +
                         " voxels");
    h *= std::max(1.01, std::cbrt(count / static_cast<double>(o.max_grid_voxels)));
  }
  const bool anchored = o.seam_anchor_mm >= 0.0 && meshes.size() > 1;
  // The union masks to choose from, in order: the contact bridges and / or the dilation fill.
  struct Fill {
    double seam_gap_mm, anchor_mm, bridges_mm;
  };
  std::vector<Fill> fills;
  const bool several = meshes.size() > 1;
  if (o.seam_fill == SeamFill::BridgesFirst && several) fills.push_back({0.0, -1.0, o.bridge_length_mm});
  if (o.seam_fill != SeamFill::Bridges || !several)
    fills.push_back({o.seam_gap_mm, anchored ? o.seam_anchor_mm : -1.0, 0.0});
  if (o.seam_fill == SeamFill::Bridges && several) fills.push_back({0.0, -1.0, o.bridge_length_mm});
  std::shared_ptr<ClosingScratch> own_scratch;
  if (cache && !cache->scratch) cache->scratch = std::make_shared<ClosingScratch>();
  ClosingScratch& scratch = cache ? *cache->scratch : *(own_scratch = std::make_shared<ClosingScratch>());
  auto union_mask = [&](const Fill& f) {
    if (cache) {
      std::erase_if(cache->entries, [&](const auto& e) { return !same_grid(e->grid, grid); });
      for (const auto& e : cache->entries)
        if (e->seam_gap_mm == f.seam_gap_mm && e->anchor_mm == f.anchor_mm && e->bridges_mm == f.bridges_mm) {
          ++cache->reuses;
          return e;
        }
    }
    OrganMaskOptions mo{.seam_gap_mm = f.seam_gap_mm};
    if (f.anchor_mm >= 0.0) {
      for (const PartialMesh& p : meshes) {
        std::vector<Vec3> anchors;
        for (std::size_t v = 0; v < p.vertices_lps_mm.size() && v < p.is_static.size(); ++v)
          if (p.is_static[v]) anchors.push_back(p.vertices_lps_mm[v]);
        mo.seam_anchors.push_back(std::move(anchors));
      }
      mo.anchor_radius_mm = f.anchor_mm;
    }
    auto e = std::make_shared<UnionMaskCache::Entry>();
    e->grid = grid;
    e->seam_gap_mm = f.seam_gap_mm;
    e->anchor_mm = f.anchor_mm;
    e->bridges_mm = f.bridges_mm;
    e->om = organ_mask(closed, grid, mo);
    if (f.bridges_mm > 0.0)
      e->om.seam_voxels += add_contact_bridges(e->om.mask, meshes, {.max_length_mm = f.bridges_mm}).added_voxels;
    // One dilation distance serves every closing; only the erosion is per radius.
    if (e->om.union_voxels + e->om.seam_voxels > 0)
      e->dilation = dilation_levels(e->om.mask, closings, scratch.voxels.d_out);
    std::shared_ptr<const UnionMaskCache::Entry> shared = e;
    if (cache) cache->entries.push_back(shared);
    return shared;
  };
  // Computed when first needed: with BridgesFirst the dilation fill only when the bridges leave handles.
  std::vector<std::shared_ptr<const UnionMaskCache::Entry>> masks(fills.size());
  Volume &best_field = scratch.best_field, &field = scratch.field;  // their storage serves every closing
  auto mask_of = [&](std::size_t f) -> const UnionMaskCache::Entry& {
    if (!masks[f]) {
      masks[f] = union_mask(fills[f]);
      if (masks[f]->om.union_voxels + masks[f]->om.seam_voxels == 0)
        throw TopologyError("surface_from_union_mask: the union mask is empty");
    }
    return *masks[f];
  };
  MaskSurfaceResult result;
  result.grid_voxel_mm = h;
  result.grid_voxels = grid.voxel_count();
  mask_of(0);
  auto finish = [&](std::size_t c, std::size_t f, const MaskSurfaceResult& screen, std::size_t candidate) {
    result.candidates[candidate].meshed = true;
    result.prescreen_genus = screen.prescreen_genus;
    result.level_voxels = screen.level_voxels;
    result.closing_mm = closings[c];
    result.thinned = screen.thinned;
    result.seam_fill = fills[f].bridges_mm > 0.0 ? SeamFill::Bridges : SeamFill::Dilation;
    result.mask_voxels = masks[f]->om.union_voxels + masks[f]->om.seam_voxels;
  };
  if (!o.skip_if_handles) {
    // The first closing, meshed whatever its screen: the first fill without a handle, else the one with the fewest.
    std::size_t best = 0, best_candidate = 0;
    MaskSurfaceResult best_screen;
    for (std::size_t f = 0; f < fills.size(); ++f) {
      const UnionMaskCache::Entry& m = mask_of(f);
      MaskSurfaceResult screen;
      closed_field(m.om.mask, o, closings[0], &m.dilation, scratch, field, screen, true);
      result.candidates.push_back({closings[0], fills[f].bridges_mm > 0.0 ? SeamFill::Bridges : SeamFill::Dilation,
                                   screen.prescreen_genus, screen.level_voxels, screen.thinned});
      if (f == 0 || screen.prescreen_genus < best_screen.prescreen_genus)
        best = f, best_candidate = result.candidates.size() - 1, std::swap(best_field, field), best_screen = screen;
      if (best_screen.prescreen_genus <= 0) break;
    }
    finish(0, best, best_screen, best_candidate);
    mesh_field(best_field, o, lo, hi, margin, result);
    return result;
  }
  // Screened: every fill climbs the closings until its closed field has no handle by the screen; of those fields the
  // one with the fewest voxels (the least volume added) is meshed. A whole closing adds to what a smaller one gave, so
  // a fill stops climbing once it holds as many voxels as the best field found (the CT, 2026-12-25: the bridges keep a
  // handle at 1.5 voxels in three runs of four with seeds 0.05 mm apart, where the dilation fill adds 6 % to the
  // partial meshes, and close at 2.25 voxels with 0.5-2.6 %). Thinned fields are not nested that way, so with
  // thinning the stop is a heuristic: a wider closing's thinned field is seldom smaller (the sheets differ a little).
  std::vector<bool> climbing(fills.size(), true);
  bool found = false;
  std::size_t best_c = 0, best_f = 0, best_candidate = 0;
  MaskSurfaceResult best_screen;
  for (std::size_t c = 0; c < closings.size(); ++c) {
    MaskSurfaceResult fewest;  // the fill with the fewest handles at this closing
    bool any = false;
    for (std::size_t f = 0; f < fills.size(); ++f) {
      if (!climbing[f]) continue;
      // The dilation fill is computed only when the fills before it leave handles at this closing.
      if (f > 0 && !masks[f] && !(any && fewest.prescreen_genus > 0)) continue;
      const UnionMaskCache::Entry& m = mask_of(f);
      MaskSurfaceResult screen;
      closed_field(m.om.mask, o, closings[c], &m.dilation, scratch, field, screen, true);
      const SeamFill fill = fills[f].bridges_mm > 0.0 ? SeamFill::Bridges : SeamFill::Dilation;
      result.candidates.push_back({closings[c], fill, screen.prescreen_genus, screen.level_voxels, screen.thinned});
      const bool fewer = !any || screen.prescreen_genus < fewest.prescreen_genus;
      if (fewer) fewest = screen;
      any = true;
      if (found && screen.level_voxels >= best_screen.level_voxels) {
        climbing[f] = false;  // cannot do better at a larger closing
      } else if (screen.prescreen_genus <= 0) {
        climbing[f] = false;
        found = true, best_c = c, best_f = f, best_candidate = result.candidates.size() - 1, best_screen = screen;
        std::swap(best_field, field);
      }
    }
    // A fill not computed yet (the dilation fill, while the bridges close) is not needed once a field is found.
    for (std::size_t f = 0; f < fills.size(); ++f)
      if (found && !masks[f]) climbing[f] = false;
    if (!found && any) result.screened_out.emplace_back(closings[c], fewest.prescreen_genus);
    if (std::none_of(climbing.begin(), climbing.end(), [](bool b) { return b; })) break;
  }
  if (!found) {
    result.closing_mm = closings.back();
    result.prescreen_genus = result.screened_out.empty() ? -1 : result.screened_out.back().second;
    return result;  // no surface: every candidate keeps handles by the screen
  }
  finish(best_c, best_f, best_screen, best_candidate);
  mesh_field(best_field, o, lo, hi, margin, result);
  return result;
}

MaskSurfaceResult surface_of_mask(Mask mask, const MaskSurfaceOptions& o) {
  if (!(o.blur_sigma_voxels >= 0.0) || !(o.facet_size_rel > 0.0) || !(o.facet_distance_rel > 0.0) ||
      !(o.facet_angle_deg > 0.0 && o.facet_angle_deg <= 30.0) || !(o.closing_mm >= 0.0))
    throw InvalidInput("surface_of_mask: options out of range (facet_angle_deg " + std::to_string(o.facet_angle_deg) +
                       ")");
  Vec3 lo{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
          std::numeric_limits<double>::infinity()};
  Vec3 hi{-lo[0], -lo[1], -lo[2]};
  MaskSurfaceResult result;
  const Grid& g = mask.grid;
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i)
        if (mask.voxels[static_cast<std::size_t>((k * g.size[1] + j) * g.size[0] + i)]) {
          ++result.mask_voxels;
          const Vec3 p = g.index_to_lps({double(i), double(j), double(k)});
          for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]);
        }
  if (result.mask_voxels == 0) throw TopologyError("surface_of_mask: the mask is empty");
  const double s_max = std::max({g.spacing_mm[0], g.spacing_mm[1], g.spacing_mm[2]});
  ClosingScratch scratch;
  Volume field;
  closed_field(mask, o, o.closing_mm, nullptr, scratch, field, result);
  scratch = ClosingScratch{};
  result.closing_mm = o.closing_mm;
  mesh_field(field, o, lo, hi, 3.0 * s_max + 3.0 * o.blur_sigma_voxels * s_max + o.closing_mm, result);
  return result;
}

}  // namespace psm
