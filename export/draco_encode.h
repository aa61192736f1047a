#pragma once
// Draco (KHR_draco_mesh_compression) encoding of one glTF primitive for export/gltf.cpp, with a measured round trip:
// each encoded buffer is decoded again with Draco's own decoder, matched vertex by vertex against the input and checked
// triangle by triangle, so the writer reports the real position error instead of a bound. Positions share one explicit
// quantisation grid across all organs (DracoGrid), so a vertex that two touching organs share lands on the same grid
// point in both and the decoded organs stay gap-free.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "pipeline/geometry.h"

namespace psm {

using Float3 = std::array<float, 3>;

//! One quantisation grid for all POSITION attributes of a file (glTF metres): a value v is stored as the integer
//! round((v - origin) / step) with step = range / (2^bits - 1), exactly as Draco's explicit quantisation does.
struct DracoGrid {
  Float3 origin_m{0, 0, 0};  //!< min corner of all organs
  float range_m = 0;         //!< largest extent of all organs (+1 ppm so float rounding stays on the grid), > 0
  int bits = 14;             //!< 8..30

  double step_m() const { return static_cast<double>(range_m) / static_cast<double>((std::uint64_t{1} << bits) - 1); }
};

//! The grid spanning every point of every organ. \pre at least one point.
DracoGrid shared_draco_grid(const std::vector<std::vector<Float3>>& positions_per_organ, int bits);

struct DracoPrimitiveInput {
  const std::string* organ = nullptr;                   //!< for messages
  const std::vector<Float3>* positions_m = nullptr;     //!< glTF frame, #V
  const std::vector<Float3>* normals = nullptr;         //!< glTF frame, unit, #V; nullptr or empty: no NORMAL
  const std::vector<std::uint32_t>* indices = nullptr;  //!< 3 #F, CCW outward
  const std::vector<Vec3>* reference_lps_mm = nullptr;  //!< the exact input vertices, #V, for the error
};

struct DracoPrimitive {
  std::string bytes;                    //!< the Draco bitstream (bufferView content)
  int position_id = -1;                 //!< Draco attribute unique ids, for the extension's "attributes"
  int normal_id = -1;                   //!< -1 without normals
  std::uint64_t decoded_points = 0;     //!< accessor count of POSITION / NORMAL (may differ from #V: Draco reorders,
                                        //!< drops unreferenced vertices and splits non-manifold ones)
  std::uint64_t decoded_triangles = 0;  //!< indices accessor count = 3 * this
  Float3 decoded_min{0, 0, 0}, decoded_max{0, 0, 0};  //!< of the decoded positions (the accessor's min/max)
  double max_position_error_mm = 0;  //!< max over decoded points of |decoded - input| in LPS millimetres
};

//! Encodes one primitive (positions on `grid`, normals octahedral with `normal_bits`, Draco encoder/decoder speed
//! `speed`), decodes it back and measures the error against `reference_lps_mm`.
//! \throw psm::InternalError when Draco fails to encode or decode; psm::InvalidInput when the decoded mesh does not
//! reproduce the input triangles (vertices closer than the grid step collapse: raise the bits).
DracoPrimitive draco_encode_primitive(const DracoPrimitiveInput& in, const DracoGrid& grid, int normal_bits, int speed);

}  // namespace psm
