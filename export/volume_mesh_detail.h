#pragma once
// Internal helpers shared by the volumetric writers (volume_mesh_io.cpp, abaqus_inp.cpp); not part of the public API.
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/mesh.h"

namespace psm::volume_io_detail {

//! Checks tet indices and region entries. \throw psm::InvalidInput naming fn and the offending value.
void validate(const TetMesh& mesh, const char* fn);

//! A double written with 17 significant digits (round-trips exactly).
std::string num(double v);

//! Writes text to a sibling temporary file and renames it onto file. \throw psm::OutputError.
void write_atomically(const std::string& text, const std::filesystem::path& file);

//! mesh.organs[r], or "region<r>" when missing or empty.
std::string organ_name(const TetMesh& mesh, std::int32_t r);

//! Number of regions: max(organs.size(), largest region + 1).
std::int32_t region_count(const TetMesh& mesh);

//! One face of one tet on the boundary of its region (no neighbour across it, or a neighbour of another region).
struct RegionBoundaryFace {
  std::int32_t tet = 0;
  int local_face = 0;                      //!< 0..3: the face opposite corner local_face
  std::array<std::int32_t, 3> vertices{};  //!< ordered counter-clockwise seen from outside the tet
};

//! The boundary faces of every region (contact faces appear once for each of the two regions), in tet order.
//! Precondition: validate() passed.
std::vector<RegionBoundaryFace> region_boundary_faces(const TetMesh& mesh);

}  // namespace psm::volume_io_detail
