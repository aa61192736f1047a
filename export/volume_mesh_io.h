#pragma once
// Volumetric mesh files for psm::TetMesh, coordinates written as stored: LPS millimetres (each format's comment or
// header says so where it has one). Writers are atomic (a sibling temporary file renamed into place). Corners are
// written as stored, in psmesh's positive orientation (dot(cross(b-a, c-a), d-a) > 0: corners 1-2-3 counter-clockwise
// seen from corner 4). That is the positive orientation of VTK cell type 10, Gmsh type 4 (gmsh reports positive
// Jacobians for the .msh, .vtk and .mesh files), Abaqus/CalculiX C3D4 (ccx rejects the mirrored order with "nonpositive
// jacobian") and TetGen's own .ele output (tests/unit/test_volume_clients.cpp checks each).
//  * VTK legacy ASCII (.vtk): UNSTRUCTURED_GRID, cell type 10, CELL_DATA int "region" and double "min_dihedral_deg";
//  * VTK XML ASCII (.vtu): the same arrays;
//  * Gmsh MSH 2.2 ASCII (.msh): element type 4, physical tag = elementary tag = region + 1, $PhysicalNames = organs;
//  * Gmsh MSH 4.1 ASCII (.msh): one volume entity per non-empty region (tag = region + 1) carrying the physical group
//    region + 1 named by the organ; each node listed once, on the lowest region using it; element tag = tet index + 1;
//  * TetGen .node / .ele (attribute = region) and .face (boundary and organ contact faces from tet_boundary_faces,
//    marker = organ + 1 for a face on the outside, 0 for a contact face between two organs), zero-based; the .node
//    comment is the file's last line (Bullet's CreateFromTetGenData does not skip comments);
//  * MEDIT .mesh ASCII (MeshVersionFormatted 2): Vertices (reference 0), Tetrahedra (reference = region + 1),
//    Triangles = tet_boundary_faces (reference = organ + 1 outside, 0 on a contact face), one-based;
//  * Abaqus .inp (CalculiX, FEBio, Abaqus, meshio): mesh only, for *INCLUDE in a solver deck; see write_abaqus_inp.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/mesh.h"

namespace psm {

//! \throw psm::InvalidInput on a bad index or region size; psm::OutputError when the file cannot be written.
void write_vtk(const TetMesh& mesh, const std::filesystem::path& file);
//! \throw as write_vtk.
void write_vtu(const TetMesh& mesh, const std::filesystem::path& file);
//! \throw as write_vtk.
void write_msh22(const TetMesh& mesh, const std::filesystem::path& file);
//! Gmsh MSH 4.1 ASCII ($PhysicalNames, $Entities, $Nodes, $Elements; layout above). Read by gmsh >= 4.1 and meshio.
//! \throw as write_vtk.
void write_msh41(const TetMesh& mesh, const std::filesystem::path& file);
//! Writes base.node, base.ele and base.face (base without extension). \throw as write_vtk.
void write_tetgen(const TetMesh& mesh, const std::filesystem::path& base);
//! MEDIT / Gamma Mesh Format ASCII .mesh (layout above; organ names in '#' comments). Read by gmsh, meshio, mmg.
//! \throw as write_vtk.
void write_medit(const TetMesh& mesh, const std::filesystem::path& file);

//! Reads an ASCII MSH 2.2 file (as write_msh22 writes; other element types are skipped). region = physical tag - 1,
//! organs from $PhysicalNames (by tag). \throw psm::InputNotFound, psm::IoError on a malformed or truncated file.
TetMesh read_msh22(const std::filesystem::path& file);
//! Reads base.node and base.ele (zero- or one-based; region = first attribute, 0 without one).
//! \throw psm::InputNotFound, psm::IoError.
TetMesh read_tetgen(const std::filesystem::path& base);
//! Reads an ASCII MEDIT .mesh file: Vertices and Tetrahedra (region = reference - 1, 0 for a reference <= 0); other
//! element sections are skipped; organs are left empty (the format has no names). Dimension must be 3.
//! \throw psm::InputNotFound, psm::IoError on an unknown keyword, a bad index or a truncated file.
TetMesh read_medit(const std::filesystem::path& file);

// ---- Abaqus / CalculiX (abaqus_inp.cpp) ----

struct AbaqusInpOptions {
  //! Write *NSET, NSET=<organ>_SURFACE: the nodes on each organ's boundary (outer faces and contact faces).
  bool organ_surface_node_sets = true;
  //! Write *SURFACE, NAME=<organ>_FACES, TYPE=ELEMENT: each organ's boundary faces as (element, S1..S4) pairs, with
  //! the C3D4 face numbering S1 = 1-2-3, S2 = 1-4-2, S3 = 2-4-3, S4 = 3-4-1 (for *DSLOAD <organ>_FACES, P, p or
  //! contact pairs). A contact face between two organs is in both organs' surfaces, once from each side.
  bool organ_element_surfaces = true;
};

//! Abaqus input file with the mesh only (no material, section or step), to be *INCLUDEd by a solver deck. Units mm
//! (coordinates LPS mm, as stored); the deck must use consistent units (e.g. mm, tonne, s, N, MPa). Contents: *HEADING
//! (title and frame/units comment), *NODE, NSET=NALL (id = vertex index + 1), *ELEMENT, TYPE=C3D4, ELSET=EALL (id =
//! tet index + 1, corners as stored: positive orientation is C3D4's own), one *ELSET per non-empty region named by
//! abaqus_set_names, and the node sets / element surfaces of AbaqusInpOptions. Lines stay below CalculiX's 132
//! characters; reals have at most 20 characters (CalculiX's field width): the shortest exact text, else >= 12
//! significant digits. \throw psm::InvalidInput on a bad index or region size or a non-finite coordinate;
//! psm::OutputError when the file cannot be written.
void write_abaqus_inp(const TetMesh& mesh, const std::filesystem::path& file, const AbaqusInpOptions& options = {});

//! The element-set name of each region (size = max(organs.size(), largest region + 1)) used by write_abaqus_inp and
//! write_calculix_gravity_deck: the organ name with every character outside [A-Za-z0-9_] replaced by '_', prefixed
//! with "R_" unless it starts with a letter, cut to 60 characters, and suffixed "_<region>" when it would repeat an
//! earlier name or a reserved one (EALL, NALL, PSM_FIXED) ignoring case. Derived names: <name>_SURFACE (node set),
//! <name>_FACES (surface), M_<name> (material).
std::vector<std::string> abaqus_set_names(const TetMesh& mesh);

//! Linear elastic material of one organ in the deck's units: mm, tonne, s, N, MPa (= N/mm^2).
struct CalculixMaterial {
  double youngs_modulus_mpa = 0.005;       //!< E, MPa; 0.005 MPa = 5 kPa (soft liver tissue is ~1-10 kPa); > 0
  double poisson_ratio = 0.45;             //!< nu, in (-1, 0.5)
  double density_tonne_per_mm3 = 1.06e-9;  //!< rho; 1060 kg/m^3 = 1.06e-9 t/mm^3; > 0
};

struct CalculixGravityDeckOptions {
  //! One material per region (index = region), or exactly one used for every region.
  std::vector<CalculixMaterial> materials{CalculixMaterial{}};
  //! Vertex indices clamped in x, y and z (*BOUNDARY); at least one (a free body has no static solution).
  std::vector<std::int32_t> fixed_vertices;
  //! Direction of gravity in LPS (normalised when written). Default +y = posterior: a supine patient on the CT table.
  Vec3 gravity_direction_lps{0, 1, 0};
  double gravity_mm_per_s2 = 9810.0;  //!< magnitude; 9.81 m/s^2 = 9810 mm/s^2
};

//! What write_calculix_gravity_deck wrote.
struct CalculixDeck {
  std::filesystem::path deck_file;       //!< <dir>/<job>.inp: run `ccx -i <dir>/<job>` (or `ccx <job>` inside dir)
  std::filesystem::path mesh_file;       //!< <dir>/<job>_mesh.inp (write_abaqus_inp), *INCLUDEd by the deck
  std::string job;                       //!< the deck's file stem
  std::vector<std::string> region_sets;  //!< abaqus_set_names(mesh)
  std::string fixed_set = "PSM_FIXED";   //!< the clamped node set
};

//! A complete linear static CalculiX (ccx 2.x) deck for the sag of the organs under their own weight: the mesh include
//! (write_abaqus_inp, default options), *NSET PSM_FIXED, per non-empty region *MATERIAL M_<name> (*ELASTIC E, nu;
//! *DENSITY rho) and *SOLID SECTION, *BOUNDARY PSM_FIXED 1-3, one *STEP / *STATIC with *DLOAD EALL, GRAV, then
//! *NODE PRINT NALL U (displacements, mm, in <job>.dat), *NODE PRINT PSM_FIXED RF with TOTALS=YES (reaction forces,
//! N; their total is the weight less the share of the consistent gravity load that falls on the fixed nodes
//! themselves), *NODE FILE U and *EL FILE S (the .frd for CalculiX GraphiX / ParaView).
//! Units: mm, tonne, s, N, MPa; stresses in MPa. Axes: LPS. deck_file must end in ".inp"; its folder must exist.
//! \throw psm::InvalidInput on a bad mesh, a material count other than 1 or the region count, E <= 0, rho <= 0, nu out
//! of (-1, 0.5), no or out-of-range fixed vertices, a zero gravity direction, a deck name not ending in ".inp" or too
//! long for a CalculiX line; psm::OutputError when a file cannot be written.
CalculixDeck write_calculix_gravity_deck(const TetMesh& mesh, const std::filesystem::path& deck_file,
                                         const CalculixGravityDeckOptions& options);

}  // namespace psm
