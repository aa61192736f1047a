#pragma once
#include "pipeline/stage.h"

namespace psm {

//! Crops to the seeds' region of interest, resamples to isotropic voxels and smooths (edge-preserving).
//! Fills PipelineData::work_volume and ::work_roi_in_exam.
class PreprocessStage final : public Stage {
 public:
  std::string name() const override { return "preprocess"; }
  std::string summary() const override {
    return "crop to a region of interest around the seeds, resample isotropic (trilinear), anisotropic diffusion";
  }
  void check_preconditions(const PipelineData& data) const override;
  void run(PipelineData& data, StageContext& ctx) const override;
};

}  // namespace psm
