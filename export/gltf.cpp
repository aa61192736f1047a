// glTF 2.0 binary writer for organ surfaces, optionally Draco-compressed (see gltf.h).
#include "export/gltf.h"

#include "export/atomic_file.h"

#include <tiny_gltf.h>

#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include "export/draco_encode.h"
#include "export/gltf_frame.h"
#include "pipeline/errors.h"

namespace psm {
namespace {

constexpr const char* kDraco = "KHR_draco_mesh_compression";

//! One organ's arrays in the glTF frame.
struct Primitive {
  std::vector<Float3> positions_m;
  std::vector<Float3> normals;
  std::vector<std::uint32_t> indices;
};

std::string quoted(const std::string& s) { return "'" + s + "'"; }

void check_range(const char* what, int value, int lo, int hi) {
  if (value < lo || value > hi)
    throw InvalidInput(std::string("write_glb: GltfOptions::") + what + " = " + std::to_string(value) + " is outside " +
                       std::to_string(lo) + ".." + std::to_string(hi));
}

void check_unit(const std::string& organ, const char* what, float v) {
  if (!(v >= 0.0f && v <= 1.0f))
    throw InvalidInput("write_glb: OrganLook for " + quoted(organ) + ": " + what + " = " + std::to_string(v) +
                       " is outside [0, 1]");
}

void check_input(const std::vector<SurfaceMesh>& organs, const std::vector<OrganLook>& looks,
                 const GltfOptions& options) {
  if (organs.empty()) throw InvalidInput("write_glb: no organs to write");
  std::set<std::string> names;
  for (std::size_t o = 0; o < organs.size(); ++o) {
    const SurfaceMesh& m = organs[o];
    const std::string who = "organ " + std::to_string(o) + " (" + quoted(m.organ) + ")";
    if (m.organ.empty()) throw InvalidInput("write_glb: organ " + std::to_string(o) + " has no name");
    if (!names.insert(m.organ).second)
      throw InvalidInput("write_glb: organ name " + quoted(m.organ) + " appears twice");
    if (m.triangles.empty()) throw InvalidInput("write_glb: " + who + " has no triangles");
    if (m.vertices_lps_mm.size() > std::numeric_limits<std::uint32_t>::max())
      throw InvalidInput("write_glb: " + who + " has more vertices than uint32 indices address");
    const auto nv = static_cast<std::int64_t>(m.vertices_lps_mm.size());
    for (std::size_t v = 0; v < m.vertices_lps_mm.size(); ++v)
      if (!all_finite(m.vertices_lps_mm[v]))
        throw InvalidInput("write_glb: " + who + " vertex " + std::to_string(v) + " is not finite");
    for (std::size_t t = 0; t < m.triangles.size(); ++t)
      for (std::int32_t v : m.triangles[t])
        if (v < 0 || v >= nv)
          throw InvalidInput("write_glb: " + who + " triangle " + std::to_string(t) + " has vertex index " +
                             std::to_string(v) + " out of range (" + std::to_string(nv) + " vertices)");
  }
  std::set<std::string> looked;
  for (const OrganLook& l : looks) {
    if (!names.count(l.organ)) throw InvalidInput("write_glb: OrganLook for " + quoted(l.organ) + " names no organ");
    if (!looked.insert(l.organ).second) throw InvalidInput("write_glb: two OrganLook entries for " + quoted(l.organ));
    for (float c : l.base_color_rgba) check_unit(l.organ, "base_color_rgba component", c);
    check_unit(l.organ, "metallic", l.metallic);
    check_unit(l.organ, "roughness", l.roughness);
  }
  check_range("draco_position_bits", options.draco_position_bits, 8, 30);
  check_range("draco_normal_bits", options.draco_normal_bits, 2, 30);
  check_range("draco_speed", options.draco_speed, 0, 10);
}

//! Area-weighted vertex normals (sum of the incident triangles' cross products), unit length, in the glTF frame. A
//! vertex whose incident triangles have no area (or that no triangle uses) gets the direction from the organ's vertex
//! centroid, else +Y: glTF requires unit normals.
std::vector<Float3> vertex_normals(const SurfaceMesh& m) {
  const auto& X = m.vertices_lps_mm;
  std::vector<Vec3> acc(X.size(), Vec3{0, 0, 0});
  for (const auto& t : m.triangles) {
    const Vec3 n = cross(X[t[1]] - X[t[0]], X[t[2]] - X[t[0]]);
    for (std::int32_t v : t) acc[v] = acc[v] + n;
  }
  Vec3 centroid{0, 0, 0};
  for (const Vec3& p : X) centroid = centroid + p;
  centroid = (1.0 / static_cast<double>(X.size())) * centroid;
  std::vector<Float3> out(X.size());
  for (std::size_t v = 0; v < X.size(); ++v) {
    Vec3 n = acc[v];
    if (!(norm(n) > 0)) n = X[v] - centroid;
    Vec3 g = norm(n) > 0 ? lps_direction_to_gltf((1.0 / norm(n)) * n) : Vec3{0, 1, 0};
    out[v] = {static_cast<float>(g[0]), static_cast<float>(g[1]), static_cast<float>(g[2])};
  }
  return out;
}

Primitive to_gltf(const SurfaceMesh& m, bool normals) {
  Primitive p;
  p.positions_m.reserve(m.vertices_lps_mm.size());
  for (const Vec3& v : m.vertices_lps_mm) {
    const Vec3 g = lps_mm_to_gltf(v);
    p.positions_m.push_back({static_cast<float>(g[0]), static_cast<float>(g[1]), static_cast<float>(g[2])});
  }
  if (normals) p.normals = vertex_normals(m);
  p.indices.reserve(3 * m.triangles.size());
  for (const auto& t : m.triangles)
    for (std::int32_t v : t) p.indices.push_back(static_cast<std::uint32_t>(v));
  return p;
}

//! Appends bytes to the binary chunk at a 4-byte aligned offset; returns the offset.
std::size_t append(std::vector<unsigned char>& bin, const void* data, std::size_t bytes) {
  while (bin.size() % 4) bin.push_back(0);
  const std::size_t at = bin.size();
  bin.resize(at + bytes);
  if (bytes) std::memcpy(bin.data() + at, data, bytes);
  return at;
}

int add_view(tinygltf::Model& model, std::size_t offset, std::size_t bytes, int target) {
  tinygltf::BufferView v;
  v.buffer = 0;
  v.byteOffset = offset;
  v.byteLength = bytes;
  v.target = target;
  model.bufferViews.push_back(v);
  return static_cast<int>(model.bufferViews.size()) - 1;
}

int add_accessor(tinygltf::Model& model, int view, int component_type, int type, std::uint64_t count,
                 std::vector<double> min = {}, std::vector<double> max = {}) {
  tinygltf::Accessor a;
  a.bufferView = view;  // -1 for Draco: the data lives in the extension's bufferView
  a.componentType = component_type;
  a.type = type;
  a.count = static_cast<std::size_t>(count);
  a.minValues = std::move(min);
  a.maxValues = std::move(max);
  model.accessors.push_back(a);
  return static_cast<int>(model.accessors.size()) - 1;
}

std::vector<double> as_doubles(const Float3& f) { return {f[0], f[1], f[2]}; }

//! Shortest decimal of a float, as a double (so 0.6f is written 0.6, not 0.60000002384185791).
double tidy(float v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::strtod(std::string(buf, r.ptr).c_str(), nullptr);
}

tinygltf::Material material(const std::string& organ, const OrganLook* look) {
  tinygltf::Material m;
  m.name = organ;
  const std::array<float, 4> rgba = look ? look->base_color_rgba : default_organ_colour(organ);
  m.pbrMetallicRoughness.baseColorFactor = {tidy(rgba[0]), tidy(rgba[1]), tidy(rgba[2]), tidy(rgba[3])};
  m.pbrMetallicRoughness.metallicFactor = tidy(look ? look->metallic : 0.0f);
  m.pbrMetallicRoughness.roughnessFactor = tidy(look ? look->roughness : 0.6f);
  if (rgba[3] < 1.0f) m.alphaMode = "BLEND";
  return m;
}

tinygltf::Value provenance_extras(const GltfProvenance& p, const std::array<double, 16>& M) {
  tinygltf::Value::Object o;
  o["exam_sha256"] = tinygltf::Value(p.exam_sha256);
  o["exam_name"] = tinygltf::Value(p.exam_name);
  o["series_instance_uid"] = tinygltf::Value(p.series_instance_uid);
  o["study_instance_uid"] = tinygltf::Value(p.study_instance_uid);
  o["psmesh_version"] = tinygltf::Value(p.psmesh_version);
  tinygltf::Value::Array m;
  for (double v : M) m.push_back(tinygltf::Value(v));
  o["gltf_to_lps_mm"] = tinygltf::Value(m);
  o["frame"] = tinygltf::Value(
      std::string("glTF metres, X = patient left, Y = superior, Z = anterior; LPS millimetres = gltf_to_lps_mm (4x4, "
                  "column-major) * (x, y, z, 1)"));
  return tinygltf::Value(o);
}


}  // namespace

GltfResult write_glb(const std::vector<SurfaceMesh>& organs, const std::vector<OrganLook>& looks,
                     const GltfProvenance& provenance, const GltfOptions& options, const std::filesystem::path& file) {
  check_input(organs, looks, options);
  std::map<std::string, const OrganLook*> look_of;
  for (const OrganLook& l : looks) look_of[l.organ] = &l;

  std::vector<Primitive> prims;
  prims.reserve(organs.size());
  for (const SurfaceMesh& m : organs) prims.push_back(to_gltf(m, options.normals));

  GltfResult result;
  result.gltf_to_lps_mm = gltf_to_lps_mm_matrix();

  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "psmesh" + (provenance.psmesh_version.empty() ? "" : " " + provenance.psmesh_version);
  model.asset.extras = provenance_extras(provenance, result.gltf_to_lps_mm);
  std::vector<unsigned char> bin;

  DracoGrid grid;
  if (options.draco) {
    std::vector<std::vector<Float3>> all;
    for (const Primitive& p : prims) all.push_back(p.positions_m);
    grid = shared_draco_grid(all, options.draco_position_bits);
    result.draco_quantisation_step_mm = grid.step_m() / kGltfMetresPerMm;
    model.extensionsUsed.push_back(kDraco);
    model.extensionsRequired.push_back(kDraco);
  }

  tinygltf::Scene scene;
  scene.name = "psmesh organs";
  for (std::size_t o = 0; o < organs.size(); ++o) {
    const SurfaceMesh& organ = organs[o];
    const Primitive& p = prims[o];
    tinygltf::Primitive prim;
    prim.mode = TINYGLTF_MODE_TRIANGLES;
    model.materials.push_back(material(organ.organ, look_of.count(organ.organ) ? look_of[organ.organ] : nullptr));
    prim.material = static_cast<int>(model.materials.size()) - 1;
    if (options.draco) {
      const DracoPrimitive d = draco_encode_primitive({.organ = &organ.organ,
                                                       .positions_m = &p.positions_m,
                                                       .normals = &p.normals,
                                                       .indices = &p.indices,
                                                       .reference_lps_mm = &organ.vertices_lps_mm},
                                                      grid, options.draco_normal_bits, options.draco_speed);
      result.draco_bytes_per_organ.push_back(d.bytes.size());
      result.draco_max_position_error_mm = std::max(result.draco_max_position_error_mm, d.max_position_error_mm);
      const int view = add_view(model, append(bin, d.bytes.data(), d.bytes.size()), d.bytes.size(), 0);
      prim.attributes["POSITION"] =
          add_accessor(model, -1, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, d.decoded_points,
                       as_doubles(d.decoded_min), as_doubles(d.decoded_max));
      tinygltf::Value::Object draco_attributes;
      draco_attributes["POSITION"] = tinygltf::Value(d.position_id);
      if (options.normals) {
        prim.attributes["NORMAL"] =
            add_accessor(model, -1, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, d.decoded_points);
        draco_attributes["NORMAL"] = tinygltf::Value(d.normal_id);
      }
      prim.indices =
          add_accessor(model, -1, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, 3 * d.decoded_triangles);
      tinygltf::Value::Object ext;
      ext["bufferView"] = tinygltf::Value(view);
      ext["attributes"] = tinygltf::Value(draco_attributes);
      prim.extensions[kDraco] = tinygltf::Value(ext);
    } else {
      Float3 lo = p.positions_m[0], hi = p.positions_m[0];
      for (const Float3& v : p.positions_m)
        for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], v[a]), hi[a] = std::max(hi[a], v[a]);
      const std::size_t vbytes = p.positions_m.size() * sizeof(Float3);
      int view = add_view(model, append(bin, p.positions_m.data(), vbytes), vbytes, TINYGLTF_TARGET_ARRAY_BUFFER);
      prim.attributes["POSITION"] = add_accessor(model, view, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3,
                                                 p.positions_m.size(), as_doubles(lo), as_doubles(hi));
      if (options.normals) {
        view = add_view(model, append(bin, p.normals.data(), vbytes), vbytes, TINYGLTF_TARGET_ARRAY_BUFFER);
        prim.attributes["NORMAL"] =
            add_accessor(model, view, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, p.normals.size());
      }
      const std::size_t ibytes = p.indices.size() * sizeof(std::uint32_t);
      view = add_view(model, append(bin, p.indices.data(), ibytes), ibytes, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
      prim.indices =
          add_accessor(model, view, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, p.indices.size());
    }
    tinygltf::Mesh mesh;
    mesh.name = organ.organ;
    mesh.primitives.push_back(prim);
    model.meshes.push_back(mesh);
    tinygltf::Node node;
    node.name = organ.organ;
    node.mesh = static_cast<int>(model.meshes.size()) - 1;
    model.nodes.push_back(node);
    scene.nodes.push_back(static_cast<int>(model.nodes.size()) - 1);
  }
  model.scenes.push_back(scene);
  model.defaultScene = 0;

  while (bin.size() % 4) bin.push_back(0);
  if (bin.size() > std::numeric_limits<std::uint32_t>::max() - (1u << 24))
    throw InvalidInput("write_glb: " + std::to_string(bin.size()) + " bytes of geometry exceed the GLB limit (4 GiB)");
  tinygltf::Buffer buffer;
  buffer.data = std::move(bin);
  model.buffers.push_back(std::move(buffer));

  std::ostringstream out;
  tinygltf::TinyGLTF writer;
  if (!writer.WriteGltfSceneToStream(&model, out, false, true))
    throw InternalError("write_glb: tinygltf could not serialise the model for " + file.string());
  const std::string bytes = out.str();
  write_file_atomically(bytes, file);
  result.file_bytes = bytes.size();
  return result;
}

}  // namespace psm
