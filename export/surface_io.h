#pragma once
// Triangle-surface files for other tools: Wavefront OBJ (ASCII), binary STL and binary little-endian PLY, in
// millimetres, in the LPS frame (as stored) or converted to RAS in the writer: RAS = (-x, -y, z). That map is a
// rotation by 180 degrees about the S axis (det +1), so counter-clockwise-from-outside winding and outward normals are
// kept.
//
// Every file names its frame the way 3D Slicer writes and reads it (vtkMRMLModelStorageNode: a header text containing
// "SPACE=LPS" or "SPACE=RAS"; a file without one is read as LPS): the first OBJ comment line, the 80-byte STL header,
// a PLY "comment SPACE=..." line. Writers are atomic (a sibling temporary file renamed into place).
#include <filesystem>
#include <optional>

#include "pipeline/geometry.h"
#include "pipeline/mesh.h"

namespace psm {

enum class SurfaceFrame { LPS, RAS };

//! "LPS" or "RAS".
const char* surface_frame_name(SurfaceFrame frame);

//! An LPS point or direction expressed in `frame` (RAS: x and y negated).
inline Vec3 lps_to_frame(const Vec3& p, SurfaceFrame frame) {
  return frame == SurfaceFrame::RAS ? Vec3{-p[0], -p[1], p[2]} : p;
}

struct SurfaceWriteOptions {
  SurfaceFrame frame = SurfaceFrame::LPS;  //!< coordinate frame of the written numbers
  //! OBJ `vn` / PLY nx ny nz: unit area-weighted vertex normals (in `frame`). STL always carries unit facet normals.
  bool vertex_normals = false;
};

//! OBJ: "# psmesh <version> output. SPACE=<frame>" first, then units and organ comments, `o <organ>`, `v` (%.9g),
//! optional `vn`, one-based `f`. \throw psm::InvalidInput on an index out of range or a non-finite vertex;
//! psm::OutputError when the file cannot be written.
void write_obj(const SurfaceMesh& mesh, const std::filesystem::path& file, const SurfaceWriteOptions& options = {});

//! Binary STL: header "psmesh <version> output. SPACE=<frame> units=mm organ=<organ>" (80 bytes, space padded, never
//! starting with "solid"), per facet the unit normal of its winding (0 0 0 for a zero-area facet), float32 vertices.
//! \throw as write_obj.
void write_stl_binary(const SurfaceMesh& mesh, const std::filesystem::path& file,
                      const SurfaceWriteOptions& options = {});

//! Binary little-endian PLY: "comment SPACE=<frame>", units and organ comments, float32 x y z (+ nx ny nz), faces as
//! uchar-counted int lists. (export/ply.h's write_ply stays the LPS, double, labelled format for debugging dumps.)
//! \throw as write_obj.
void write_surface_ply(const SurfaceMesh& mesh, const std::filesystem::path& file,
                       const SurfaceWriteOptions& options = {});

//! The frame a surface file declares, by Slicer's rule: the first "SPACE=RAS" / "SPACE=LPS" in the OBJ's leading
//! comment lines, the STL header (binary: 80 bytes; ASCII: the "solid" line) or the PLY header's comment lines.
//! nullopt when the file declares none (Slicer then assumes LPS) or has another extension.
//! \throw psm::InputNotFound when the file cannot be opened.
std::optional<SurfaceFrame> read_surface_frame(const std::filesystem::path& file);

}  // namespace psm
