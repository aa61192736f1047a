#pragma once
#include <cstddef>
#include <string>

#include "pipeline/mesh.h"
#include "pipeline/stage.h"

namespace psm {

//! Volumetric meshes with TetGen (tetgen_mesh.h) from the assemble stage's validated surfaces: one conforming mesh
//! with a region per organ, or one mesh per organ (tetrahedralize.multi_organ). Each mesh is checked by the
//! independent quality module (stages/validate/tet_quality.h: inverted elements, dihedral angles, radius-edge ratio,
//! boundary conformity, volume against the surface) and written as VTK XML (.vtu), Gmsh 2.2 (.msh) and TetGen
//! (.node/.ele) in LPS mm into tet/. A missed quality target is a warning with the numbers; inverted or zero-volume
//! elements and a non-conforming boundary are errors.
//! File stem of tet mesh `mesh` among `mesh_count` meshes in tet/: "organs" for one mesh holding several organs, else
//! the organ's file stem. The export stage writes its extra formats under the same stem.
std::string tet_mesh_file_stem(const TetMesh& mesh, std::size_t mesh_count);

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
