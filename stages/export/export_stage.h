#pragma once
#include "pipeline/stage.h"

namespace psm {

//! The simulator-ready asset folder from the assemble stage's surfaces and the tetrahedralize stage's meshes:
//!  * <asset>.glb and <asset>_draco.glb (export/gltf.h): glTF 2.0, metres, +Y up, one node per organ, the exact
//!    transform back to scanner LPS mm and the exam's identifiers in asset.extras;
//!  * surfaces/<organ>.obj, .stl, .ply (export/surface_io.h) in LPS or RAS mm, the frame in each header;
//!  * tet/<mesh>.vtk, <mesh>_msh41.msh, <mesh>.mesh, <mesh>.inp (export/volume_mesh_io.h) beside the tetrahedralize
//!    stage's .vtu, .msh (2.2), .node/.ele/.face;
//!  * sofa/<asset>.scn with sofa/<organ>.msh and .obj (simulator_adapters/sofa_scene.h);
//!  * asset.json + asset.schema.json (simulator_adapters/asset_manifest.h): every file with role, size and SHA-256,
//!    per organ colour, material, surface and tet statistics, LODs; frames and units.
//! Only this stage converts out of LPS millimetres.
class ExportStage final : public Stage {
 public:
  std::string name() const override { return "export"; }
  std::string summary() const override {
    return "the asset folder: glTF/Draco, OBJ/STL/PLY, volume formats, SOFA scene, asset.json manifest";
  }
  void check_preconditions(const PipelineData& data) const override;
  void run(PipelineData& data, StageContext& ctx) const override;
};

}  // namespace psm
