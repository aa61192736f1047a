#pragma once
#include "pipeline/stage.h"
#include "pipeline/volume.h"
#include "stages/segment/deform_options.h"

namespace psm {

//! The feature predicates the segment stage uses for `profile` on an exam of `modality`: Custom returns `configured`,
//! Thesis the min/max window alone, Auto the documented default of the modality (CT, MR; Unknown = MR's, which
//! assumes nothing about absolute intensities). Non-predicate fields (GMM settings, percentiles) come from
//! `configured`.
FeatureOptions feature_options_for(FeatureProfile profile, Modality modality, const FeatureOptions& configured);

//! Inflates one quad-sphere per seed inside the work volume (METHOD.md §1-3) and writes, per organ, the deformed
//! meshes with per-vertex labels (segment/<organ>_<k>.ply), the iteration history (segment/history.json) and the
//! voxel mask on the exam's original grid (<organ>_mask.nii.gz). Fills PipelineData::organs, ::segmentation and
//! ::organ_masks.
class SegmentStage final : public Stage {
 public:
  std::string name() const override { return "segment"; }
  std::string summary() const override {
    return "inflate one deformable quad-sphere per seed to the organ boundary; meshes, history and organ masks";
  }
  void check_preconditions(const PipelineData& data) const override;
  void run(PipelineData& data, StageContext& ctx) const override;
};

}  // namespace psm
