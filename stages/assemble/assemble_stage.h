#pragma once
#include "pipeline/stage.h"

namespace psm {

//! One watertight surface per organ (METHOD.md §4): the organ's partial meshes from the segment stage lose their
//! static vertices and are stitched (or, when that fails validation, united by the fallback; assemble.h), every
//! result is validated (stages/validate/surface_validation.h) and must be a valid organ surface. Writes
//! <organ>_surface.ply (LPS mm) and <organ>_surface_mask.nii.gz (voxel centres inside the surface, on the exam's
//! original grid); report.json carries per organ the path taken, the fallback's reason, the validation report, the
//! distance to the partial meshes and the seam's dihedral angles. Fills PipelineData::surfaces.
class AssembleStage final : public Stage {
 public:
  std::string name() const override { return "assemble"; }
  std::string summary() const override {
    return "one validated watertight surface per organ: static vertices removed, meshes stitched, seam smoothed";
  }
  void check_preconditions(const PipelineData& data) const override;
  void run(PipelineData& data, StageContext& ctx) const override;
};

}  // namespace psm
