// Draco encoding of one primitive with a measured round trip (see draco_encode.h).
#include "export/draco_encode.h"

#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/core/decoder_buffer.h>
#include <draco/core/encoder_buffer.h>
#include <draco/mesh/mesh.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <unordered_map>

#include "export/gltf_frame.h"
#include "pipeline/errors.h"

namespace psm {
namespace {

using Tri = std::array<std::uint32_t, 3>;

//! The rotation of an oriented triangle that starts at its smallest index (same orientation, comparable).
Tri canonical(Tri t) {
  while (t[0] > t[1] || t[0] > t[2]) t = {t[1], t[2], t[0]};
  return t;
}

//! Uniform hash grid over the input positions (metres) for nearest-vertex queries near a decoded point.
class PointGrid {
 public:
  PointGrid(const std::vector<Float3>& points, double cell_m) : points_(points), cell_(cell_m) {
    for (std::uint32_t i = 0; i < points.size(); ++i) cells_[key(cell_of(points[i]))].push_back(i);
  }

  //! Nearest input point within the 27 cells around `p`; -1 when there is none.
  std::int64_t nearest(const Float3& p, double& dist2_m2) const {
    const auto c = cell_of(p);
    std::int64_t best = -1;
    dist2_m2 = std::numeric_limits<double>::infinity();
    for (std::int64_t dx = -1; dx <= 1; ++dx)
      for (std::int64_t dy = -1; dy <= 1; ++dy)
        for (std::int64_t dz = -1; dz <= 1; ++dz) {
          const auto it = cells_.find(key({c[0] + dx, c[1] + dy, c[2] + dz}));
          if (it == cells_.end()) continue;
          for (std::uint32_t i : it->second) {
            double d2 = 0;
            for (int a = 0; a < 3; ++a) {
              const double d = static_cast<double>(points_[i][a]) - static_cast<double>(p[a]);
              d2 += d * d;
            }
            if (d2 < dist2_m2) dist2_m2 = d2, best = i;
          }
        }
    return best;
  }

 private:
  std::array<std::int64_t, 3> cell_of(const Float3& p) const {
    return {static_cast<std::int64_t>(std::floor(p[0] / cell_)), static_cast<std::int64_t>(std::floor(p[1] / cell_)),
            static_cast<std::int64_t>(std::floor(p[2] / cell_))};
  }
  static std::uint64_t key(const std::array<std::int64_t, 3>& c) {
    std::uint64_t h = 1469598103934665603ull;
    for (std::int64_t v : c) h = (h ^ static_cast<std::uint64_t>(v)) * 1099511628211ull;
    return h;
  }

  const std::vector<Float3>& points_;
  double cell_;
  std::unordered_map<std::uint64_t, std::vector<std::uint32_t>> cells_;
};

int add_float3_attribute(draco::Mesh& mesh, draco::GeometryAttribute::Type type, const std::vector<Float3>& values) {
  draco::GeometryAttribute ga;
  ga.Init(type, nullptr, 3, draco::DT_FLOAT32, false, sizeof(float) * 3, 0);
  const int id = mesh.AddAttribute(ga, true, static_cast<draco::AttributeValueIndex::ValueType>(values.size()));
  draco::PointAttribute* att = mesh.attribute(id);
  for (std::uint32_t i = 0; i < values.size(); ++i)
    att->SetAttributeValue(draco::AttributeValueIndex(i), values[i].data());
  return id;
}

}  // namespace

DracoGrid shared_draco_grid(const std::vector<std::vector<Float3>>& positions_per_organ, int bits) {
  Float3 lo{std::numeric_limits<float>::max(), std::numeric_limits<float>::max(), std::numeric_limits<float>::max()};
  Float3 hi{-lo[0], -lo[1], -lo[2]};
  bool any = false;
  for (const auto& organ : positions_per_organ)
    for (const auto& p : organ)
      for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]), any = true;
  if (!any) throw InternalError("shared_draco_grid: no points");
  float extent = 0;
  for (int a = 0; a < 3; ++a) extent = std::max(extent, hi[a] - lo[a]);
  // 1 ppm of head room: (v - origin) * (2^bits - 1) / range, computed in float by Draco, must not round past the top
  // grid value (its prediction transforms would wrap it around); a flat or single-point input gets a 1 um range.
  DracoGrid g;
  g.origin_m = lo;
  g.range_m = extent > 0 ? extent * (1.0f + 1e-6f) : 1e-6f;
  g.bits = bits;
  return g;
}

DracoPrimitive draco_encode_primitive(const DracoPrimitiveInput& in, const DracoGrid& grid, int normal_bits,
                                      int speed) {
  const std::string& organ = *in.organ;
  const auto& pos = *in.positions_m;
  const auto& idx = *in.indices;
  const bool with_normals = in.normals != nullptr && !in.normals->empty();

  draco::Mesh mesh;
  mesh.set_num_points(static_cast<draco::PointIndex::ValueType>(pos.size()));
  const int pos_att = add_float3_attribute(mesh, draco::GeometryAttribute::POSITION, pos);
  const int nrm_att = with_normals ? add_float3_attribute(mesh, draco::GeometryAttribute::NORMAL, *in.normals) : -1;
  for (std::size_t t = 0; t + 2 < idx.size(); t += 3)
    mesh.AddFace({draco::PointIndex(idx[t]), draco::PointIndex(idx[t + 1]), draco::PointIndex(idx[t + 2])});

  draco::Encoder encoder;
  encoder.SetSpeedOptions(speed, speed);
  encoder.SetAttributeExplicitQuantization(draco::GeometryAttribute::POSITION, grid.bits, 3, grid.origin_m.data(),
                                           grid.range_m);
  if (with_normals) encoder.SetAttributeQuantization(draco::GeometryAttribute::NORMAL, normal_bits);
  draco::EncoderBuffer buffer;
  const draco::Status st = encoder.EncodeMeshToBuffer(mesh, &buffer);
  if (!st.ok()) throw InternalError("write_glb: Draco cannot encode organ '" + organ + "': " + st.error_msg_string());

  DracoPrimitive out;
  out.bytes.assign(buffer.data(), buffer.size());
  out.position_id = static_cast<int>(mesh.attribute(pos_att)->unique_id());
  if (with_normals) out.normal_id = static_cast<int>(mesh.attribute(nrm_att)->unique_id());

  // Round trip through Draco's decoder: what a loader will see.
  draco::DecoderBuffer dbuf;
  dbuf.Init(out.bytes.data(), out.bytes.size());
  draco::Decoder decoder;
  auto decoded_or = decoder.DecodeMeshFromBuffer(&dbuf);
  if (!decoded_or.ok())
    throw InternalError("write_glb: Draco cannot decode its own buffer for organ '" + organ +
                        "': " + decoded_or.status().error_msg_string());
  const std::unique_ptr<draco::Mesh> dec = std::move(decoded_or).value();
  const draco::PointAttribute* dpos = dec->GetAttributeByUniqueId(static_cast<std::uint32_t>(out.position_id));
  if (dpos == nullptr || dpos->num_components() != 3)
    throw InternalError("write_glb: the decoded Draco mesh of organ '" + organ + "' has no 3-component POSITION");
  if (with_normals && dec->GetAttributeByUniqueId(static_cast<std::uint32_t>(out.normal_id)) == nullptr)
    throw InternalError("write_glb: the decoded Draco mesh of organ '" + organ + "' has no NORMAL");
  out.decoded_points = dec->num_points();
  out.decoded_triangles = dec->num_faces();

  // Match every decoded point to its input vertex: the nearest input vertex among the cells around it (a decoded
  // point lies within half a grid step, plus float rounding, of its source).
  const double step = grid.step_m();
  double magnitude_m = 0;  // float32 spacing near the data bounds the matching tolerance too (high bit counts)
  for (int a = 0; a < 3; ++a)
    magnitude_m = std::max(magnitude_m, std::abs(static_cast<double>(grid.origin_m[a])) + grid.range_m);
  PointGrid input_grid(pos, std::max({4.0 * step, 16.0 * magnitude_m * std::ldexp(1.0, -24), 1e-12}));
  std::vector<std::uint32_t> source(dec->num_points());
  out.decoded_min = {std::numeric_limits<float>::max(), std::numeric_limits<float>::max(),
                     std::numeric_limits<float>::max()};
  out.decoded_max = {-out.decoded_min[0], -out.decoded_min[1], -out.decoded_min[2]};
  for (draco::PointIndex::ValueType i = 0; i < dec->num_points(); ++i) {
    Float3 p;
    dpos->GetMappedValue(draco::PointIndex(i), p.data());
    for (int a = 0; a < 3; ++a) out.decoded_min[a] = std::min(out.decoded_min[a], p[a]);
    for (int a = 0; a < 3; ++a) out.decoded_max[a] = std::max(out.decoded_max[a], p[a]);
    double d2 = 0;
    const std::int64_t s = input_grid.nearest(p, d2);
    if (s < 0)
      throw InternalError("write_glb: decoded Draco point " + std::to_string(i) + " of organ '" + organ +
                          "' is more than a grid step from every input vertex");
    source[i] = static_cast<std::uint32_t>(s);
    const Vec3 lps = gltf_to_lps_mm({static_cast<double>(p[0]), static_cast<double>(p[1]), static_cast<double>(p[2])});
    out.max_position_error_mm = std::max(out.max_position_error_mm, norm(lps - (*in.reference_lps_mm)[s]));
  }

  // The matching is the true correspondence only if the decoded triangles are exactly the input triangles (same
  // orientation); vertices that collapse onto one grid point, or a Draco that drops triangles, fail here.
  std::set<Tri> expected, seen;
  for (std::size_t t = 0; t + 2 < idx.size(); t += 3)
    if (idx[t] != idx[t + 1] && idx[t + 1] != idx[t + 2] && idx[t] != idx[t + 2])
      expected.insert(canonical({idx[t], idx[t + 1], idx[t + 2]}));
  std::size_t unmatched = 0;
  for (draco::FaceIndex::ValueType f = 0; f < dec->num_faces(); ++f) {
    const auto& face = dec->face(draco::FaceIndex(f));
    const Tri t = canonical({source[face[0].value()], source[face[1].value()], source[face[2].value()]});
    if (expected.count(t))
      seen.insert(t);
    else
      ++unmatched;
  }
  if (unmatched > 0 || seen.size() != expected.size())
    throw InvalidInput(
        "write_glb: the Draco round trip of organ '" + organ + "' does not reproduce its triangles (" +
        std::to_string(unmatched) + " decoded triangles match no input triangle, " +
        std::to_string(expected.size() - seen.size()) + " input triangles are missing) at " + "draco_position_bits = " +
        std::to_string(grid.bits) + " (grid step " + std::to_string(step / kGltfMetresPerMm) +
        " mm): vertices closer than the step collapse; raise draco_position_bits or write without Draco");
  return out;
}

}  // namespace psm
