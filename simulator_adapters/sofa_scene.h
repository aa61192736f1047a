#pragma once
// SOFA scene (.scn, XML) for an asset folder: one deformable body per organ, linear-elastic corotational FEM on the
// organ's tetrahedra, a visual surface carried along by a barycentric mapping.
//
// Target: SOFA v24.06 to v26.06 (component names as in those releases; FixedProjectiveConstraint is the v24.06 name of
// FixedConstraint, whose old name was removed in v25.06). SOFA's master branch (2026, PR #6117) renames
// EulerImplicitSolver to EulerImplicitIntegrationScheme; a scene for that release will need the new name.
//
// Units: the scene is in SI (m, kg, s; N, Pa). Meshes stay in LPS millimetres on disk; every loader scales them by
// 0.001 (scale3d), so positions are metres along the LPS axes (+x left, +y posterior, +z superior). youngModulus is in
// Pa and massDensity in kg/m^3 exactly as in the material table, gravity in m/s^2 along LPS axes, dt in s.
//
// Per body:  Node <organ>: EulerImplicitSolver, CGLinearSolver, MeshGmshLoader (the organ's MSH 2.2 file),
//            TetrahedronSetTopologyContainer, TetrahedronSetGeometryAlgorithms, MechanicalObject, DiagonalMass
//            (massDensity) or UniformMass (totalMass = density x volume), TetrahedronFEMForceField (method="large"),
//            FixedProjectiveConstraint (indices), and a child Node "visual": MeshOBJLoader (the organ's OBJ, which must
//            be in LPS), OglModel, BarycentricMapping.
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/mesh.h"
#include "simulator_adapters/materials.h"

namespace psm {

//! One organ of the scene.
struct SofaBody {
  std::string name;                   //!< organ name (the Node name is this, sanitised to [A-Za-z0-9_])
  std::filesystem::path volume_msh;   //!< MSH 2.2 with this organ's tets only (LPS mm); relative = to the scene folder
  std::filesystem::path surface_obj;  //!< OBJ in LPS mm for the visual node; empty = no visual node
  Material material;
  std::array<float, 4> colour_rgba{0.8f, 0.3f, 0.3f, 1.0f};  //!< OglModel colour, components in [0, 1]
  //! Zero-based node indices (MSH node order) to fix; when non-empty they replace SofaOptions::fixed.
  std::vector<std::int32_t> fixed_nodes;
};

struct SofaSceneInput {
  std::vector<SofaBody> bodies;
};

enum class SofaMass { Diagonal, Uniform };
enum class SofaFixed {
  None,          //!< no FixedProjectiveConstraint (the body falls freely)
  SuperiorBand,  //!< nodes whose S (LPS z) is within fixed_band_mm of the body's highest node
};

struct SofaOptions {
  double time_step_s = 0.01;  //!< root dt
  //! Gravity in the LPS axes, m/s^2. Default: upright patient (towards inferior, -S). A supine patient on a CT table:
  //! {0, +9.81, 0} (towards posterior).
  Vec3 gravity_lps_m_s2{0.0, 0.0, -9.81};
  SofaFixed fixed = SofaFixed::SuperiorBand;
  double fixed_band_mm = 10.0;  //!< for SuperiorBand; >= 0 (0 fixes the highest node(s) only)
  SofaMass mass = SofaMass::Diagonal;
  double rayleigh_stiffness = 0.1, rayleigh_mass = 0.1;  //!< EulerImplicitSolver damping
  int cg_iterations = 25;                                //!< CGLinearSolver
  double cg_tolerance = 1e-9, cg_threshold = 1e-9;
};

//! What was written for one body.
struct SofaBodySummary {
  std::string node_name;
  std::string msh_file, obj_file;  //!< as written in the scene (relative to its folder, '/' separated; obj may be "")
  std::size_t nodes = 0, tets = 0, fixed_nodes = 0;
  double volume_mm3 = 0;  //!< sum of the tets' absolute volumes
  double mass_kg = 0;     //!< density x volume
};

struct SofaSceneResult {
  std::vector<SofaBodySummary> bodies;
  std::vector<std::string> required_plugins;  //!< the RequiredPlugin names written, sorted
};

//! Writes the scene to `file` (atomically). Reads each body's MSH (read_msh22) to count nodes, select the fixed nodes
//! and compute volume and mass. Filenames in the scene are relative to the scene's folder.
//! \throw psm::InvalidInput for no bodies, an invalid material or colour, a MSH without tets or with tets of several
//! physical groups (regions), a missing OBJ or one
//! that declares SPACE=RAS, a fixed index out of range, or options out of range (dt <= 0, band < 0, iterations < 1);
//! psm::InputNotFound / psm::IoError from reading the MSH; psm::OutputError when the file cannot be written.
SofaSceneResult write_sofa_scene(const SofaSceneInput& input, const SofaOptions& options,
                                 const std::filesystem::path& file);

//! The tets of one region as a stand-alone mesh for a per-organ MSH file: vertices used by those tets (in increasing
//! original index), region 0, organs = {organ name}. \throw psm::InvalidInput when the region has no tet or the mesh
//! has a bad index.
TetMesh tet_region_submesh(const TetMesh& mesh, std::int32_t region);

//! Zero-based indices of the vertices whose LPS z is >= max z - band_mm (over the vertices used by tets), sorted.
std::vector<std::int32_t> superior_band_nodes(const TetMesh& mesh, double band_mm);

}  // namespace psm
