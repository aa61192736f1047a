#pragma once
// Shared by test_export_gltf.cpp and test_export_gltf_clients.cpp: the fixture family (an icosphere, two spheres
// touching at a shared vertex, two boxes sharing a contact patch; LPS millimetres at abdominal positions), running the
// npm clients of tests/clients/, and reading a .glb by hand (JSON chunk with nlohmann/json, Draco buffers with Draco's
// own decoder).
#include <draco/compression/decode.h>
#include <draco/core/decoder_buffer.h>
#include <sys/wait.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "export/gltf.h"
#include "export/gltf_frame.h"
#include "psmesh/version.h"
#include "support/test_support.h"

namespace psm::gltf_test {

namespace fs = std::filesystem;
using nlohmann::json;

using Float3 = std::array<float, 3>;

// ---------------------------------------------------------------------------------------------------------- fixtures

//! Unit-sphere polyhedron subdivided `levels` times (edge midpoints pushed onto the sphere), CCW outward.
inline SurfaceMesh subdivided_sphere(std::vector<Vec3> X, std::vector<std::array<std::int32_t, 3>> T, int levels,
                                     const Vec3& centre, double radius, const std::string& organ) {
  for (Vec3& p : X) p = (1.0 / norm(p)) * p;
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<int, int>, int> mid;
    const auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      const auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      const Vec3 m = 0.5 * (X[a] + X[b]);
      X.push_back((1.0 / norm(m)) * m);
      return mid[key] = static_cast<int>(X.size()) - 1;
    };
    std::vector<std::array<std::int32_t, 3>> next;
    for (const auto& t : T) {
      const int ab = midpoint(t[0], t[1]), bc = midpoint(t[1], t[2]), ca = midpoint(t[2], t[0]);
      next.push_back({t[0], ab, ca});
      next.push_back({t[1], bc, ab});
      next.push_back({t[2], ca, bc});
      next.push_back({ab, bc, ca});
    }
    T = std::move(next);
  }
  SurfaceMesh m;
  m.organ = organ;
  for (const Vec3& p : X) m.vertices_lps_mm.push_back(centre + radius * p);
  m.triangles = std::move(T);
  return m;
}

inline SurfaceMesh icosphere(const Vec3& c, double r, int levels, const std::string& organ) {
  const double f = (1.0 + std::sqrt(5.0)) / 2.0;
  return subdivided_sphere({{-1, f, 0},
                            {1, f, 0},
                            {-1, -f, 0},
                            {1, -f, 0},
                            {0, -1, f},
                            {0, 1, f},
                            {0, -1, -f},
                            {0, 1, -f},
                            {f, 0, -1},
                            {f, 0, 1},
                            {-f, 0, -1},
                            {-f, 0, 1}},
                           {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                            {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                            {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}},
                           levels, c, r, organ);
}

//! Octahedron-based sphere: it has vertices on the +-x, +-y, +-z poles (so two spheres can share one).
inline SurfaceMesh octasphere(const Vec3& c, double r, int levels, const std::string& organ) {
  return subdivided_sphere({{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}},
                           {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4}, {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}},
                           levels, c, r, organ);
}

using test::box;

struct Family {
  std::string name;
  std::vector<SurfaceMesh> organs;
};

inline std::vector<Family> fixtures() {
  return {
      {"icosphere", {icosphere({60, -20, 150}, 40, 3, "liver")}},
      {"touching_spheres",
       {octasphere({20, -20, 150}, 40, 4, "kidney_left"), octasphere({100, -20, 150}, 40, 4, "spleen")}},
      // Lattices aligned (steps 5 x 6.25 x 10 mm) so the 7 x 7 vertices of the contact patch at x = 60 coincide.
      {"touching_boxes",
       {box({20, -60, 110}, {60, -10, 190}, 8, "pancreas"), box({60, -47.5, 130}, {100, 2.5, 210}, 8, "stomach")}},
  };
}

inline GltfProvenance provenance() {
  return {.exam_sha256 = "9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08",
          .exam_name = "phantom abdomen",
          .series_instance_uid = "1.2.826.0.1.3680043.8.498.1",
          .study_instance_uid = "1.2.826.0.1.3680043.8.498.2",
          .psmesh_version = PSMESH_VERSION};
}

using test::signed_volume;

// ------------------------------------------------------------------------------------------------- external clients

inline const fs::path kClients = fs::path(PSMESH_SOURCE_DIR) / "tests" / "clients";
inline const std::string kInstall =
    "install the npm clients with: npm ci --prefix " + kClients.string() + " (needs Debian nodejs and chromium)";

inline std::pair<int, std::string> run(const std::string& cmd) { return psm::test::run_shell(cmd); }

//! FAILs (with the install instruction) unless node and the npm package `package` are there.
inline void require_client(const std::string& package) {
  if (!fs::exists("/usr/bin/node")) FAIL("/usr/bin/node not found: apt-get install nodejs; then " + kInstall);
  if (!fs::exists(kClients / "node_modules" / package / "package.json"))
    FAIL("npm package " + package + " missing under " + (kClients / "node_modules").string() + ": " + kInstall);
}

inline json run_json(const std::string& script, const std::string& args, const fs::path& out_json) {
  const auto [rc, ignored] = run("/usr/bin/node " + (kClients / script).string() + " " + args + " > " +
                                 out_json.string() + " 2> " + out_json.string() + ".err");
  const std::string out = psm::test::read_file(out_json);
  INFO(script << " exit " << rc << "\nstdout: " << out.substr(0, 2000)
              << "\nstderr: " << psm::test::read_file(out_json.string() + ".err").substr(0, 2000));
  REQUIRE(rc == 0);
  return json::parse(out);
}

inline json validate(const fs::path& glb) {
  require_client("gltf-validator");
  return run_json("validate_gltf.mjs", glb.string(), glb.string() + ".validation.json");
}

// ------------------------------------------------------------------------------------------- reading a .glb by hand

struct Glb {
  json gltf;
  std::string bin;
};

inline Glb parse_glb(const fs::path& file) {
  const std::string b = psm::test::read_file(file);
  REQUIRE(b.size() >= 20);
  const auto u32 = [&](std::size_t at) {
    std::uint32_t v;
    std::memcpy(&v, b.data() + at, 4);
    return v;
  };
  REQUIRE(b.substr(0, 4) == "glTF");
  REQUIRE(u32(4) == 2);
  REQUIRE(u32(8) == b.size());
  Glb g;
  std::size_t at = 12;
  while (at + 8 <= b.size()) {
    const std::uint32_t len = u32(at), type = u32(at + 4);
    REQUIRE(len % 4 == 0);
    REQUIRE(at + 8 + len <= b.size());
    if (type == 0x4E4F534Au) g.gltf = json::parse(b.substr(at + 8, len));
    if (type == 0x004E4942u) g.bin = b.substr(at + 8, len);
    at += 8 + len;
  }
  REQUIRE(g.gltf.is_object());
  return g;
}

struct Decoded {
  std::vector<Float3> points;
  std::vector<std::array<std::uint32_t, 3>> faces;
};

//! Decodes primitive `mesh`'s KHR_draco_mesh_compression buffer with Draco's decoder.
inline Decoded decode_draco(const Glb& g, int mesh) {
  const json& prim = g.gltf["meshes"][mesh]["primitives"][0];
  const json& ext = prim["extensions"]["KHR_draco_mesh_compression"];
  const json& view = g.gltf["bufferViews"][ext["bufferView"].get<int>()];
  const std::size_t off = view.value("byteOffset", 0), len = view["byteLength"];
  REQUIRE(off + len <= g.bin.size());
  draco::DecoderBuffer buf;
  buf.Init(g.bin.data() + off, len);
  draco::Decoder decoder;
  auto res = decoder.DecodeMeshFromBuffer(&buf);
  REQUIRE(res.ok());
  std::unique_ptr<draco::Mesh> m = std::move(res).value();
  const draco::PointAttribute* pos = m->GetAttributeByUniqueId(ext["attributes"]["POSITION"].get<int>());
  REQUIRE(pos != nullptr);
  Decoded d;
  d.points.resize(m->num_points());
  for (std::uint32_t i = 0; i < m->num_points(); ++i) pos->GetMappedValue(draco::PointIndex(i), d.points[i].data());
  for (std::uint32_t f = 0; f < m->num_faces(); ++f) {
    const auto& face = m->face(draco::FaceIndex(f));
    d.faces.push_back({face[0].value(), face[1].value(), face[2].value()});
  }
  return d;
}

inline Vec3 to_vec(const Float3& f) { return {f[0], f[1], f[2]}; }

//! Index of the point of `pts` nearest `q` (brute force; fixtures are small) and its distance.
inline std::pair<std::size_t, double> nearest(const std::vector<Float3>& pts, const Vec3& q) {
  std::size_t best = 0;
  double bd = 1e300;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const double d = norm(to_vec(pts[i]) - q);
    if (d < bd) bd = d, best = i;
  }
  return {best, bd};
}

}  // namespace psm::gltf_test
