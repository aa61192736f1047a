#include "stages/segment/segment_stage.h"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "export/ply.h"
#include "export/preview.h"
#include "pipeline/errors.h"
#include "pipeline/sys_error.h"
#include "pipeline/pipeline_data.h"
#include "pipeline/text.h"
#include "stages/ingest/read_exam.h"
#include "stages/segment/deform.h"
#include "stages/segment/organ_mask.h"
#include "stages/segment/rasterize.h"

namespace psm {
namespace {

const char* kLabelLegend = "label: 0 free, 1 solitary, 2 flipping, 3 mesh-intersecting, 4 static";

nlohmann::json counts_json(const LabelCounts& c) {
  return {{"free", c.free}, {"solitary", c.solitary}, {"flipping", c.flipping},
          {"mesh_intersecting", c.mesh_intersecting}, {"static", c.fixed}};
}

nlohmann::json history_json(const DeformResult& r) {
  nlohmann::json h = nlohmann::json::array();
  for (const IterationRecord& it : r.history)
    h.push_back({{"iteration", it.iteration},
                 {"search_length_mm", it.search_length_mm},
                 {"mean_displacement_mm", it.mean_displacement_mm},
                 {"max_displacement_mm", it.max_displacement_mm},
                 {"p99_displacement_mm", it.p99_displacement_mm},
                 {"volume_ml", it.volume_ml},
                 {"volume_change_rel", it.volume_change_rel},
                 {"labels", counts_json(it.labels)},
                 {"border_hits", it.border_hits},
                 {"newly_static", it.newly_static},
                 {"guard_reverted", it.guard_reverted},
                 {"guard_static", it.guard_static},
                 {"guard_frozen", it.guard_frozen},
                 {"contact_moved", it.contact_moved},
                 {"contact_gap_mm", it.contact_gap_mm},
                 {"guard_rounds", it.guard_rounds}});
  return h;
}

//! The per-iteration times, for report.json (the run log): history.json holds no clock time, so the same inputs give
//! the same bytes.
nlohmann::json iteration_times_json(const DeformResult& r) {
  nlohmann::json h = nlohmann::json::array();
  for (const IterationRecord& it : r.history)
    h.push_back({{"iteration", it.iteration},
                 {"wall_s", it.wall_s},
                 {"mesh_steps_s", it.mesh_steps_s},
                 {"intermesh_s", it.intermesh_s},
                 {"guard_s", it.guard_s},
                 {"search_cpu_s", it.search_cpu_s},
                 {"checks_cpu_s", it.checks_cpu_s},
                 {"solve_cpu_s", it.solve_cpu_s}});
  return h;
}

PlyMesh to_ply(const QuadSphere& sphere, const DeformedMesh& m, const std::string& organ) {
  PlyMesh p;
  p.mesh.organ = organ;
  p.mesh.vertices_lps_mm = m.positions_lps_mm;
  p.mesh.triangles = sphere.triangles;
  p.vertex_labels.reserve(m.labels.size());
  for (VertexLabel l : m.labels) p.vertex_labels.push_back(static_cast<std::uint8_t>(l));
  p.label_legend = kLabelLegend;
  return p;
}

//! Keeps the inflation snapshots for PipelineData::inflation in bounded memory while the number of iterations is not
//! known yet: every stride-th iteration (the stride doubles whenever more than kCandidates are kept) and the latest.
//! pick() then chooses, among the initial spheres and those, the iterations nearest to evenly spaced targets.
class InflationSampler {
 public:
  void observe(int iteration, const std::vector<DeformedMesh>& meshes) {
    latest_ = capture(iteration, meshes);
    if (iteration % stride_ != 0) return;
    kept_.push_back(latest_);
    if (kept_.size() <= kCandidates) return;
    stride_ *= 2;
    std::erase_if(kept_, [&](const InflationSnapshot& s) { return s.iteration % stride_ != 0; });
  }

  //! The initial spheres, then up to count - 1 observed iterations ending with the last one.
  std::vector<InflationSnapshot> pick(const DeformResult& r, const std::vector<SphereSeed>& seeds, int count) {
    InflationSnapshot first;
    for (const DeformedMesh& m : r.meshes)
      first.positions_lps_mm.push_back(
          place_sphere(r.sphere, seeds[static_cast<std::size_t>(m.seed_index)].centre_lps_mm, m.initial_radius_mm));
    std::vector<InflationSnapshot> all{std::move(first)};
    for (InflationSnapshot& s : kept_)
      if (s.iteration != latest_.iteration) all.push_back(std::move(s));
    if (latest_.iteration > 0) all.push_back(std::move(latest_));
    std::vector<InflationSnapshot> out;
    const int last = all.back().iteration;
    for (int k = 0; k < count; ++k) {
      const double target = count > 1 ? static_cast<double>(last) * k / (count - 1) : last;
      std::size_t best = 0;
      for (std::size_t i = 1; i < all.size(); ++i)
        if (std::abs(all[i].iteration - target) < std::abs(all[best].iteration - target)) best = i;
      if (out.empty() || out.back().iteration < all[best].iteration) out.push_back(all[best]);
    }
    return out;
  }

 private:
  static constexpr std::size_t kCandidates = 12;

  static InflationSnapshot capture(int iteration, const std::vector<DeformedMesh>& meshes) {
    InflationSnapshot s{iteration, {}};
    for (const DeformedMesh& m : meshes) s.positions_lps_mm.push_back(m.positions_lps_mm);
    return s;
  }

  int stride_ = 1;
  std::vector<InflationSnapshot> kept_;
  InflationSnapshot latest_;
};

}  // namespace

FeatureOptions feature_options_for(FeatureProfile profile, Modality modality, const FeatureOptions& configured) {
  if (profile == FeatureProfile::Custom) return configured;
  FeatureOptions f = configured;
  f.window = f.percentile = f.gradient = f.gmm = false;
  f.combine = FeatureCombine::Any;
  if (profile == FeatureProfile::Thesis) {
    f.window = true;
    return f;
  }
  // Auto: one documented default per modality (README "Segmentation defaults").
  (void)modality;
  // The measured ablation (README "Segmentation defaults"): the robust percentile window, widened, with speckle
  // rejected by the search's persistence rule; the gradient predicate fired inside organs on every fixture.
  f.percentile = true;
  return f;
}

void SegmentStage::check_preconditions(const PipelineData& data) const {
  if (!data.exam) throw PreconditionError("segment needs an exam (run ingest first)");
  if (data.seeds.empty()) throw PreconditionError("segment needs seeds (run ingest first)");
  if (!data.work_volume) throw PreconditionError("segment needs the work volume (run preprocess first)");
}

void SegmentStage::run(PipelineData& data, StageContext& ctx) const {
  const Volume& work = *data.work_volume;
  const Exam& exam = *data.exam;
  DeformOptions options = data.config.segment.deform;
  options.features = feature_options_for(data.config.segment.profile, exam.info.modality, options.features);
  for (int a = 0; a < 3; ++a)  // the exam's voxel, for edge localisation across thick slices
    for (int c = 0; c < 3; ++c)
      options.search.acquisition_axes_mm[a][c] = exam.image.grid.direction[c][a] * exam.image.grid.spacing_mm[a];
  if (data.config.segment.profile == FeatureProfile::Thesis) {
    options.search.skip_bright_mm = 0.0;
    options.search.persist_voxels = 0.0;
    options.search.edge_refine_voxels = 0.0;
    options.search.step_edge_sigmas = 0.0;
    options.iteration.inflate_solitary = false;
    options.iteration.contact_closing = false;
    options.iteration.guard_freeze_after = 0;
    options.iteration.tangential_relaxation = 0.0;
    options.iteration.laplacian_damping = 0.0;
    options.laplacian.constraint_weight = 1.0;
    options.iteration.convergence = ConvergenceMeasure::Mean;
  }

  data.organs.clear();
  std::vector<SphereSeed> seeds;
  std::vector<std::string> stems;
  for (const OrganSeeds& o : data.seeds) {
    const auto organ = static_cast<std::int32_t>(data.organs.size());
    data.organs.push_back(o.organ);
    stems.push_back(file_stem(o.organ));
    for (const Seed& s : o.points) seeds.push_back({organ, s.lps_mm});
  }
  // k-th sphere of its organ, for file names
  std::vector<int> index_in_organ(seeds.size());
  {
    std::vector<int> next(data.organs.size(), 0);
    for (std::size_t i = 0; i < seeds.size(); ++i) index_in_organ[i] = next[seeds[i].organ]++;
  }
  auto mesh_name = [&](std::size_t m) {
    return stems[seeds[m].organ] + "_" + std::to_string(index_in_organ[m]) + ".ply";
  };

  const auto seg_dir = ctx.output_dir() / "segment";
  std::filesystem::create_directories(seg_dir);
  InflationSampler inflation;
  QuadSphere dump_sphere;
  if (data.config.output.dump_iterations) dump_sphere = make_quad_sphere(options.sphere.side);
  const IterationObserver observer = [&](const IterationRecord& rec, const std::vector<DeformedMesh>& meshes) {
    inflation.observe(rec.iteration + 1, meshes);  // records count from 0, snapshots from the initial spheres
    if (data.config.output.dump_iterations) {
      char folder[32];
      std::snprintf(folder, sizeof folder, "%04d", rec.iteration);
      const auto dir = seg_dir / "iterations" / folder;
      std::filesystem::create_directories(dir);
      for (std::size_t m = 0; m < meshes.size(); ++m)
        write_ply(to_ply(dump_sphere, meshes[m], data.organs[meshes[m].organ]), dir / mesh_name(m));
    }
  };

  DeformResult r = deform(work, seeds, static_cast<int>(data.organs.size()), options, ctx.progress().sub(0.0, 0.85),
                          observer);
  if (data.config.output.dump_iterations) ctx.output("segment/iterations/");

  for (std::size_t m = 0; m < r.meshes.size(); ++m) {
    write_ply(to_ply(r.sphere, r.meshes[m], data.organs[r.meshes[m].organ]), seg_dir / mesh_name(m));
    ctx.output("segment/" + mesh_name(m));
  }
  {
    nlohmann::json doc = {{"iterations", r.iterations},
                          {"converged", r.converged},
                          {"convergence_measure", convergence_measure_name(r.convergence_measure)},
                          {"convergence_threshold", r.convergence_threshold},
                          {"history", history_json(r)}};
    errno = 0;
    std::ofstream f(seg_dir / "history.json");
    f << doc.dump(1) << "\n";
    f.close();
    if (!f) throw OutputError("cannot write " + (seg_dir / "history.json").string() + ": " + system_reason());
    ctx.output("segment/history.json");
  }

  // One mask per organ on the exam's original grid.
  data.organ_masks.clear();
  nlohmann::json organs = nlohmann::json::array();
  for (std::size_t o = 0; o < data.organs.size(); ++o) {
    std::vector<SurfaceMesh> closed, others;
    nlohmann::json radii = nlohmann::json::array();
    LabelCounts labels;
    for (const DeformedMesh& m : r.meshes)
      if (static_cast<std::size_t>(m.organ) == o) {
        closed.push_back({data.organs[o], m.positions_lps_mm, r.sphere.triangles});
        radii.push_back(m.initial_radius_mm);
        for (VertexLabel l : m.labels) labels.add(l);
      } else {
        others.push_back({data.organs[m.organ], m.positions_lps_mm, r.sphere.triangles});
      }
    OrganMaskResult om = organ_mask(
        closed, exam.image.grid,
        {.seam_gap_mm = data.config.segment.seam_gap_voxels * work.grid.min_spacing_mm(),
         .exclude = &others,
         .threads = options.iteration.threads});
    Mask& mask = om.mask;
    const std::int64_t voxels = om.union_voxels + om.seam_voxels;
    const Vec3 s = exam.image.grid.spacing_mm;
    double mesh_ml = 0.0;
    for (const SurfaceMesh& c : closed) mesh_ml += enclosed_volume_mm3(c) / 1000.0;
    const std::string file = stems[o] + "_mask.nii.gz";
    write_mask(mask, ctx.output_dir() / file);
    ctx.output(file);
    organs.push_back({{"organ", data.organs[o]},
                      {"spheres", closed.size()},
                      {"initial_radii_mm", radii},
                      {"features", describe(r.feature_models[o])},
                      {"feature_model", to_json(r.feature_models[o])},
                      {"final_labels", counts_json(labels)},
                      {"mask", file},
                      {"mask_voxels", voxels},
                      {"mask_seam_voxels", om.seam_voxels},
                      {"mask_volume_ml", static_cast<double>(voxels) * s[0] * s[1] * s[2] / 1000.0},
                      {"mesh_volume_ml", mesh_ml}});
    data.organ_masks.push_back(std::move(mask));
  }
  ctx.metric("organs", organs);
  ctx.metric("iterations", r.iterations);
  ctx.metric("converged", r.converged);
  ctx.metric("vertices", static_cast<std::int64_t>(r.sphere.unit_positions.size() * r.meshes.size()));
  ctx.metric("deform_wall_s", r.wall_s);
  ctx.metric("organ_contact_pairs", r.organ_contacts.size());
  double search = 0, checks = 0, solve = 0, inter = 0, guard = 0;
  for (const auto& it : r.history) {
    search += it.search_cpu_s, checks += it.checks_cpu_s, solve += it.solve_cpu_s;
    inter += it.intermesh_s, guard += it.guard_s;
  }
  ctx.metric("time_s", {{"search_cpu", search}, {"checks_cpu", checks}, {"solve_cpu", solve},
                        {"intermesh", inter}, {"guard", guard}});
  ctx.metric("iteration_times_s", iteration_times_json(r));
  if (!r.converged)
    ctx.warn("not converged after " + std::to_string(r.iterations) +
             " iterations (segment.iteration.max_iterations); the meshes are the last iteration's");

  if (data.config.output.write_previews) {
    static const std::array<std::array<std::uint8_t, 3>, 6> colours{
        {{0, 255, 0}, {0, 200, 255}, {255, 0, 255}, {255, 255, 0}, {255, 128, 0}, {128, 128, 255}}};
    std::vector<MaskOverlay> overlays;
    for (std::size_t o = 0; o < data.organ_masks.size(); ++o)
      overlays.push_back({&data.organ_masks[o], colours[o % colours.size()]});
    PreviewOptions view;
    view.auto_window = exam.info.modality != Modality::CT;
    const Seed& first = data.seeds.front().points.front();
    write_png(render_preview(work, data.seeds, first.lps_mm, view, overlays), ctx.output_dir() / "preview_segment.png");
    ctx.output("preview_segment.png");
  }
  data.inflation = inflation.pick(r, seeds, kInflationSnapshots);
  data.segmentation = std::move(r);
  ctx.progress().report(1.0);
}

}  // namespace psm
