#include "stages/preprocess/preprocess_stage.h"

#include "export/preview.h"
#include "pipeline/errors.h"
#include "pipeline/pipeline_data.h"
#include "stages/ingest/read_exam.h"
#include "stages/preprocess/preprocess.h"

namespace psm {

void PreprocessStage::check_preconditions(const PipelineData& data) const {
  if (!data.exam) throw PreconditionError("preprocess needs an exam (run ingest first)");
  if (data.seeds.empty()) throw PreconditionError("preprocess needs seeds (run ingest first)");
}

void PreprocessStage::run(PipelineData& data, StageContext& ctx) const {
  PreprocessResult r = preprocess(*data.exam, data.seeds, data.config.preprocess, ctx.progress().sub(0.0, 0.9));
  const Grid& g = r.volume.grid;
  ctx.metric("roi_in_exam", {{"lo", r.roi_in_exam.lo}, {"hi", r.roi_in_exam.hi}});
  ctx.metric("roi_growth_steps", r.roi_growth_steps);
  ctx.metric("work_grid", {{"size", g.size}, {"spacing_mm", g.spacing_mm}, {"origin_lps_mm", g.origin_mm}});
  ctx.metric("work_voxels", g.voxel_count());
  ctx.metric("exam_voxels", data.exam->image.grid.voxel_count());
  ctx.metric("smoothing", {{"iterations", r.smooth.iterations},
                           {"time_step", r.smooth.time_step},
                           {"conductance", r.smooth.conductance},
                           {"mean_abs_change", r.smooth.mean_abs_change}});
  if (data.config.output.write_work_volume) {
    write_volume(r.volume, ctx.output_dir() / "work_volume.nrrd");
    ctx.output("work_volume.nrrd");
  }
  if (data.config.output.write_previews) {
    PreviewOptions view;
    view.auto_window = data.exam->info.modality != Modality::CT;
    const Seed& first = data.seeds.front().points.front();
    write_png(render_preview(r.volume, data.seeds, first.lps_mm, view), ctx.output_dir() / "preview_preprocess.png");
    ctx.output("preview_preprocess.png");
  }
  data.work_volume = std::move(r.volume);
  data.work_roi_in_exam = r.roi_in_exam;
  ctx.progress().report(1.0);
}

}  // namespace psm
