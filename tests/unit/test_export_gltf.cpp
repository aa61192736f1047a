// glTF export (export/gltf.h, export/gltf_frame.h) on the fixture family of gltf_test_fixtures.h: the frame
// conversion, tinygltf's loader on the plain .glb, Draco's own decoder on the bytes of the Draco .glb (error, grid
// sharing between touching organs), typed errors and default colours. The npm clients are in
// test_export_gltf_clients.cpp.
#include <tiny_gltf.h>

#include <catch2/catch.hpp>
#include <random>

#include "pipeline/errors.h"
#include "support/gltf_test_fixtures.h"
#include "support/test_support.h"

using namespace psm;
// Inside the fixture family's namespace (not a using-directive): the suites are compiled as unity batches.
namespace psm::gltf_test {

// ================================================================================================================ (1)

TEST_CASE("glTF frame: LPS mm <-> glTF metres round trip, proper rotation, winding kept", "[export][gltf]") {
  const auto M = gltf_to_lps_mm_matrix();
  const auto N = lps_mm_to_gltf_matrix();
  // Column-major product M * N is the identity.
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) {
      double s = 0;
      for (int k = 0; k < 4; ++k) s += M[4 * k + r] * N[4 * c + k];
      CHECK(s == Approx(r == c ? 1.0 : 0.0).margin(1e-15));
    }
  // The rotation part of M / 1000 has determinant +1 (proper, so CCW outward stays CCW outward).
  const auto R = [&](int r, int c) { return M[4 * c + r] / 1000.0; };
  const double det = R(0, 0) * (R(1, 1) * R(2, 2) - R(1, 2) * R(2, 1)) -
                     R(0, 1) * (R(1, 0) * R(2, 2) - R(1, 2) * R(2, 0)) +
                     R(0, 2) * (R(1, 0) * R(2, 1) - R(1, 1) * R(2, 0));
  CHECK(det == Approx(1.0).margin(1e-15));
  // The named axes: patient left -> +X, superior -> +Y (up), anterior (-P) -> +Z (front); 1 mm = 0.001 m.
  CHECK(lps_mm_to_gltf({1, 0, 0}) == Vec3{0.001, 0, 0});
  CHECK(lps_mm_to_gltf({0, 0, 1}) == Vec3{0, 0.001, 0});
  CHECK(lps_mm_to_gltf({0, -1, 0}) == Vec3{0, 0, 0.001});
  CHECK(lps_direction_to_gltf({0, -1, 0}) == Vec3{0, 0, 1});

  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-500, 500);
  for (int i = 0; i < 1000; ++i) {
    const Vec3 p{u(rng), u(rng), u(rng)};
    const Vec3 g = lps_mm_to_gltf(p);
    const Vec3 back = gltf_to_lps_mm(g);
    CHECK(norm(back - p) < 1e-12);
    // The matrix written to extras does the same as the function.
    Vec3 viaM{};
    for (int r = 0; r < 3; ++r) viaM[r] = M[r] * g[0] + M[4 + r] * g[1] + M[8 + r] * g[2] + M[12 + r];
    CHECK(norm(viaM - p) < 1e-12);
    const Vec3 d = (1.0 / norm(p)) * p;
    CHECK(norm(gltf_direction_to_lps(lps_direction_to_gltf(d)) - d) < 1e-15);
    CHECK(norm(lps_direction_to_gltf(d)) == Approx(1.0).epsilon(1e-15));
  }

  for (const Family& f : fixtures())
    for (const SurfaceMesh& m : f.organs) {
      INFO(f.name << " / " << m.organ);
      std::vector<Vec3> G;
      for (const Vec3& p : m.vertices_lps_mm) G.push_back(lps_mm_to_gltf(p));
      const double v_lps = signed_volume(m.vertices_lps_mm, m.triangles), v_gltf = signed_volume(G, m.triangles);
      CHECK(v_lps > 0);  // the fixture is CCW outward
      CHECK(v_gltf == Approx(v_lps * 1e-9).epsilon(1e-9));
      // Each triangle's outward normal, converted, is the glTF triangle's normal.
      for (const auto& t : m.triangles) {
        const Vec3 nl =
            cross(m.vertices_lps_mm[t[1]] - m.vertices_lps_mm[t[0]], m.vertices_lps_mm[t[2]] - m.vertices_lps_mm[t[0]]);
        const Vec3 ng = cross(G[t[1]] - G[t[0]], G[t[2]] - G[t[0]]);
        REQUIRE(dot(lps_direction_to_gltf((1 / norm(nl)) * nl), (1 / norm(ng)) * ng) > 1 - 1e-9);
      }
    }
}

// ================================================================================================================ (3)

TEST_CASE("glTF: tinygltf reads the plain .glb back: names, counts, positions, normals, materials, extras",
          "[export][gltf]") {
  const fs::path dir = psm::test::fresh_dir("gltf_tinygltf");
  for (const Family& f : fixtures()) {
    INFO(f.name);
    const fs::path file = dir / (f.name + ".glb");
    const std::vector<OrganLook> looks = {
        {.organ = f.organs[0].organ, .base_color_rgba = {0.2f, 0.4f, 0.6f, 0.5f}, .metallic = 0.1f, .roughness = 0.9f}};
    const GltfResult r = write_glb(f.organs, looks, provenance(), {}, file);
    CHECK(r.draco_quantisation_step_mm == 0);
    CHECK(r.draco_max_position_error_mm == 0);
    CHECK(r.draco_bytes_per_organ.empty());
    CHECK(r.gltf_to_lps_mm == gltf_to_lps_mm_matrix());
    CHECK_FALSE(fs::exists(file.string() + ".tmp"));

    tinygltf::Model model;
    tinygltf::TinyGLTF loader;
    std::string err, warn;
    REQUIRE(loader.LoadBinaryFromFile(&model, &err, &warn, file.string()));
    CHECK(err.empty());
    CHECK(model.asset.version == "2.0");
    REQUIRE(model.scenes.size() == 1);
    REQUIRE(model.scenes[0].nodes.size() == f.organs.size());
    CHECK(model.extensionsUsed.empty());

    // extras: provenance verbatim and the matrix back to LPS.
    const tinygltf::Value& ex = model.asset.extras;
    CHECK(ex.Get("exam_sha256").Get<std::string>() == provenance().exam_sha256);
    CHECK(ex.Get("exam_name").Get<std::string>() == "phantom abdomen");
    CHECK(ex.Get("series_instance_uid").Get<std::string>() == provenance().series_instance_uid);
    CHECK(ex.Get("study_instance_uid").Get<std::string>() == provenance().study_instance_uid);
    CHECK(ex.Get("psmesh_version").Get<std::string>() == PSMESH_VERSION);
    std::array<double, 16> M{};
    REQUIRE(ex.Get("gltf_to_lps_mm").ArrayLen() == 16);
    for (int i = 0; i < 16; ++i) M[i] = ex.Get("gltf_to_lps_mm").Get(i).GetNumberAsDouble();
    CHECK(M == gltf_to_lps_mm_matrix());

    for (std::size_t o = 0; o < f.organs.size(); ++o) {
      const SurfaceMesh& in = f.organs[o];
      INFO(in.organ);
      const tinygltf::Node& node = model.nodes[model.scenes[0].nodes[o]];
      CHECK(node.name == in.organ);
      CHECK(node.matrix.empty());
      const tinygltf::Mesh& mesh = model.meshes[node.mesh];
      CHECK(mesh.name == in.organ);
      REQUIRE(mesh.primitives.size() == 1);
      const tinygltf::Primitive& prim = mesh.primitives[0];
      CHECK(prim.mode == TINYGLTF_MODE_TRIANGLES);
      const tinygltf::Material& mat = model.materials[prim.material];
      CHECK(mat.name == in.organ);
      const auto& bc = mat.pbrMetallicRoughness.baseColorFactor;
      if (o == 0) {
        CHECK(bc == std::vector<double>{0.2, 0.4, 0.6, 0.5});
        CHECK(mat.alphaMode == "BLEND");
        CHECK(mat.pbrMetallicRoughness.metallicFactor == 0.1);
        CHECK(mat.pbrMetallicRoughness.roughnessFactor == 0.9);
      } else {
        const auto c = default_organ_colour(in.organ);
        for (int k = 0; k < 4; ++k) CHECK(bc[k] == Approx(c[k]).margin(1e-7));
        CHECK(mat.alphaMode == "OPAQUE");
      }

      const auto read = [&](int accessor, int type, int ctype) {
        const tinygltf::Accessor& a = model.accessors[accessor];
        REQUIRE(a.type == type);
        REQUIRE(a.componentType == ctype);
        const tinygltf::BufferView& v = model.bufferViews[a.bufferView];
        REQUIRE(v.byteStride == 0);
        return std::make_pair(&a, model.buffers[v.buffer].data.data() + v.byteOffset + a.byteOffset);
      };
      const auto [pa, pdata] = read(prim.attributes.at("POSITION"), TINYGLTF_TYPE_VEC3, TINYGLTF_COMPONENT_TYPE_FLOAT);
      REQUIRE(pa->count == in.vertices_lps_mm.size());
      const auto [na, ndata] = read(prim.attributes.at("NORMAL"), TINYGLTF_TYPE_VEC3, TINYGLTF_COMPONENT_TYPE_FLOAT);
      REQUIRE(na->count == in.vertices_lps_mm.size());
      const auto [ia, idata] = read(prim.indices, TINYGLTF_TYPE_SCALAR, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT);
      REQUIRE(ia->count == 3 * in.triangles.size());

      std::vector<Float3> P(pa->count), Nn(na->count);
      std::memcpy(P.data(), pdata, P.size() * 12);
      std::memcpy(Nn.data(), ndata, Nn.size() * 12);
      double max_err_mm = 0, min_normal_dot = 1;
      Vec3 centroid{0, 0, 0};
      for (const Vec3& p : in.vertices_lps_mm) centroid = centroid + (1.0 / in.vertices_lps_mm.size()) * p;
      for (std::size_t v = 0; v < P.size(); ++v) {
        const Vec3 g = lps_mm_to_gltf(in.vertices_lps_mm[v]);
        for (int a = 0; a < 3; ++a) REQUIRE(P[v][a] == static_cast<float>(g[a]));  // exactly the converted input
        for (int a = 0; a < 3; ++a) {
          CHECK(P[v][a] >= pa->minValues[a]);
          CHECK(P[v][a] <= pa->maxValues[a]);
        }
        // Through the extras matrix back to the scanner frame.
        Vec3 lps{};
        for (int r = 0; r < 3; ++r) lps[r] = M[r] * P[v][0] + M[4 + r] * P[v][1] + M[8 + r] * P[v][2] + M[12 + r];
        max_err_mm = std::max(max_err_mm, norm(lps - in.vertices_lps_mm[v]));
        CHECK(norm(to_vec(Nn[v])) == Approx(1.0).margin(1e-6));
        // Outward: on these convex fixtures the normal points away from the centroid.
        const Vec3 out = lps_direction_to_gltf(in.vertices_lps_mm[v] - centroid);
        min_normal_dot = std::min(min_normal_dot, dot(to_vec(Nn[v]), (1 / norm(out)) * out));
      }
      CHECK(max_err_mm < 1e-4);                                           // float32 metres near 0.2 m
      CHECK(min_normal_dot > (f.name == "touching_boxes" ? 0.3 : 0.99));  // box corners: 0.49
      for (int a = 0; a < 3; ++a) {                                       // min/max are attained
        float lo = P[0][a], hi = P[0][a];
        for (const Float3& p : P) lo = std::min(lo, p[a]), hi = std::max(hi, p[a]);
        CHECK(pa->minValues[a] == lo);
        CHECK(pa->maxValues[a] == hi);
      }
      std::vector<std::uint32_t> I(ia->count);
      std::memcpy(I.data(), idata, I.size() * 4);
      for (std::size_t t = 0; t < in.triangles.size(); ++t)
        for (int k = 0; k < 3; ++k) REQUIRE(I[3 * t + k] == static_cast<std::uint32_t>(in.triangles[t][k]));
    }
  }
}

// ================================================================================================================ (4)

TEST_CASE("glTF Draco: measured error within the shared grid step, smaller file, touching organs share the grid",
          "[export][gltf][draco]") {
  const fs::path dir = psm::test::fresh_dir("gltf_draco");
  for (const Family& f : fixtures()) {
    INFO(f.name);
    const fs::path plain = dir / (f.name + ".glb"), packed = dir / (f.name + "_draco.glb");
    const GltfResult rp = write_glb(f.organs, {}, provenance(), {}, plain);
    const GltfResult rd = write_glb(f.organs, {}, provenance(), {.draco = true}, packed);

    // Step of the shared grid: largest extent of all organs over 2^14 - 1.
    double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
    for (const SurfaceMesh& m : f.organs)
      for (const Vec3& p : m.vertices_lps_mm)
        for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]);
    const double extent = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
    CHECK(rd.draco_quantisation_step_mm == Approx(extent / 16383.0).epsilon(1e-5));
    REQUIRE(rd.draco_bytes_per_organ.size() == f.organs.size());
    CHECK(rd.file_bytes < rp.file_bytes);
    std::uint64_t draco_total = 0;
    for (auto b : rd.draco_bytes_per_organ) draco_total += b;
    CHECK(draco_total < rd.file_bytes);
    WARN(f.name << ": plain " << rp.file_bytes << " B, Draco " << rd.file_bytes << " B (ratio "
                << static_cast<double>(rp.file_bytes) / rd.file_bytes << "), step " << rd.draco_quantisation_step_mm
                << " mm, measured max error " << rd.draco_max_position_error_mm << " mm");
    CHECK(rd.draco_max_position_error_mm > 0);
    CHECK(rd.draco_max_position_error_mm <= rd.draco_quantisation_step_mm);
    // Half a step per axis at most: sqrt(3)/2 step in 3-D, plus float32 rounding (~1e-5 mm here).
    CHECK(rd.draco_max_position_error_mm <= 0.5 * std::sqrt(3.0) * rd.draco_quantisation_step_mm + 1e-4);

    // The file's own structure and an independent decode of its bytes.
    const Glb g = parse_glb(packed);
    const auto& used = g.gltf["extensionsUsed"];
    const auto& required = g.gltf["extensionsRequired"];
    CHECK(std::find(used.begin(), used.end(), "KHR_draco_mesh_compression") != used.end());
    CHECK(std::find(required.begin(), required.end(), "KHR_draco_mesh_compression") != required.end());
    double independent_max_mm = 0;
    std::vector<Decoded> decoded;
    for (std::size_t o = 0; o < f.organs.size(); ++o) {
      const SurfaceMesh& in = f.organs[o];
      INFO(in.organ);
      const json& prim = g.gltf["meshes"][o]["primitives"][0];
      for (const char* attr : {"POSITION", "NORMAL"}) {
        const json& acc = g.gltf["accessors"][prim["attributes"][attr].get<int>()];
        CHECK_FALSE(acc.contains("bufferView"));
        CHECK_FALSE(acc.contains("byteOffset"));
      }
      const json& iacc = g.gltf["accessors"][prim["indices"].get<int>()];
      CHECK_FALSE(iacc.contains("bufferView"));
      CHECK(iacc["componentType"] == 5125);
      const Decoded d = decode_draco(g, static_cast<int>(o));
      CHECK(d.faces.size() == in.triangles.size());
      CHECK(iacc["count"] == 3 * d.faces.size());
      const json& pacc = g.gltf["accessors"][prim["attributes"]["POSITION"].get<int>()];
      CHECK(pacc["count"] == d.points.size());
      CHECK(d.points.size() == in.vertices_lps_mm.size());
      for (int a = 0; a < 3; ++a) {
        float mn = d.points[0][a], mx = d.points[0][a];
        for (const Float3& p : d.points) mn = std::min(mn, p[a]), mx = std::max(mx, p[a]);
        CHECK(pacc["min"][a].get<double>() == mn);
        CHECK(pacc["max"][a].get<double>() == mx);
      }
      // Every input vertex has a decoded point within the error; every decoded point is near an input vertex.
      std::vector<Vec3> input_g;
      double axis_max_mm = 0;
      for (const Vec3& p : in.vertices_lps_mm) {
        input_g.push_back(lps_mm_to_gltf(p));
        const auto [i, dist_m] = nearest(d.points, input_g.back());
        independent_max_mm = std::max(independent_max_mm, dist_m * 1000.0);
        for (int a = 0; a < 3; ++a)
          axis_max_mm = std::max(axis_max_mm, std::abs(d.points[i][a] - input_g.back()[a]) * 1000.0);
      }
      // Per axis the grid rounds to the nearest step: half a step, plus float32 rounding of metres (~1.5e-5 mm).
      CHECK(axis_max_mm <= 0.5 * rd.draco_quantisation_step_mm + 3e-5);
      CHECK(axis_max_mm > 0.3 * rd.draco_quantisation_step_mm);  // and the grid really is that coarse
      for (const Float3& p : d.points) {
        double best_m = 1e300;
        for (const Vec3& q : input_g) best_m = std::min(best_m, norm(to_vec(p) - q));
        CHECK(best_m * 1000 <= rd.draco_max_position_error_mm + 1e-9);
      }
      // Decoded triangles keep the outward orientation: the decoded volume equals the input's.
      std::vector<Vec3> DX;
      for (const Float3& p : d.points) DX.push_back(to_vec(p));
      std::vector<std::array<std::int32_t, 3>> DT;
      for (const auto& t : d.faces) DT.push_back({(int)t[0], (int)t[1], (int)t[2]});
      CHECK(signed_volume(DX, DT) * 1e9 == Approx(signed_volume(in.vertices_lps_mm, in.triangles)).epsilon(1e-3));
      decoded.push_back(d);
    }
    CHECK(independent_max_mm <= rd.draco_max_position_error_mm + 1e-9);
    CHECK(independent_max_mm == Approx(rd.draco_max_position_error_mm).margin(1e-6));

    // Touching organs: every vertex the two organs share decodes to the same float triple in both.
    if (f.organs.size() == 2) {
      std::size_t shared = 0;
      for (const Vec3& p : f.organs[0].vertices_lps_mm)
        for (const Vec3& q : f.organs[1].vertices_lps_mm)
          if (p == q) {
            ++shared;
            const Vec3 gp = lps_mm_to_gltf(p);
            const auto [ia, da] = nearest(decoded[0].points, gp);
            const auto [ib, db] = nearest(decoded[1].points, gp);
            CHECK(decoded[0].points[ia] == decoded[1].points[ib]);
          }
      CHECK(shared >= 1);
      if (f.name == "touching_boxes") CHECK(shared == 49);
    }
  }
}

TEST_CASE("glTF Draco: more position bits, smaller error; fewer bits, smaller file", "[export][gltf][draco]") {
  const fs::path dir = psm::test::fresh_dir("gltf_draco_bits");
  const std::vector<SurfaceMesh> organs = {icosphere({60, -20, 150}, 40, 3, "liver")};
  double previous_error = 1e9;
  std::uint64_t previous_bytes = 0;
  for (const int bits : {10, 14, 18, 22}) {
    const std::string name = std::to_string(bits) + "bits.glb";
    const GltfResult r = write_glb(organs, {}, {}, {.draco = true, .draco_position_bits = bits}, dir / name);
    INFO(bits << " bits: error " << r.draco_max_position_error_mm << " mm, step " << r.draco_quantisation_step_mm
              << " mm, " << r.file_bytes << " B");
    CHECK(r.draco_max_position_error_mm <= r.draco_quantisation_step_mm + 1e-4);
    CHECK(r.draco_max_position_error_mm < previous_error);
    CHECK(r.file_bytes > previous_bytes);
    previous_error = r.draco_max_position_error_mm;
    previous_bytes = r.file_bytes;
  }
}

// ====================================================================================================== errors,
// colours

TEST_CASE("glTF: bad input and unwritable files are typed errors naming the problem", "[export][gltf]") {
  const fs::path dir = psm::test::fresh_dir("gltf_errors");
  const SurfaceMesh liver = icosphere({60, -20, 150}, 40, 1, "liver");
  const auto throws = [&](const std::vector<SurfaceMesh>& organs, const std::vector<OrganLook>& looks,
                          const GltfOptions& o, const std::string& needle) {
    INFO(needle);
    CHECK_THROWS_AS(write_glb(organs, looks, {}, o, dir / "x.glb"), InvalidInput);
    CHECK_THROWS_WITH(write_glb(organs, looks, {}, o, dir / "x.glb"),
                      Catch::Matchers::Contains("write_glb") && Catch::Matchers::Contains(needle));
    CHECK_FALSE(fs::exists(dir / "x.glb"));
  };
  throws({}, {}, {}, "no organs");
  SurfaceMesh empty = liver;
  empty.triangles.clear();
  throws({empty}, {}, {}, "has no triangles");
  SurfaceMesh bad = liver;
  bad.triangles[5][1] = 9999;
  throws({bad}, {}, {}, "index 9999 out of range");
  SurfaceMesh nan = liver;
  nan.vertices_lps_mm[3][2] = std::nan("");
  throws({nan}, {}, {}, "vertex 3 is not finite");
  SurfaceMesh unnamed = liver;
  unnamed.organ.clear();
  throws({unnamed}, {}, {}, "has no name");
  throws({liver, liver}, {}, {}, "appears twice");
  throws({liver}, {{.organ = "spleen"}}, {}, "'spleen' names no organ");
  throws({liver}, {{.organ = "liver", .base_color_rgba = {1.5f, 0, 0, 1}}}, {}, "outside [0, 1]");
  throws({liver}, {{.organ = "liver"}, {.organ = "liver"}}, {}, "two OrganLook");
  throws({liver}, {}, {.draco = true, .draco_position_bits = 7}, "draco_position_bits = 7");
  throws({liver}, {}, {.draco = true, .draco_speed = 11}, "draco_speed = 11");
  throws({liver}, {}, {.draco = true, .draco_normal_bits = 31}, "draco_normal_bits = 31");
  CHECK_THROWS_AS(write_glb({liver}, {}, {}, {}, dir / "no" / "such" / "dir" / "x.glb"), OutputError);
  CHECK_THROWS_WITH(write_glb({liver}, {}, {}, {}, dir / "no" / "such" / "dir" / "x.glb"),
                    Catch::Matchers::Contains("no/such/dir"));
}

TEST_CASE("glTF: default organ colours follow Slicer's GenericAnatomyColors", "[export][gltf]") {
  const auto lin = [](int v) {
    const double c = v / 255.0;
    return c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4);
  };
  const auto liver = default_organ_colour("liver");
  CHECK(liver[0] == Approx(lin(221)).margin(1e-6));
  CHECK(liver[1] == Approx(lin(130)).margin(1e-6));
  CHECK(liver[2] == Approx(lin(101)).margin(1e-6));
  CHECK(liver[3] == 1.0f);
  CHECK(default_organ_colour("Liver") == liver);
  CHECK(default_organ_colour("kidney_left") == default_organ_colour("Right Kidney"));
  CHECK(default_organ_colour("kidney_left") != liver);
  CHECK(default_organ_colour("spleen") != default_organ_colour("pancreas"));
  CHECK(default_organ_colour("inferior-vena-cava") == default_organ_colour("inferior_vena_cava"));
  const auto unknown = default_organ_colour("organ_x42");
  CHECK(unknown == default_organ_colour("organ_x42"));
  for (float c : unknown) CHECK((c >= 0 && c <= 1));
}

TEST_CASE("glTF Draco: vertices that collapse on the grid are refused, unused vertices are dropped",
          "[export][gltf][draco][client]") {
  const fs::path dir = psm::test::fresh_dir("gltf_draco_edge");
  // An octahedron whose first triangle is split at a point 0.1 um from its corner: closed and manifold, but at 8 bits
  // (step 80 mm / 255 = 0.31 mm) the new point and the corner land on one grid point.
  SurfaceMesh m = octasphere({60, -20, 150}, 40, 0, "gallbladder");
  const auto t = m.triangles[0];
  const Vec3 a = m.vertices_lps_mm[t[0]];
  m.vertices_lps_mm.push_back(a + Vec3{1e-4, -1e-4, 1e-4});
  const int p = static_cast<int>(m.vertices_lps_mm.size()) - 1;
  m.triangles[0] = {t[0], t[1], p};
  m.triangles.push_back({t[1], t[2], p});
  m.triangles.push_back({t[2], t[0], p});
  CHECK_THROWS_AS(write_glb({m}, {}, {}, {.draco = true, .draco_position_bits = 8}, dir / "collapsed.glb"),
                  InvalidInput);
  CHECK_THROWS_WITH(
      write_glb({m}, {}, {}, {.draco = true, .draco_position_bits = 8}, dir / "collapsed.glb"),
      Catch::Matchers::Contains("'gallbladder'") && Catch::Matchers::Contains("raise draco_position_bits"));
  CHECK_FALSE(fs::exists(dir / "collapsed.glb"));
  // Without Draco the same mesh is written (0.1 um is above float32's ~0.015 um spacing at 0.2 m).
  const GltfResult plain = write_glb({m}, {}, {}, {}, dir / "plain.glb");
  CHECK(plain.file_bytes > 0);

  // An unreferenced vertex: kept in the plain file (accessor element i = input vertex i), dropped by Draco.
  SurfaceMesh u = icosphere({60, -20, 150}, 40, 2, "liver");
  u.vertices_lps_mm.push_back({0, 0, 0});
  const GltfResult rd = write_glb({u}, {}, {}, {.draco = true}, dir / "unused_draco.glb");
  CHECK(rd.draco_max_position_error_mm <= rd.draco_quantisation_step_mm);
  const Glb g = parse_glb(dir / "unused_draco.glb");
  const json& prim = g.gltf["meshes"][0]["primitives"][0];
  CHECK(g.gltf["accessors"][prim["attributes"]["POSITION"].get<int>()]["count"] == u.vertices_lps_mm.size() - 1);
  write_glb({u}, {}, {}, {}, dir / "unused.glb");
  for (const char* f : {"unused_draco.glb", "unused.glb"}) {
    const json rep = validate(dir / f);
    INFO(f << ": " << rep["issues"].dump());
    CHECK(rep["issues"]["numErrors"] == 0);
  }
}

}  // namespace psm::gltf_test
