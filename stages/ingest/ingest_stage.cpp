#include "stages/ingest/ingest_stage.h"

#include <algorithm>
#include <cmath>

#include "pipeline/errors.h"
#include "pipeline/limits.h"
#include "pipeline/pipeline_data.h"
#include "stages/ingest/read_exam.h"
#include "stages/ingest/read_seeds.h"

namespace psm {
namespace {

nlohmann::json grid_json(const Grid& g) {
  return {{"size", g.size},
          {"spacing_mm", g.spacing_mm},
          {"origin_lps_mm", g.origin_mm},
          {"direction_columns", {{g.direction[0][0], g.direction[1][0], g.direction[2][0]},
                                 {g.direction[0][1], g.direction[1][1], g.direction[2][1]},
                                 {g.direction[0][2], g.direction[1][2], g.direction[2][2]}}}};
}

}  // namespace

void IngestStage::check_preconditions(const PipelineData& data) const {
  if (data.inputs.exam.empty()) throw PreconditionError("ingest: no exam given");
  if (data.inputs.seed_files.empty() && data.inputs.seed_args.empty())
    throw InvalidSeeds("no seeds given: pass --seeds FILE (.mrk.json or .csv) or --seed organ:x,y,z");
}

void IngestStage::run(PipelineData& data, StageContext& ctx) const {
  const IngestOptions& options = data.config.ingest;
  // Seeds first: they are cheap to read, and a typo in them should not wait for a large exam to load.
  SeedSet seeds;
  for (const auto& f : data.inputs.seed_files) merge_seeds(seeds, read_seed_file(f, data.inputs.organ));
  for (const auto& a : data.inputs.seed_args) {
    OrganSeeds s = parse_seed_arg(a, data.inputs.seed_arg_frame);
    if (data.inputs.organ) s.organ = *data.inputs.organ;
    merge_seeds(seeds, {s});
  }
  ctx.progress().report(0.05);
  // The memory budget is checked on the header, before the voxels are allocated: a huge or hostile header is refused
  // with the estimate instead of taking the machine's memory.
  MemoryEstimate estimate;
  const PreprocessOptions& pre = data.config.preprocess;
  const auto check = [&](const Grid& grid, int stored_bytes) {
    Vec3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
    for (const auto& o : seeds)
      for (const auto& p : o.points)
        for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p.lps_mm[a]), hi[a] = std::max(hi[a], p.lps_mm[a]);
    const bool crop = pre.crop.enabled && lo[0] <= hi[0] && std::isfinite(lo[0] + lo[1] + lo[2] + hi[0] + hi[1] + hi[2]);
    const double spacing = pre.resample.enabled ? pre.resample.target_spacing_mm : -1.0;
    const std::int64_t work = work_voxels_estimate(grid, crop, lo, hi, pre.crop.margin_mm, spacing);
    estimate = estimate_run_memory(grid, stored_bytes, work, mask_grid_max_voxels(data.config.assemble));
    check_memory_estimate(estimate, data.config.limits, "the exam " + data.inputs.exam.string());
  };
  Exam exam = read_exam(data.inputs.exam, options, check);
  ctx.metric("memory_estimate_mb", {{"peak", estimate.peak_mb()},
                                    {"ingest", estimate.ingest_mb},
                                    {"preprocess", estimate.preprocess_mb},
                                    {"segment", estimate.segment_mb},
                                    {"assemble", estimate.assemble_mb},
                                    {"tetrahedralize", estimate.tetrahedralize_mb},
                                    {"work_voxels", estimate.work_voxels}});
  ctx.progress().report(0.9);
  validate_seeds(seeds, exam, options);

  const auto [lo, hi] = std::minmax_element(exam.image.voxels.begin(), exam.image.voxels.end());
  ctx.metric("format", exam.info.format);
  ctx.metric("modality", modality_name(exam.info.modality));
  ctx.metric("modality_source", exam.info.modality_source);
  ctx.metric("stored_pixel_type", exam.info.stored_pixel_type);
  ctx.metric("rescale", {{"slope", exam.info.rescale_slope}, {"intercept", exam.info.rescale_intercept}});
  ctx.metric("grid", grid_json(exam.image.grid));
  ctx.metric("intensity_range", {*lo, *hi});
  if (exam.info.format == "dicom")
    ctx.metric("dicom", {{"series_instance_uid", exam.info.series_instance_uid},
                         {"study_instance_uid", exam.info.study_instance_uid},
                         {"patient_id", exam.info.patient_id},
                         {"manufacturer", exam.info.manufacturer},
                         {"series_description", exam.info.series_description},
                         {"files", exam.info.file_count}});
  nlohmann::json organs = nlohmann::json::array();
  for (const auto& o : seeds) {
    nlohmann::json pts = nlohmann::json::array();
    for (const auto& p : o.points) {
      const Vec3 ijk = exam.image.grid.lps_to_index(p.lps_mm);
      pts.push_back({{"label", p.label}, {"lps_mm", p.lps_mm}, {"ijk", ijk}});
    }
    organs.push_back({{"organ", o.organ}, {"source", o.source}, {"points", pts}});
  }
  ctx.metric("seeds", organs);

  std::filesystem::create_directories(ctx.output_dir() / "seeds");
  for (const auto& o : seeds) {
    const std::string rel = "seeds/" + o.organ + "_seeds.mrk.json";
    write_markups_json(o, ctx.output_dir() / rel);
    ctx.output(rel);
  }
  if (data.config.output.write_exam) {
    write_volume(exam.image, ctx.output_dir() / "exam.nii.gz");
    ctx.output("exam.nii.gz");
  }
  data.exam = std::move(exam);
  data.seeds = std::move(seeds);
  ctx.progress().report(1.0);
}

}  // namespace psm
