#pragma once
// PLY (binary little-endian) for surface meshes with optional per-vertex labels: the segment stage's per-sphere meshes
// and --dump-iterations snapshots. Coordinates are written as stored: LPS millimetres (the header's comment says so),
// doubles; 3D Slicer, ParaView, MeshLab and meshio read it. Faces as uchar-counted int lists.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/mesh.h"

namespace psm {

struct PlyMesh {
  SurfaceMesh mesh;
  std::vector<std::uint8_t> vertex_labels;  //!< empty or #V ("label" vertex property)
  std::string label_legend;                 //!< written as a comment, e.g. "label: 0 free, 1 solitary, ..."
};

//! Writes `ply` to `file` (atomically: a sibling temporary file renamed into place).
//! \throw psm::InvalidInput when vertex_labels has the wrong size or a triangle index is out of range;
//! psm::OutputError when the file cannot be written.
void write_ply(const PlyMesh& ply, const std::filesystem::path& file);

//! Reads what write_ply writes (binary little-endian, double or float x y z, optional uchar label, triangle faces).
//! \throw psm::InputNotFound, psm::IoError for any other layout or a truncated file.
PlyMesh read_ply(const std::filesystem::path& file);

}  // namespace psm
