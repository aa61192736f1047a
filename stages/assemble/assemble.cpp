// The assemble stage core; see assemble.h.
#include "stages/assemble/assemble.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <map>
#include <set>
#include <sstream>

#include "pipeline/errors.h"
#include "stages/assemble/contact_gap.h"
#include "stages/assemble/junctions.h"
#include "stages/assemble/mask_surface.h"
#include "stages/assemble/mesh_checks.h"
#include "stages/assemble/remove_static.h"
#include "stages/assemble/seam_smoothing.h"
#include "stages/assemble/snap_to_parts.h"
#include "stages/assemble/union_fallback.h"
#include "stages/assemble/zipper.h"
#include "stages/segment/rasterize.h"
#include "stages/validate/surface_validation.h"

namespace psm {
namespace {

//! Drops unreferenced vertices; remaps `keep_track` (indices into the input) to the output, dropping unreferenced.
SurfaceMesh compact(const std::vector<Vec3>& pos, const std::vector<Triangle>& tris,
                    std::vector<std::int32_t>& keep_track) {
  std::vector<std::int32_t> index(pos.size(), -1);
  SurfaceMesh s;
  for (const Triangle& t : tris) {
    Triangle u{};
    for (int k = 0; k < 3; ++k) {
      auto& i = index[static_cast<std::size_t>(t[k])];
      if (i < 0)
        i = static_cast<std::int32_t>(s.vertices_lps_mm.size()),
        s.vertices_lps_mm.push_back(pos[static_cast<std::size_t>(t[k])]);
      u[k] = i;
    }
    s.triangles.push_back(u);
  }
  std::vector<std::int32_t> mapped;
  for (std::int32_t v : keep_track)
    if (index[static_cast<std::size_t>(v)] >= 0) mapped.push_back(index[static_cast<std::size_t>(v)]);
  keep_track = std::move(mapped);
  return s;
}

std::string format_mm(double x) {
  std::ostringstream s;
  s << x;
  return s.str();
}

//! The vertices of `to` within `reach` mm of one of the `marked` vertices of `from` (a hash grid of cell `reach`):
//! the seam of a surface meshed again.
std::vector<std::int32_t> vertices_near(const SurfaceMesh& to, const SurfaceMesh& from,
                                        const std::vector<std::int32_t>& marked, double reach) {
  auto cell = [&](const Vec3& p) {
    return std::array<std::int64_t, 3>{static_cast<std::int64_t>(std::floor(p[0] / reach)),
                                       static_cast<std::int64_t>(std::floor(p[1] / reach)),
                                       static_cast<std::int64_t>(std::floor(p[2] / reach))};
  };
  std::map<std::array<std::int64_t, 3>, std::vector<Vec3>> cells;
  for (std::int32_t v : marked) {
    const Vec3& p = from.vertices_lps_mm[static_cast<std::size_t>(v)];
    cells[cell(p)].push_back(p);
  }
  std::vector<std::int32_t> out;
  for (std::size_t v = 0; v < to.vertices_lps_mm.size(); ++v) {
    const Vec3& p = to.vertices_lps_mm[v];
    const auto c = cell(p);
    bool near = false;
    for (std::int64_t dx = -1; dx <= 1 && !near; ++dx)
      for (std::int64_t dy = -1; dy <= 1 && !near; ++dy)
        for (std::int64_t dz = -1; dz <= 1 && !near; ++dz) {
          const auto it = cells.find({c[0] + dx, c[1] + dy, c[2] + dz});
          if (it != cells.end())
            near = std::any_of(it->second.begin(), it->second.end(), [&](const Vec3& q) { return norm(p - q) <= reach; });
        }
    if (near) out.push_back(static_cast<std::int32_t>(v));
  }
  return out;
}

//! The Stitch path; returns "" on success (r filled), else the reason.
std::string try_stitch(const std::vector<PartialMesh>& meshes, const AssembleOptions& o, AssembleResult& r) {
  std::vector<Vec3> pos;
  std::vector<Triangle> tris;
  std::vector<BoundaryLoop> loops;
  r.removed_vertices = r.cleanup_faces = r.junction_holes = r.untangled_pairs = r.stitch_tangled_pairs = 0;
  r.untangle_max_move_mm = 0.0;
  r.stitch_resurfaced = false;
  r.stitch_resurface_closing_voxels = 0.0;
  r.stitch_zipped_min_angle_deg = 0.0;
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    StaticRemoval sr;
    try {
      sr = remove_static(meshes[m]);
    } catch (const TopologyError& e) {
      return std::string("static removal of mesh ") + std::to_string(m) + ": " + e.what();
    }
    if (sr.triangles.empty()) return "mesh " + std::to_string(m) + " has no face left after static removal";
    const auto offset = static_cast<std::int32_t>(pos.size());
    pos.insert(pos.end(), meshes[m].vertices_lps_mm.begin(), meshes[m].vertices_lps_mm.end());
    for (Triangle t : sr.triangles) tris.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
    for (auto& l : sr.loops) {
      BoundaryLoop b{static_cast<std::int32_t>(m), {}};
      for (std::int32_t v : l) b.vertices.push_back(v + offset);
      loops.push_back(std::move(b));
    }
    r.removed_vertices += sr.removed_vertices;
    r.cleanup_faces += sr.cleanup_faces;
  }
  r.loops = static_cast<std::int64_t>(loops.size());
  const LoopPairing pairing = pair_loops(pos, loops, o);
  const bool junctions = o.junction_max_hole_vertices > 0;
  if (!pairing.unpaired.empty() && !junctions) {
    std::string why =
        std::to_string(pairing.unpaired.size()) + " of " + std::to_string(loops.size()) + " boundary loops unpaired";
    for (const std::string& p : pairing.problems) why += "; " + p;
    return why;
  }
  std::vector<std::int32_t> seam;
  r.stitched_triangles = 0;
  auto add_band = [&](const std::vector<Triangle>& band) {
    tris.insert(tris.end(), band.begin(), band.end());
    r.stitched_triangles += static_cast<std::int64_t>(band.size());
  };
  for (const auto& [a, b] : pairing.pairs) {
    add_band(zip_loops(pos, loops[static_cast<std::size_t>(a)].vertices, loops[static_cast<std::size_t>(b)].vertices));
    for (std::int32_t l : {a, b})
      seam.insert(seam.end(), loops[static_cast<std::size_t>(l)].vertices.begin(),
                  loops[static_cast<std::size_t>(l)].vertices.end());
  }
  std::int64_t seams = static_cast<std::int64_t>(pairing.pairs.size());
  if (!pairing.unpaired.empty()) {
    // Junctions: the unpaired loops split into arcs by the mesh they face, facing arcs zipped, the holes where the
    // bands meet filled.
    std::vector<BoundaryLoop> rest;
    for (std::int32_t l : pairing.unpaired) rest.push_back(loops[static_cast<std::size_t>(l)]);
    const std::vector<LoopArc> arcs = split_loops_by_facing(pos, rest, o.junction_min_arc_vertices);
    const ArcPairing ap = pair_arcs(pos, arcs, o);
    if (!ap.unpaired.empty()) {
      std::string why = std::to_string(pairing.unpaired.size()) + " of " + std::to_string(loops.size()) +
                        " boundary loops unpaired (junctions: " + std::to_string(ap.unpaired.size()) + " of " +
                        std::to_string(arcs.size()) + " arcs unpaired)";
      for (const std::string& p : ap.problems) why += "; " + p;
      return why;
    }
    for (const auto& [x, y] : ap.pairs) {
      const LoopArc &X = arcs[static_cast<std::size_t>(x)], &Y = arcs[static_cast<std::size_t>(y)];
      add_band(X.closed ? zip_loops(pos, X.vertices, Y.vertices) : zip_chains(pos, X.vertices, Y.vertices));
      for (const LoopArc* A : {&X, &Y}) seam.insert(seam.end(), A->vertices.begin(), A->vertices.end());
    }
    seams += static_cast<std::int64_t>(ap.pairs.size());
    std::vector<std::vector<std::int32_t>> holes;
    try {
      holes = boundary_loops(tris, pos.size());
    } catch (const TopologyError& e) {
      return std::string("junctions: the zipped bands leave a non-simple boundary: ") + e.what();
    }
    for (const auto& h : holes) {
      if (h.size() < 3 || h.size() > static_cast<std::size_t>(o.junction_max_hole_vertices))
        return "junctions: a hole of " + std::to_string(h.size()) + " vertices is left between the zipped arcs (" +
               "junction_max_hole_vertices " + std::to_string(o.junction_max_hole_vertices) + ")";
      add_band(fill_hole(pos, h));
      seam.insert(seam.end(), h.begin(), h.end());
      ++r.junction_holes;
    }
  }
  r.seams = seams;
  SurfaceMesh s = compact(pos, tris, seam);
  // Bands can cross a rim that curls over, or each other, where facing loops are several voxels apart: untangle
  // locally first (closure, manifoldness and genus are the zipper's and do not change).
  bool crossing = false;
  try {
    crossing = o.untangle_iterations > 0 && self_intersects(s.vertices_lps_mm, s.triangles);
  } catch (const TopologyError&) {
    // not a manifold CGAL can hold: check_surface below names the problem
  }
  if (crossing) {
    const UntangleResult u = untangle_surface(s, {.iterations = o.untangle_iterations});
    r.untangled_pairs = u.pairs_before;
    r.stitch_tangled_pairs = u.pairs_after;
    r.untangle_max_move_mm = u.max_move_mm;
    s.vertices_lps_mm = u.positions;
  }
  const SurfaceCheck before = check_surface(s);
  // Crossings that untangling leaves (the phantom's kidney, 2026-12-25: 26 pairs that 40 or 200 steps keep) still
  // bound a solid by their winding number when the zipped surface is closed and consistently oriented, so it is
  // meshed again through its mask below as a sliver-ridden one is; the new surface is validated as any other.
  bool remesh_tangled = false;
  if (!before.ok() && r.stitch_tangled_pairs > 0 && o.stitch_resurface_below_deg > 0) {
    const SurfaceValidationReport v = validate_surface(s, {.check_self_intersections = false});
    // Everything valid_organ_surface asks but the self-intersections: a handle is not the mask's to close.
    remesh_tangled = v.closed() && v.manifold() && v.inconsistent_orientation_edges == 0 && v.components == 1 &&
                     v.genus == 0 && v.degenerate_faces == 0 && v.invalid_faces == 0 && v.duplicate_faces == 0 &&
                     v.unreferenced_vertices == 0 && v.outward;
  }
  if (!before.ok() && !remesh_tangled)
    return "zipped surface before relaxation" +
           (r.untangled_pairs > 0 ? " (" + std::to_string(r.untangled_pairs) + " crossing pairs, untangled)" : "") +
           ": " + before.problems();
  SurfaceCheck relaxed = before;
  if (!remesh_tangled) {
    const SeamSmoothingResult sm = smooth_seam(s, seam,
                                               {.rings = o.smoothing_rings,
                                                .iterations = o.smoothing_iterations,
                                                .step = o.smoothing_step,
                                                .taubin_mu = o.smoothing_taubin_mu});
    s.vertices_lps_mm = sm.positions;
    relaxed = check_surface(s);
    if (!relaxed.ok()) return "zipped surface after relaxation: " + relaxed.problems();
    r.smoothing_iterations = sm.iterations_done;
    r.smoothing_max_move_mm = sm.max_move_mm;
  }
  r.stitch_zipped_min_angle_deg = relaxed.min_angle_deg;
  // The partial meshes keep the slivers of squeezed quad-spheres (the phantom's down to 0.12 deg), which TetGen,
  // keeping the boundary, turns into slivers of its own: the stitched surface is meshed again through its own mask
  // by the mask surface's Delaunay mesher and criteria (every angle >= 25 deg). Unlike the mask fallback no seam is
  // filled and the closing is at most a voxel: the stitched bands have closed the contact gaps already.
  if (remesh_tangled || (o.stitch_resurface_below_deg > 0 && relaxed.min_angle_deg < o.stitch_resurface_below_deg)) {
    const double seam_reach_mm = median_or(face_edge_lengths_mm(s.vertices_lps_mm, s.triangles), 1.0);
    const PartialMesh stitched{s.vertices_lps_mm, s.triangles, std::vector<std::uint8_t>(s.vertices_lps_mm.size(), 0)};
    std::string why;
    for (const double closing_voxels : {0.0, 0.5, 1.0}) {
      // Sheets of the surface closer than the mask's voxel merge in the mask; the smallest closing that removes the
      // handles this leaves wins (the phantom, 2026-12-24: no closing gave genus 1, half a voxel genus 0).
      MaskSurfaceResult ms;
      const std::string label = "meshed again with closing " + format_mm(closing_voxels) + " voxels: ";
      try {
        ms = surface_from_union_mask({stitched}, {.voxel_mm = o.mask_voxel_rel * o.voxel_mm,
                                                  .max_grid_voxels = mask_grid_max_voxels(o),
                                                  .seam_gap_mm = 0.0,
                                                  .closing_mm = closing_voxels * o.voxel_mm,
                                                  .facet_size_rel = 1.0 / o.mask_voxel_rel,
                                                  .facet_distance_rel = 0.25 / o.mask_voxel_rel});
      } catch (const TopologyError& e) {
        why += (why.empty() ? "" : "; ") + label + e.what();
        continue;
      }
      if (const SurfaceCheck c = check_surface(ms.surface); !c.ok()) {
        why += (why.empty() ? "" : "; ") + label + c.problems();
        continue;
      }
      seam = vertices_near(ms.surface, s, seam, seam_reach_mm);
      s = std::move(ms.surface);
      r.stitch_resurfaced = true;
      r.stitch_resurface_closing_voxels = closing_voxels;
      break;
    }
    if (!r.stitch_resurfaced)
      return "stitched surface" +
             (remesh_tangled ? " (" + std::to_string(r.stitch_tangled_pairs) + " crossing pairs left by untangling)"
                             : std::string()) +
             ": " + why;
    // The seam of the new surface is relaxed as the zipped one was (that one's relaxation stops early where the
    // zipped bands nearly touch), now keeping every angle above stitch_smoothing_min_angle_deg.
    const SeamSmoothingResult again = smooth_seam(s, seam,
                                                  {.rings = o.smoothing_rings,
                                                   .iterations = o.smoothing_iterations,
                                                   .step = o.smoothing_step,
                                                   .taubin_mu = o.smoothing_taubin_mu,
                                                   .min_angle_deg = o.stitch_smoothing_min_angle_deg});
    s.vertices_lps_mm = again.positions;
    r.smoothing_iterations = again.iterations_done;
    r.smoothing_max_move_mm = std::max(r.smoothing_max_move_mm, again.max_move_mm);
  }
  const std::string label = r.stitch_resurfaced ? "stitched surface, meshed again" : "zipped surface";
  const SurfaceCheck after = r.stitch_resurfaced ? check_surface(s) : relaxed;  // else s is the relaxed surface
  if (!after.ok()) return label + ": " + after.problems();
  if (after.min_angle_deg < o.stitch_min_angle_deg) {
    std::ostringstream why;
    why << label << ": smallest triangle angle " << after.min_angle_deg << " deg, below stitch_min_angle_deg "
        << o.stitch_min_angle_deg << " (TetGen cannot keep such a boundary)";
    return why.str();
  }
  r.surface = std::move(s);
  r.seam_vertices = std::move(seam);
  r.path = AssemblePath::Stitch;
  return "";
}

std::string try_union(const std::vector<PartialMesh>& meshes, const UnionFallbackOptions& uo, AssemblePath path,
                      const AssembleOptions& o, AssembleResult& r) {
  try {
    UnionFallbackResult u = union_fallback(meshes, uo);
    const SurfaceCheck c = check_surface(u.surface);
    if (!c.ok()) return "union: " + c.problems();
    // The same guarded seam relaxation as the stitch path, around the intersection curves.
    const SeamSmoothingResult sm = smooth_seam(u.surface, u.curve_vertex_indices,
                                               {.rings = o.smoothing_rings,
                                                .iterations = o.smoothing_iterations,
                                                .step = o.smoothing_step,
                                                .taubin_mu = o.smoothing_taubin_mu});
    SurfaceMesh smoothed = u.surface;
    smoothed.vertices_lps_mm = sm.positions;
    double min_angle = c.min_angle_deg;
    if (const SurfaceCheck cs = check_surface(smoothed); cs.ok()) {
      min_angle = cs.min_angle_deg;
      u.surface = std::move(smoothed);
      r.smoothing_iterations = sm.iterations_done;
      r.smoothing_max_move_mm = sm.max_move_mm;
    }
    if (min_angle < o.union_min_angle_deg) {
      std::ostringstream s;
      s << "union: smallest triangle angle " << min_angle << " deg, below union_min_angle_deg "
        << o.union_min_angle_deg << " (needles where the dilated meshes graze; TetGen cannot keep such a boundary)";
      return s.str();
    }
    r.surface = std::move(u.surface);
    r.seam_vertices = std::move(u.curve_vertex_indices);
    r.path = path;
    return "";
  } catch (const TopologyError& e) {
    return e.what();
  }
}

}  // namespace

const char* assemble_path_name(AssemblePath path) {
  switch (path) {
    case AssemblePath::Single:
      return "single";
    case AssemblePath::Stitch:
      return "stitch";
    case AssemblePath::Union:
      return "union";
    case AssemblePath::UnionWide:
      return "union-wide";
    case AssemblePath::MaskSurface:
      return "mask-surface";
  }
  return "?";
}

AssembleResult assemble_organ(const std::vector<PartialMesh>& meshes, const std::string& organ,
                              const AssembleOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  if (meshes.empty()) throw InvalidInput("assemble_organ: organ '" + organ + "' has no partial mesh");
  if (options.mask_max_mvoxels != 0.0 && !(options.mask_max_mvoxels >= 1.0))
    throw ConfigError("assemble.mask_max_mvoxels is " + std::to_string(options.mask_max_mvoxels) +
                      ": 0 (no limit) or at least 1 (million voxels)");
  AssembleResult r;
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    const PartialMesh& p = meshes[m];
    if (p.is_static.size() != p.vertices_lps_mm.size())
      throw InvalidInput("assemble_organ: mesh " + std::to_string(m) + " has " + std::to_string(p.is_static.size()) +
                         " static flags for " + std::to_string(p.vertices_lps_mm.size()) + " vertices");
    for (auto s : p.is_static) r.static_vertices += s != 0;
    r.partial_volume_sum_mm3 += enclosed_volume_mm3({"", p.vertices_lps_mm, p.triangles});
  }
  r.contact_gap = contact_gap(meshes);
  std::string reasons;
  // Each path's reason, cut at 400 characters (a stitch reason lists every unpaired loop).
  auto note = [&](const char* path, const std::string& why) {
    const std::string shown = why.size() > 400 ? why.substr(0, 400) + " ..." : why;
    reasons += (reasons.empty() ? "" : " | ") + std::string(path) + ": " + shown;
  };
  bool done = false;
  if (meshes.size() == 1 && r.static_vertices == 0) {
    const SurfaceMesh s{"", meshes[0].vertices_lps_mm, meshes[0].triangles};
    const SurfaceCheck c = check_surface(s);
    if (c.ok())
      r.surface = s, r.path = AssemblePath::Single, done = true;
    else
      note("single", c.problems());
  }
  if (!done && meshes.size() > 1 && options.try_stitch) {
    const std::string why = try_stitch(meshes, options, r);
    if (why.empty())
      done = true;
    else
      note("stitch", why);
  }
  if (!done && options.try_union) {
    const UnionFallbackOptions uo{.margin_mm = options.union_margin_mm, .remesh_rings = options.union_remesh_rings};
    std::string why = try_union(meshes, uo, AssemblePath::Union, options, r);
    if (why.empty()) {
      done = true;
    } else {
      note("union", why);
      double edge = 0;  // median-ish edge: mean edge of the first mesh
      std::int64_t count = 0;
      for (const Triangle& t : meshes[0].triangles)
        edge += norm(meshes[0].vertices_lps_mm[static_cast<std::size_t>(t[0])] -
                     meshes[0].vertices_lps_mm[static_cast<std::size_t>(t[1])]),
            ++count;
      edge /= static_cast<double>(std::max<std::int64_t>(count, 1));
      for (const double share : {0.5, 1.0}) {  // wider margins: close tunnels left along junction lines
        const UnionFallbackOptions wide{.margin_mm = 3 * options.union_margin_mm + share * edge,
                                        .remesh_rings = options.union_remesh_rings};
        why = try_union(meshes, wide, AssemblePath::UnionWide, options, r);
        if (why.empty()) {
          done = true;
          break;
        }
        note("union-wide", "margin " + std::to_string(wide.margin_mm) + " mm: " + why);
      }
    }
  }
  // The mask surface, closed by mask_closing_voxels and, while the result still has handles, by up to 8 times that
  // (tunnels through a leaky segmentation need more than a voxel or two to close). Meshing costs far more than closing,
  // so the first pass meshes only closings whose voxels have no handle by their Euler characteristic (voxel_genus):
  // in eight runs over the 20 real organs (2026-12-24/25), none of the 36 fields meshed with handles by that screen
  // gave a surface without (it counts edge-only voxel contacts as closed, so it tends to see fewer than the mesh). The
  // first pass thins each closing back to the union mask (mask_thin_grow_voxels) and meshes a thinned surface that
  // fails once more with thicker sheets; should none of those give a valid surface, the second pass meshes 1, 2, 4 and
  // 8 times the configured closing, whole, where a whole closing is not yet meshed, whatever the screen says. Every
  // call lands on the grid of the whole ladder.
  const std::vector<double> factors = options.mask_closing_voxels == 0.0
                                          ? std::vector<double>{1.0}
                                          : std::vector<double>{1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0};
  auto mask_options = [&](std::vector<double> closing_voxels, bool screen, int thin_grow_voxels = -1) {
    for (double& c : closing_voxels) c *= options.mask_closing_voxels * options.voxel_mm;
    return MaskSurfaceOptions{.voxel_mm = options.mask_voxel_rel * options.voxel_mm,
                              .max_grid_voxels = mask_grid_max_voxels(options),
                              .seam_gap_mm = options.mask_seam_gap_voxels * options.voxel_mm,
                              .seam_anchor_mm = options.mask_seam_anchor_voxels < 0.0
                                                    ? -1.0
                                                    : options.mask_seam_anchor_voxels * options.voxel_mm,
                              .seam_fill = options.mask_seam_fill,
                              .bridge_length_mm = options.mask_bridge_length_voxels * options.voxel_mm,
                              .thin_grow_voxels = thin_grow_voxels,
                              .facet_size_rel = 1.0 / options.mask_voxel_rel,       // facets about one work voxel
                              .facet_distance_rel = 0.25 / options.mask_voxel_rel,  // a quarter voxel from the level
                              .closing_candidates_mm = std::move(closing_voxels),
                              .grid_closing_mm = factors.back() * options.mask_closing_voxels * options.voxel_mm,
                              .skip_if_handles = screen};
  };
  std::vector<double> meshed;  // closing radii (mm) already meshed
  UnionMaskCache mask_cache;   // the union mask, for the calls on the same grid
  // Returns true when the surface of `ms` is valid (and takes it).
  auto accept = [&](MaskSurfaceResult& ms) {
    const double voxel_ml = ms.grid_voxel_mm * ms.grid_voxel_mm * ms.grid_voxel_mm / 1000.0;
    for (const MaskCandidate& c : ms.candidates)
      r.mask_candidates.push_back({c.closing_mm / options.voxel_mm,
                                   c.fill == SeamFill::Bridges ? "bridges" : "dilation", c.voxel_genus,
                                   static_cast<double>(c.level_voxels) * voxel_ml, c.thinned, c.meshed});
    for (const auto& [mm, genus] : ms.screened_out)
      note("mask-surface", "closing " + std::to_string(mm / options.voxel_mm) + " voxels: voxel genus " +
                               std::to_string(genus) + ", not meshed");
    if (ms.surface.triangles.empty()) return false;
    const std::string label = "closing " + std::to_string(ms.closing_mm / options.voxel_mm) + " voxels: ";
    if (!ms.thinned) meshed.push_back(ms.closing_mm);  // the unscreened pass meshes whole closings only
    const SurfaceCheck c = check_surface(ms.surface);
    if (!c.ok()) {
      note("mask-surface", label + c.problems());
      return false;
    }
    if (options.mask_snap_reach_voxels > 0.0) {
      const SnapResult snap = snap_to_parts(ms.surface, meshes,
                                            {.reach_mm = options.mask_snap_reach_voxels * options.voxel_mm,
                                             .max_step_mm = 0.25 * options.voxel_mm,
                                             .min_angle_deg = options.mask_snap_min_angle_deg,
                                             .iterations = static_cast<int>(std::ceil(
                                                 options.mask_snap_reach_voxels / 0.25))});
      SurfaceMesh snapped{ms.surface.organ, snap.positions, ms.surface.triangles};
      if (const SurfaceCheck cs = check_surface(snapped); cs.ok()) {
        ms.surface = std::move(snapped);
        r.snapped_vertices = snap.snapped_vertices;
        r.snap_max_move_mm = snap.max_move_mm;
      } else {
        note("mask-surface", label + "snapped onto the partial meshes: " + cs.problems() + " (kept unsnapped)");
      }
    }
    r.surface = std::move(ms.surface);
    r.seam_vertices.clear();
    r.path = AssemblePath::MaskSurface;
    r.mask_closing_voxels = ms.closing_mm / options.voxel_mm;
    r.mask_grid_voxel_mm = ms.grid_voxel_mm;
    r.mask_grid_voxels = ms.grid_voxels;
    r.mask_seam_fill = ms.seam_fill == SeamFill::Bridges ? "bridges" : "dilation";
    r.mask_closing_thinned = ms.thinned;
    return true;
  };
  try {
    // Screened pass: the candidates after the last one meshed, until one gives a valid surface or none is left.
    std::vector<double> left = factors;
    while (!done && options.try_mask_surface && !left.empty()) {
      // The handle-free field of least volume, which may be a wider closing's. Should that surface fail, the closings
      // up to it are dropped here and come back only in the unscreened pass below.
      MaskSurfaceResult ms =
          surface_from_union_mask(meshes, mask_options(left, true, options.mask_thin_grow_voxels), &mask_cache);
      const bool screened_out = ms.surface.triangles.empty();
      done = accept(ms);
      if (screened_out) break;
      if (!done && ms.thinned && ms.prescreen_genus <= 0) {
        // The screen counts a sheet's edge-only voxel contacts as closed, which the meshed level may open: the same
        // closing once more, on the same grid, with the sheets a layer thicker (MR02's liver, 2026-12-25: genus 1 at
        // 3 voxels with one layer, genus 0 with two).
        const double factor = ms.closing_mm / (options.mask_closing_voxels * options.voxel_mm);
        note("mask-surface", "closing " + std::to_string(factor * options.mask_closing_voxels) +
                                 " voxels: thinned again with sheets grown by " +
                                 std::to_string(options.mask_thin_grow_voxels + 1) + " voxels");
        MaskSurfaceResult again = surface_from_union_mask(
            meshes, mask_options({factor}, true, options.mask_thin_grow_voxels + 1), &mask_cache);
        done = accept(again);
      }
      std::erase_if(
          left, [&](double f) { return f * options.mask_closing_voxels * options.voxel_mm <= ms.closing_mm + 1e-12; });
    }
    // Unscreened pass: 1, 2, 4 and 8 times mask_closing_voxels, whatever the screen said (it is not the mesh).
    for (const double f : {1.0, 2.0, 4.0, 8.0}) {
      if (done || !options.try_mask_surface) break;
      const double mm = f * options.mask_closing_voxels * options.voxel_mm;
      if (std::find_if(meshed.begin(), meshed.end(), [&](double m) { return std::abs(m - mm) < 1e-12; }) !=
          meshed.end())
        continue;
      MaskSurfaceResult ms = surface_from_union_mask(meshes, mask_options({f}, false), &mask_cache);
      done = accept(ms);
      if (options.mask_closing_voxels == 0.0) break;
    }
  } catch (const TopologyError& e) {
    note("mask-surface", e.what());
  }
  if (!done)
    throw TopologyError("assemble_organ: organ '" + organ + "': no path gave a valid surface: " +
                        (reasons.empty() ? std::string("no path enabled") : reasons));
  r.fallback_reason = reasons;
  r.surface.organ = organ;
  std::vector<std::uint8_t> flags(r.surface.vertices_lps_mm.size(), 0);
  for (std::int32_t v : r.seam_vertices) flags[static_cast<std::size_t>(v)] = 1;
  r.dihedral = dihedral_stats(r.surface, flags);
  r.volume_mm3 = enclosed_volume_mm3(r.surface);
  r.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

std::vector<PartialMesh> partial_meshes_of(const DeformResult& result, std::int32_t organ) {
  std::set<std::pair<std::int32_t, std::int32_t>> foreign;  // (mesh, vertex) frozen against another organ
  for (const ContactPair& c : result.organ_contacts)
    foreign.insert({c.mesh_a, c.vertex_a}), foreign.insert({c.mesh_b, c.vertex_b});
  std::vector<PartialMesh> out;
  for (std::size_t m = 0; m < result.meshes.size(); ++m) {
    const DeformedMesh& d = result.meshes[m];
    if (d.organ != organ) continue;
    PartialMesh p{d.positions_lps_mm, result.sphere.triangles, std::vector<std::uint8_t>(d.positions_lps_mm.size(), 0)};
    for (std::size_t v = 0; v < d.labels.size() && v < p.is_static.size(); ++v)
      p.is_static[v] = d.labels[v] == VertexLabel::Static &&
                       !foreign.count({static_cast<std::int32_t>(m), static_cast<std::int32_t>(v)});
    out.push_back(std::move(p));
  }
  // A vertex pinned after repeated set-backs where it met another organ is static without a recorded contact pair
  // (the phantom's liver and kidney in one run, 2026-12-25: 852 of the 1352 static vertices of one kidney mesh lay
  // nearer the liver than the other kidney mesh, up to 48 mm from it). Removing it would open a hole that faces no
  // mesh of this organ, and the contact gap would count its distance: it stays on the surface. The nearest mesh
  // decides, by exact distance.
  std::vector<PartialMesh> others;
  for (const DeformedMesh& d : result.meshes)
    if (d.organ != organ)
      others.push_back(
          {d.positions_lps_mm, result.sphere.triangles, std::vector<std::uint8_t>(d.positions_lps_mm.size(), 0)});
  if (!others.empty()) {
    const std::vector<std::vector<ClosestOnOther>> foreign = closest_on_meshes(out, others);
    const std::vector<std::vector<ClosestOnOther>> own = closest_on_other_meshes(out);
    for (std::size_t m = 0; m < out.size(); ++m)
      for (std::size_t v = 0; v < out[m].is_static.size(); ++v)
        if (out[m].is_static[v] && foreign[m][v].distance_mm >= 0.0 &&
            (own[m][v].distance_mm < 0.0 || foreign[m][v].distance_mm < own[m][v].distance_mm))
          out[m].is_static[v] = 0;
  }
  return out;
}

}  // namespace psm
