#pragma once
// Volumetric mesh files for psm::TetMesh, coordinates written as stored: LPS millimetres (each format's comment or
// header says so where it has one). Writers are atomic (a sibling temporary file renamed into place).
//  * VTK legacy ASCII (.vtk): UNSTRUCTURED_GRID, cell type 10, CELL_DATA int "region" and double "min_dihedral_deg";
//  * VTK XML ASCII (.vtu): the same arrays;
//  * Gmsh MSH 2.2 ASCII (.msh): element type 4, physical tag = elementary tag = region + 1, $PhysicalNames = organs;
//  * TetGen .node / .ele (attribute = region) and .face (boundary and organ contact faces from tet_boundary_faces,
//    marker = organ + 1 for a face on the outside, 0 for a contact face between two organs), zero-based.
#include <filesystem>

#include "pipeline/mesh.h"

namespace psm {

//! \throw psm::InvalidInput on a bad index or region size; psm::OutputError when the file cannot be written.
void write_vtk(const TetMesh& mesh, const std::filesystem::path& file);
//! \throw as write_vtk.
void write_vtu(const TetMesh& mesh, const std::filesystem::path& file);
//! \throw as write_vtk.
void write_msh22(const TetMesh& mesh, const std::filesystem::path& file);
//! Writes base.node, base.ele and base.face (base without extension). \throw as write_vtk.
void write_tetgen(const TetMesh& mesh, const std::filesystem::path& base);

//! Reads an ASCII MSH 2.2 file (as write_msh22 writes; other element types are skipped). region = physical tag - 1,
//! organs from $PhysicalNames (by tag). \throw psm::InputNotFound, psm::IoError on a malformed or truncated file.
TetMesh read_msh22(const std::filesystem::path& file);
//! Reads base.node and base.ele (zero- or one-based; region = first attribute, 0 without one).
//! \throw psm::InputNotFound, psm::IoError.
TetMesh read_tetgen(const std::filesystem::path& base);

}  // namespace psm
