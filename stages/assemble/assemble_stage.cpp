#include "stages/assemble/assemble_stage.h"

#include <cmath>
#include <cstdio>
#include <filesystem>

#include "export/ply.h"
#include "pipeline/errors.h"
#include "pipeline/pipeline_data.h"
#include "pipeline/text.h"
#include "stages/assemble/assemble.h"
#include "stages/ingest/read_exam.h"
#include "stages/segment/rasterize.h"
#include "stages/validate/surface_distance.h"
#include "stages/validate/surface_validation.h"

namespace psm {

void AssembleStage::check_preconditions(const PipelineData& data) const {
  if (!data.segmentation || !data.exam) throw PreconditionError("assemble: needs the segment stage's meshes");
}

void AssembleStage::run(PipelineData& data, StageContext& ctx) const {
  const DeformResult& seg = *data.segmentation;
  AssembleOptions options = data.config.assemble;
  const double voxel_mm = data.work_volume ? data.work_volume->grid.min_spacing_mm() : 1.0;
  options.voxel_mm = voxel_mm;
  data.surfaces.clear();
  nlohmann::json organs = nlohmann::json::array();
  const auto n = data.organs.size();
  for (std::size_t o = 0; o < n; ++o) {
    const std::string& organ = data.organs[o];
    const Progress part = ctx.progress().sub(static_cast<double>(o) / static_cast<double>(n),
                                             static_cast<double>(o + 1) / static_cast<double>(n));
    const std::vector<PartialMesh> parts = partial_meshes_of(seg, static_cast<std::int32_t>(o));
    part.check_cancel();
    AssembleResult r = assemble_organ(parts, organ, options);
    part.check_cancel();
    part.report(0.6);
    const SurfaceValidationReport v = validate_surface(r.surface);
    if (!v.valid_organ_surface()) {
      std::string why;
      for (const std::string& p : v.problems()) why += (why.empty() ? "" : "; ") + p;
      throw TopologyError("assemble: the surface of " + organ + " (" + assemble_path_name(r.path) +
                          " path) is not a valid organ surface: " + why);
    }
    std::vector<SurfaceMesh> partial_surfaces;
    for (const PartialMesh& p : parts) partial_surfaces.push_back({organ, p.vertices_lps_mm, p.triangles});
    const double spacing = 0.5 * voxel_mm;
    const SurfaceDistance to_parts = surface_distance(r.surface, partial_surfaces, spacing);
    // Back from the partial meshes, over their faces without a static vertex: the contact patches end up inside.
    SurfaceMesh free_parts{organ, {}, {}};
    for (const PartialMesh& p : parts) {
      const auto offset = static_cast<std::int32_t>(free_parts.vertices_lps_mm.size());
      free_parts.vertices_lps_mm.insert(free_parts.vertices_lps_mm.end(), p.vertices_lps_mm.begin(),
                                        p.vertices_lps_mm.end());
      for (const auto& t : p.triangles)
        if (!p.is_static[t[0]] && !p.is_static[t[1]] && !p.is_static[t[2]])
          free_parts.triangles.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
    }
    const double back_mm =
        free_parts.triangles.empty() ? 0.0 : surface_distance_max(free_parts, {r.surface}, spacing).max_mm;
    part.report(0.8);

    const std::string stem = file_stem(organ);
    write_ply({.mesh = r.surface}, ctx.output_dir() / (stem + "_surface.ply"));
    ctx.output(stem + "_surface.ply");
    const Mask mask = rasterize_meshes({r.surface}, data.exam->image.grid);
    write_mask(mask, ctx.output_dir() / (stem + "_surface_mask.nii.gz"));
    ctx.output(stem + "_surface_mask.nii.gz");

    const double partial_ml = r.partial_volume_sum_mm3 / 1000.0;
    if (std::abs(r.volume_mm3 / 1000.0 - partial_ml) > 0.1 * partial_ml) {
      char text[256];
      std::snprintf(text, sizeof text,
                    "the %s surface (%s path) encloses %.1f mL against %.1f mL of its partial meshes; up to %.1f mm "
                    "from them",
                    organ.c_str(), assemble_path_name(r.path), r.volume_mm3 / 1000.0, partial_ml, to_parts.max_mm);
      ctx.warn(text);
    }
    nlohmann::json candidates = nlohmann::json::array();
    for (const AssembleResult::MaskCandidateReport& c : r.mask_candidates)
      candidates.push_back({{"closing_voxels", c.closing_voxels},
                            {"fill", c.fill},
                            {"voxel_genus", c.voxel_genus},
                            {"volume_ml", c.volume_ml},
                            {"thinned", c.thinned},
                            {"meshed", c.meshed}});
    organs.push_back(
        {{"organ", organ},
         {"path", assemble_path_name(r.path)},
         {"fallback_reason", r.fallback_reason},
         {"mask_closing_voxels", r.mask_closing_voxels},
         {"mask_seam_fill", r.mask_seam_fill},
         {"mask_closing_thinned", r.mask_closing_thinned},
         {"mask_grid_voxel_mm", r.mask_grid_voxel_mm},
         {"mask_grid_voxels", r.mask_grid_voxels},
         {"mask_candidates", candidates},
         {"mask_snapped_vertices", r.snapped_vertices},
         {"mask_snap_max_move_mm", r.snap_max_move_mm},
         {"spheres", parts.size()},
         {"static_vertices", r.static_vertices},
         {"loops", r.loops},
         {"seams", r.seams},
         {"junction_holes", r.junction_holes},
         {"stitched_triangles", r.stitched_triangles},
         {"untangled_pairs", r.untangled_pairs},
         {"untangle_max_move_mm", r.untangle_max_move_mm},
         {"stitch_tangled_pairs", r.stitch_tangled_pairs},
         {"stitch_zipped_min_angle_deg", r.stitch_zipped_min_angle_deg},
         {"stitch_resurfaced", r.stitch_resurfaced},
         {"stitch_resurface_closing_voxels", r.stitch_resurface_closing_voxels},
         {"triangles", r.surface.triangles.size()},
         {"vertices", r.surface.vertices_lps_mm.size()},
         {"volume_ml", r.volume_mm3 / 1000.0},
         {"partial_meshes_volume_ml", partial_ml},
         {"contact_gap",
          {{"volume_ml", r.contact_gap.volume_mm3 / 1000.0},
           {"median_mm", r.contact_gap.median_mm},
           {"max_mm", r.contact_gap.max_mm},
           {"static_vertices", r.contact_gap.static_vertices}}},
         {"volume_vs_parts_and_gap_pct", 100.0 * (r.volume_mm3 - r.partial_volume_sum_mm3 - r.contact_gap.volume_mm3) /
                                             (r.partial_volume_sum_mm3 + r.contact_gap.volume_mm3)},
         {"distance_to_partial_meshes_mm", {{"max", to_parts.max_mm}, {"mean", to_parts.mean_mm}}},
         {"distance_from_partial_meshes_max_mm", back_mm},
         {"seam_dihedral_deg",
          {{"seam_median", r.dihedral.seam_median_deg},
           {"seam_p95", r.dihedral.seam_p95_deg},
           {"rest_median", r.dihedral.rest_median_deg},
           {"rest_p95", r.dihedral.rest_p95_deg},
           {"seam_edges", r.dihedral.seam_edges},
           {"rest_edges", r.dihedral.rest_edges}}},
         {"validation", to_json(v)},
         {"time_s", r.wall_s}});
    data.surfaces.push_back(std::move(r.surface));
    part.report(1.0);
  }
  ctx.metric("organs", organs);
}

}  // namespace psm
