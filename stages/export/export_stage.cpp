#include "stages/export/export_stage.h"

#include <cstdlib>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "export/gltf.h"
#include "export/surface_io.h"
#include "export/volume_mesh_io.h"
#include "pipeline/errors.h"
#include "pipeline/sys_error.h"
#include "pipeline/pipeline_data.h"
#include "pipeline/text.h"
#include "psmesh/asset_schema.h"
#include "psmesh/version.h"
#include "simulator_adapters/asset_manifest.h"
#include "simulator_adapters/materials.h"
#include "simulator_adapters/sofa_scene.h"
#include "stages/tetrahedralize/tetrahedralize_stage.h"

namespace psm {
namespace fs = std::filesystem;
namespace {

//! Where organ `name` lives among the tet meshes: (mesh index, region), or (-1, -1).
std::pair<int, std::int32_t> find_organ(const std::vector<TetMesh>& meshes, const std::string& name) {
  for (std::size_t m = 0; m < meshes.size(); ++m)
    for (std::size_t r = 0; r < meshes[m].organs.size(); ++r)
      if (meshes[m].organs[r] == name) return {static_cast<int>(m), static_cast<std::int32_t>(r)};
  return {-1, -1};
}

}  // namespace

void ExportStage::check_preconditions(const PipelineData& data) const {
  if (data.surfaces.empty()) throw PreconditionError("export: needs the assemble stage's surfaces");
}

void ExportStage::run(PipelineData& data, StageContext& ctx) const {
  const ExportOptions& o = data.config.export_;
  const fs::path out = ctx.output_dir();
  if (o.asset_name.empty() || file_stem(o.asset_name) != o.asset_name)
    throw ConfigError("export.asset_name must be a plain file name ([A-Za-z0-9_.-]), got '" + o.asset_name + "'");
  std::vector<std::string> organs;
  for (const SurfaceMesh& s : data.surfaces) organs.push_back(s.organ);

  // glTF: plain and Draco, the same looks.
  std::vector<OrganLook> looks;
  for (const std::string& organ : organs) looks.push_back({organ, default_organ_colour(organ)});
  GltfProvenance prov;
  prov.exam_sha256 = data.inputs.exam_sha256;
  prov.exam_name = data.inputs.exam.filename().string();
  if (data.exam) {
    prov.series_instance_uid = data.exam->info.series_instance_uid;
    prov.study_instance_uid = data.exam->info.study_instance_uid;
  }
  prov.psmesh_version = PSMESH_VERSION;
  std::array<double, 16> gltf_to_lps{};
  nlohmann::json gltf_metrics = nlohmann::json::object();
  if (o.gltf) {
    const GltfResult plain = write_glb(data.surfaces, looks, prov, {}, out / (o.asset_name + ".glb"));
    ctx.output(o.asset_name + ".glb");
    gltf_to_lps = plain.gltf_to_lps_mm;
    gltf_metrics["glb_bytes"] = plain.file_bytes;
    if (o.draco) {
      GltfOptions d;
      d.draco = true;
      d.draco_position_bits = o.draco_position_bits;
      d.draco_normal_bits = o.draco_normal_bits;
      const GltfResult dr = write_glb(data.surfaces, looks, prov, d, out / (o.asset_name + "_draco.glb"));
      ctx.output(o.asset_name + "_draco.glb");
      gltf_metrics["draco_glb_bytes"] = dr.file_bytes;
      gltf_metrics["draco_size_ratio"] =
          dr.file_bytes > 0 ? static_cast<double>(plain.file_bytes) / static_cast<double>(dr.file_bytes) : 0.0;
      gltf_metrics["draco_quantisation_step_mm"] = dr.draco_quantisation_step_mm;
      gltf_metrics["draco_max_position_error_mm"] = dr.draco_max_position_error_mm;
    }
    ctx.metric("gltf", gltf_metrics);
  }
  ctx.progress().report(0.3);

  // Surfaces for other tools.
  if (o.surfaces) {
    fs::create_directories(out / "surfaces");
    const SurfaceWriteOptions so{.frame = o.surface_frame, .vertex_normals = true};
    for (const SurfaceMesh& s : data.surfaces) {
      const std::string stem = "surfaces/" + file_stem(s.organ);
      write_obj(s, out / (stem + ".obj"), so);
      write_stl_binary(s, out / (stem + ".stl"), so);
      write_surface_ply(s, out / (stem + ".ply"), so);
      for (const char* ext : {".obj", ".stl", ".ply"}) ctx.output(stem + ext);
    }
  }
  ctx.progress().report(0.45);

  // More volume formats next to the tetrahedralize stage's.
  if (o.volume_formats && !data.tet_meshes.empty()) {
    fs::create_directories(out / "tet");
    for (const TetMesh& m : data.tet_meshes) {
      const std::string stem = "tet/" + tet_mesh_file_stem(m, data.tet_meshes.size());
      write_vtk(m, out / (stem + ".vtk"));
      write_msh41(m, out / (stem + "_msh41.msh"));
      write_medit(m, out / (stem + ".mesh"));
      write_abaqus_inp(m, out / (stem + ".inp"));
      for (const char* ext : {".vtk", "_msh41.msh", ".mesh", ".inp"}) ctx.output(stem + ext);
    }
  }
  ctx.progress().report(0.6);

  // SOFA: one body per organ with its own MSH 2.2 and LPS OBJ beside the scene.
  if (o.sofa && !data.tet_meshes.empty()) {
    fs::create_directories(out / "sofa");
    SofaSceneInput scene;
    for (const SurfaceMesh& s : data.surfaces) {
      const auto [mi, region] = find_organ(data.tet_meshes, s.organ);
      if (mi < 0) continue;
      const std::string stem = file_stem(s.organ);
      write_msh22(tet_region_submesh(data.tet_meshes[static_cast<std::size_t>(mi)], region),
                  out / "sofa" / (stem + ".msh"));
      write_obj(s, out / "sofa" / (stem + ".obj"), {});
      ctx.output("sofa/" + stem + ".msh");
      ctx.output("sofa/" + stem + ".obj");
      SofaBody b;
      b.name = s.organ;
      b.volume_msh = stem + ".msh";
      b.surface_obj = stem + ".obj";
      b.material = lookup_material(s.organ).material;
      b.colour_rgba = default_organ_colour(s.organ);
      scene.bodies.push_back(b);
    }
    SofaOptions so;
    so.fixed_band_mm = o.sofa_fixed_band_mm;
    so.gravity_lps_m_s2 = o.sofa_gravity == SceneGravity::Posterior ? Vec3{0.0, 9.81, 0.0} : Vec3{0.0, 0.0, -9.81};
    const SofaSceneResult sr = write_sofa_scene(scene, so, out / "sofa" / (o.asset_name + ".scn"));
    ctx.output("sofa/" + o.asset_name + ".scn");
    nlohmann::json bodies = nlohmann::json::array();
    for (const SofaBodySummary& b : sr.bodies)
      bodies.push_back({{"node", b.node_name},
                        {"nodes", b.nodes},
                        {"tets", b.tets},
                        {"fixed_nodes", b.fixed_nodes},
                        {"mass_kg", b.mass_kg}});
    ctx.metric("sofa",
               {{"scene", "sofa/" + o.asset_name + ".scn"}, {"bodies", bodies}, {"plugins", sr.required_plugins}});
  }
  ctx.progress().report(0.75);

  // The manifest last: it lists and hashes everything above (report.json is written after the stages).
  if (o.manifest) {
    if (!o.gltf) throw ConfigError("export.manifest needs export.gltf: asset.json records the glTF transform");
    {
      errno = 0;
      std::ofstream schema(out / "asset.schema.json", std::ios::binary);
      schema << kAssetSchemaJson;
      schema.close();
      if (!schema)
        throw OutputError("export: cannot write " + (out / "asset.schema.json").string() + ": " + system_reason());
    }
    ctx.output("asset.schema.json");
    AssetManifest m;
    if (const char* epoch = std::getenv("SOURCE_DATE_EPOCH")) {
      char* end = nullptr;
      const long long t = std::strtoll(epoch, &end, 10);
      if (end == epoch || *end != '\0' || t < 0)
        throw ConfigError(std::string("export: SOURCE_DATE_EPOCH '") + epoch + "' is not a non-negative integer");
      m.created_utc = utc_iso8601(static_cast<std::time_t>(t));
    }
    m.exam.path = data.inputs.exam.string();
    m.exam.name = prov.exam_name;
    m.exam.sha256 = prov.exam_sha256;
    m.exam.series_instance_uid = prov.series_instance_uid;
    m.exam.study_instance_uid = prov.study_instance_uid;
    m.gltf_to_lps_mm = gltf_to_lps;
    for (const SurfaceMesh& s : data.surfaces) {
      OrganManifest om;
      om.name = s.organ;
      om.colour_rgba = default_organ_colour(s.organ);
      om.material = lookup_material(s.organ).material;
      om.surface = surface_stats(s);
      const auto [mi, region] = find_organ(data.tet_meshes, s.organ);
      if (mi >= 0) om.tet = tet_stats(data.tet_meshes[static_cast<std::size_t>(mi)], region);
      LodInfo lod0;
      lod0.vertices = static_cast<std::int64_t>(s.vertices_lps_mm.size());
      lod0.triangles = static_cast<std::int64_t>(s.triangles.size());
      if (o.surfaces) lod0.file = "surfaces/" + file_stem(s.organ) + ".obj";
      lod0.gltf_mesh = s.organ;
      om.lods.push_back(lod0);
      m.organs.push_back(om);
    }
    HashAssetOptions ho;
    ho.organs = organs;
    m.files = hash_asset_files(out, ho);
    write_asset_manifest(m, out / "asset.json");
    ctx.output("asset.json");
    ctx.metric("manifest_files", m.files.size());
  }
  ctx.progress().report(1.0);
}

}  // namespace psm
