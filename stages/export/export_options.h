#pragma once
// Options of the export stage: which asset files to write and how (stages/export/export_stage.h lists the layout).
#include <string>
#include <vector>

#include "export/surface_io.h"
#include "pipeline/params.h"

namespace psm {

//! Gravity of the SOFA scene, in the patient's frame.
enum class SceneGravity {
  Inferior,   //!< upright patient: towards -S
  Posterior,  //!< supine patient on a CT/MR table: towards +P
};

struct ExportOptions {
  std::string asset_name = "organs";  //!< file stem of the .glb files and the SOFA scene
  bool gltf = true;                   //!< <asset>.glb: glTF 2.0 binary, one node per organ, normals
  bool draco = true;                  //!< also <asset>_draco.glb with KHR_draco_mesh_compression
  int draco_position_bits = 14;       //!< position quantisation, on one grid shared by all organs
  int draco_normal_bits = 10;
  bool surfaces = true;                            //!< surfaces/<organ>.obj, .stl, .ply
  SurfaceFrame surface_frame = SurfaceFrame::LPS;  //!< frame of the numbers in those files (named in their headers)
  bool volume_formats = true;  //!< tet/<mesh>.vtk, _msh41.msh, .mesh, .inp next to the tetrahedralize stage's files
  bool sofa = true;            //!< sofa/<asset>.scn with per-organ .msh and .obj
  double sofa_fixed_band_mm = 10.0;  //!< SOFA: nodes within this distance of an organ's highest point are fixed
  SceneGravity sofa_gravity = SceneGravity::Posterior;
  bool manifest = true;  //!< asset.json (+ asset.schema.json): every file, organ, frame, material and hash

  std::vector<Param> params() {
    return {text("asset_name", asset_name, "file stem of the .glb files and the SOFA scene"),
            flag("gltf", gltf, "write <asset>.glb (glTF 2.0 binary, metres, +Y up)"),
            flag("draco", draco, "also write <asset>_draco.glb (Draco-compressed)"),
            integer("draco_position_bits", draco_position_bits, 8, 30, "bits",
                    "Draco position quantisation (one grid for all organs)"),
            integer("draco_normal_bits", draco_normal_bits, 2, 30, "bits", "Draco normal quantisation"),
            flag("surfaces", surfaces, "write surfaces/<organ>.obj, .stl and .ply"),
            choice("surface_frame", surface_frame, {{SurfaceFrame::LPS, "LPS"}, {SurfaceFrame::RAS, "RAS"}},
                   "frame of the OBJ/STL/PLY coordinates (written as SPACE=... in each header, as 3D Slicer does)"),
            flag("volume_formats", volume_formats, "write the tet meshes also as .vtk, Gmsh 4.1, MEDIT and Abaqus"),
            flag("sofa", sofa, "write a SOFA scene (sofa/<asset>.scn) with per-organ meshes"),
            real("sofa_fixed_band_mm", sofa_fixed_band_mm, 0.0, 1000.0, "mm",
                 "SOFA: fix the nodes within this distance of each organ's highest (superior) point"),
            choice("sofa_gravity", sofa_gravity,
                   {{SceneGravity::Posterior, "posterior"}, {SceneGravity::Inferior, "inferior"}},
                   "SOFA gravity: posterior (supine patient) or inferior (upright)"),
            flag("manifest", manifest, "write asset.json (files, organs, frames, materials, hashes)")};
  }
};

}  // namespace psm
