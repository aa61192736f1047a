#pragma once
#include "pipeline/stage.h"

namespace psm {

//! Volumetric meshes with TetGen (tetgen_mesh.h) from the assemble stage's validated surfaces: one conforming mesh
//! with a region per organ, or one mesh per organ (tetrahedralize.multi_organ). Each mesh is checked by the
//! independent quality module (stages/validate/tet_quality.h: inverted elements, dihedral angles, radius-edge ratio,
//! boundary conformity, volume against the surface) and written as VTK XML (.vtu), Gmsh 2.2 (.msh) and TetGen
//! (.node/.ele) in LPS mm into tet/. A missed quality target is a warning with the numbers; inverted or zero-volume
//! elements and a non-conforming boundary are errors.
class TetrahedralizeStage final : public Stage {
 public:
  std::string name() const override { return "tetrahedralize"; }
  std::string summary() const override {
    return "quality tetrahedral meshes of the organ surfaces (TetGen), checked and written as .vtu/.msh/.node";
  }
  void check_preconditions(const PipelineData& data) const override;
  void run(PipelineData& data, StageContext& ctx) const override;
};

}  // namespace psm
