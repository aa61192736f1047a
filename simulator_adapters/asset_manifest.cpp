// asset.json writer, folder hashing and statistics helpers (see asset_manifest.h; the schema is asset.schema.json).
#include "simulator_adapters/asset_manifest.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <limits>
#include <regex>
#include <set>

#include "export/atomic_file.h"
#include "export/surface_io.h"
#include "pipeline/errors.h"
#include "pipeline/sha256.h"
#include "psmesh/version.h"
#include "stages/validate/surface_validation.h"
#include "stages/validate/tet_quality.h"

namespace psm {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::ordered_json;  // keys in the documented order

constexpr const char* kManifestFn = "write_asset_manifest";

const std::set<std::string>& known_roles() {
  static const std::set<std::string> roles = {
      "gltf",          "surface-obj", "surface-stl",  "surface-ply",   "volume-msh22",  "volume-msh41",
      "volume-vtk",    "volume-vtu",  "volume-medit", "volume-abaqus", "volume-tetgen", "sofa-scene",
      "calculix-deck", "report",      "schema",       "preview",       "other"};
  return roles;
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

[[noreturn]] void bad(const std::string& what) { throw InvalidInput(std::string(kManifestFn) + ": " + what); }

double finite(double v, const std::string& what) {
  if (!std::isfinite(v)) bad(what + " is not finite (" + std::to_string(v) + ")");
  return v;
}

bool is_sha256(const std::string& s) {
  return s.size() == 64 &&
         std::all_of(s.begin(), s.end(), [](char c) { return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'); });
}

bool is_relative_path(const std::string& p) {
  if (p.empty() || p[0] == '/' || p.find('\\') != std::string::npos) return false;
  std::size_t start = 0;
  while (start <= p.size()) {
    const std::size_t end = std::min(p.find('/', start), p.size());
    const std::string seg = p.substr(start, end - start);
    if (seg.empty() || seg == "." || seg == "..") return false;
    start = end + 1;
  }
  return true;
}

std::string file_head(const fs::path& file, std::size_t n) {
  std::ifstream f(file, std::ios::binary);
  std::string s(n, '\0');
  f.read(s.data(), static_cast<std::streamsize>(n));
  s.resize(static_cast<std::size_t>(f.gcount()));
  return s;
}

//! Role of a file from its name (and for .msh / .inp its first bytes).
std::string role_of(const fs::path& file) {
  const std::string name = lower(file.filename().string());
  const std::string ext = lower(file.extension().string());
  if (ext == ".glb" || ext == ".gltf") return "gltf";
  if (ext == ".obj") return "surface-obj";
  if (ext == ".stl") return "surface-stl";
  if (ext == ".ply") return "surface-ply";
  if (ext == ".msh") {
    const std::string h = file_head(file, 64);
    const auto v = h.find("$MeshFormat");
    if (v != std::string::npos) {
      const std::string rest = h.substr(v + 11);
      const auto d = rest.find_first_of("0123456789");
      if (d != std::string::npos && rest[d] == '2') return "volume-msh22";
      if (d != std::string::npos && rest[d] == '4') return "volume-msh41";
    }
    return "other";
  }
  if (ext == ".vtk") return "volume-vtk";
  if (ext == ".vtu") return "volume-vtu";
  if (ext == ".mesh") return "volume-medit";
  if (ext == ".inp")
    return lower(file_head(file, 1 << 20)).find("*step") != std::string::npos ? "calculix-deck" : "volume-abaqus";
  if (ext == ".node" || ext == ".ele" || ext == ".face") return "volume-tetgen";
  if (ext == ".scn") return "sofa-scene";
  if (name.size() > 12 && name.compare(name.size() - 12, 12, ".schema.json") == 0) return "schema";
  if (ext == ".json") return "report";
  if (ext == ".png" || ext == ".jpg" || ext == ".jpeg") return "preview";
  return "other";
}

std::string organ_of(const std::string& filename, const std::vector<std::string>& organs) {
  std::string best;
  for (const std::string& o : organs) {
    if (o.empty() || o.size() <= best.size() || filename.size() <= o.size()) continue;
    if (filename.compare(0, o.size(), o) != 0) continue;
    const char next = filename[o.size()];
    if (next == '.' || next == '_') best = o;
  }
  return best;
}

json colour_json(const std::array<float, 4>& c, const std::string& organ) {
  json a = json::array();
  for (float v : c) {
    if (!(v >= 0.0f && v <= 1.0f))
      bad("organ '" + organ + "' colour component " + std::to_string(v) + " outside [0, 1]");
    char text[16];
    std::snprintf(text, sizeof text, "%.6g", static_cast<double>(v));  // 0.6f as 0.6, not 0.6000000238418579
    a.push_back(std::strtod(text, nullptr));
  }
  return a;
}

json organ_json(const OrganManifest& o) {
  if (o.name.empty()) bad("an organ has no name");
  validate_material(o.material, std::string(kManifestFn) + " (organ '" + o.name + "')");
  const SurfaceStats& s = o.surface;
  if (s.vertices < 0 || s.triangles < 0 || !(s.area_mm2 >= 0) || !std::isfinite(s.volume_ml))
    bad("organ '" + o.name + "' has negative or non-finite surface statistics");
  json j = {{"name", o.name},
            {"colour_rgba", colour_json(o.colour_rgba, o.name)},
            {"material",
             {{"name", o.material.name},
              {"youngs_modulus_pa", o.material.youngs_modulus_pa},
              {"poisson_ratio", o.material.poisson_ratio},
              {"density_kg_m3", o.material.density_kg_m3},
              {"source", o.material.source}}},
            {"surface",
             {{"vertices", s.vertices},
              {"triangles", s.triangles},
              {"area_mm2", finite(s.area_mm2, "surface area")},
              {"volume_ml", s.volume_ml},
              {"watertight", s.watertight}}}};
  if (o.tet) {
    const TetStats& t = *o.tet;
    if (t.nodes < 0 || t.tets < 0) bad("organ '" + o.name + "' has negative tet counts");
    j["tet"] = {{"nodes", t.nodes},
                {"tets", t.tets},
                {"min_dihedral_deg", finite(t.min_dihedral_deg, "min_dihedral_deg")},
                {"max_radius_edge", finite(t.max_radius_edge, "max_radius_edge")}};
  }
  if (o.lods.empty() || o.lods.front().level != 0) bad("organ '" + o.name + "' needs LOD0 (the full surface) first");
  json lods = json::array();
  for (std::size_t i = 0; i < o.lods.size(); ++i) {
    const LodInfo& l = o.lods[i];
    if (l.level != static_cast<int>(i))
      bad("organ '" + o.name + "' LOD " + std::to_string(i) + " has level " + std::to_string(l.level) +
          " (levels must be 0, 1, 2, ...)");
    if (l.vertices < 0 || l.triangles < 0) bad("organ '" + o.name + "' LOD with negative counts");
    json lj = {{"level", l.level}, {"vertices", l.vertices}, {"triangles", l.triangles}};
    if (!l.file.empty()) {
      if (!is_relative_path(l.file)) bad("LOD file '" + l.file + "' is not a relative path inside the asset folder");
      lj["file"] = l.file;
    }
    if (!l.gltf_mesh.empty()) lj["gltf_mesh"] = l.gltf_mesh;
    lods.push_back(lj);
  }
  j["lods"] = lods;
  return j;
}

json file_json(const ManifestFile& f) {
  if (!is_relative_path(f.path)) bad("file path '" + f.path + "' is not a relative path inside the asset folder");
  if (!known_roles().count(f.role)) bad("file '" + f.path + "' has unknown role '" + f.role + "'");
  if (!std::regex_match(f.format, std::regex("[a-z0-9]+"))) bad("file '" + f.path + "' has format '" + f.format + "'");
  if (!is_sha256(f.sha256)) bad("file '" + f.path + "' has sha256 '" + f.sha256 + "' (need 64 lowercase hex digits)");
  json j = {{"path", f.path}, {"role", f.role}, {"format", f.format}, {"bytes", f.bytes}, {"sha256", f.sha256}};
  if (!f.organ.empty()) j["organ"] = f.organ;
  if (!f.frame.empty()) {
    if (f.frame != "LPS" && f.frame != "RAS") bad("file '" + f.path + "' has frame '" + f.frame + "'");
    j["frame"] = f.frame;
  }
  return j;
}

}  // namespace

SurfaceStats surface_stats(const SurfaceValidationReport& r) {
  return {r.vertices, r.triangles, r.area_mm2, r.volume_mm3 / 1000.0, r.watertight()};
}

SurfaceStats surface_stats(const SurfaceMesh& mesh) { return surface_stats(validate_surface(mesh)); }

TetStats tet_stats(const TetMesh& mesh, std::int32_t region) {
  const std::vector<TetElementQuality> q = tet_mesh_quality(mesh);
  if (region >= 0 && mesh.region.size() != mesh.tets.size())
    throw InvalidInput("tet_stats: " + std::to_string(mesh.region.size()) + " region entries for " +
                       std::to_string(mesh.tets.size()) + " tets");
  std::vector<char> used(mesh.vertices_lps_mm.size(), 0);
  TetStats s;
  s.min_dihedral_deg = std::numeric_limits<double>::infinity();
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) {
    if (region >= 0 && mesh.region[t] != region) continue;
    ++s.tets;
    for (std::int32_t v : mesh.tets[t]) used[v] = 1;
    s.min_dihedral_deg = std::min(s.min_dihedral_deg, q[t].min_dihedral_deg);
    if (std::isfinite(q[t].radius_edge_ratio)) s.max_radius_edge = std::max(s.max_radius_edge, q[t].radius_edge_ratio);
  }
  if (s.tets == 0) throw InvalidInput("tet_stats: region " + std::to_string(region) + " has no tet");
  s.nodes = std::count(used.begin(), used.end(), 1);
  return s;
}

std::string utc_iso8601(std::time_t t) {
  std::tm tm{};
  gmtime_r(&t, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return stamp;
}

std::vector<ManifestFile> hash_asset_files(const fs::path& folder, const HashAssetOptions& options) {
  if (!fs::is_directory(folder)) throw InputNotFound("hash_asset_files: " + folder.string() + " is not a directory");
  std::vector<ManifestFile> out;
  for (auto it = fs::recursive_directory_iterator(folder); it != fs::recursive_directory_iterator(); ++it) {
    const auto& entry = *it;
    // Hidden files and folders are psmesh's own bookkeeping (.psmesh/: the incremental-run cache), not the asset.
    if (entry.path().filename().string().starts_with(".")) {
      if (entry.is_directory()) it.disable_recursion_pending();
      continue;
    }
    if (!entry.is_regular_file()) continue;
    const std::string rel = fs::relative(entry.path(), folder).generic_string();
    if (entry.path().extension() == ".tmp") continue;
    if (std::find(options.exclude.begin(), options.exclude.end(), rel) != options.exclude.end()) continue;
    ManifestFile f;
    f.path = rel;
    f.role = role_of(entry.path());
    const std::string ext = lower(entry.path().extension().string());
    f.format = ext.size() > 1 ? ext.substr(1) : "unknown";
    if (!std::regex_match(f.format, std::regex("[a-z0-9]+"))) f.format = "unknown";
    f.bytes = static_cast<std::uint64_t>(entry.file_size());
    f.sha256 = sha256_file(entry.path());
    f.organ = organ_of(entry.path().filename().string(), options.organs);
    if (f.role == "surface-obj" || f.role == "surface-stl" || f.role == "surface-ply")
      if (const auto fr = read_surface_frame(entry.path())) f.frame = surface_frame_name(*fr);
    out.push_back(std::move(f));
  }
  std::sort(out.begin(), out.end(), [](const ManifestFile& a, const ManifestFile& b) { return a.path < b.path; });
  return out;
}

nlohmann::ordered_json to_json(const AssetManifest& m) {
  const std::string& created = m.created_utc;
  if (!created.empty() && !std::regex_match(created, std::regex(R"(\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}(\.\d+)?Z)")))
    bad("created_utc '" + created + "' is not YYYY-MM-DDThh:mm:ssZ");
  if (m.exam.path.empty() || m.exam.name.empty()) bad("source exam path and name are required");
  if (!is_sha256(m.exam.sha256)) bad("source exam sha256 '" + m.exam.sha256 + "' (need 64 lowercase hex digits)");
  if (m.organs.empty()) bad("no organs");
  json g = json::array();
  for (double v : m.gltf_to_lps_mm) g.push_back(finite(v, "gltf_to_lps_mm entry"));
  const auto& M = m.gltf_to_lps_mm;  // column-major: M[col * 4 + row]
  const double det =
      M[0] * (M[5] * M[10] - M[9] * M[6]) - M[4] * (M[1] * M[10] - M[9] * M[2]) + M[8] * (M[1] * M[6] - M[5] * M[2]);
  if (M[15] != 1.0 || M[3] != 0.0 || M[7] != 0.0 || M[11] != 0.0 || det == 0.0)
    bad("gltf_to_lps_mm is not an affine transform with an invertible 3x3 part (was it set?)");

  json exam = {{"path", m.exam.path}, {"name", m.exam.name}, {"sha256", m.exam.sha256}};
  if (!m.exam.series_instance_uid.empty()) exam["series_instance_uid"] = m.exam.series_instance_uid;
  if (!m.exam.study_instance_uid.empty()) exam["study_instance_uid"] = m.exam.study_instance_uid;

  json organs = json::array();
  std::set<std::string> names;
  for (const OrganManifest& o : m.organs) {
    if (!names.insert(o.name).second) bad("organ '" + o.name + "' is listed twice");
    organs.push_back(organ_json(o));
  }
  json files = json::array();
  std::set<std::string> paths;
  for (const ManifestFile& f : m.files) {
    if (!paths.insert(f.path).second) bad("file '" + f.path + "' is listed twice");
    if (!f.organ.empty() && !names.count(f.organ)) bad("file '" + f.path + "' names unknown organ '" + f.organ + "'");
    files.push_back(file_json(f));
  }
  nlohmann::ordered_json out = {
      {"manifest_version", 1},
      {"generator", {{"name", "psmesh"}, {"version", m.psmesh_version.empty() ? PSMESH_VERSION : m.psmesh_version}}}};
  if (!created.empty()) out["created_utc"] = created;
  out.update(nlohmann::ordered_json{
      {"source_exam", exam},
      {"frames",
       {{"world",
         {{"name", "LPS"}, {"units", "mm"}, {"axes", "+x left, +y posterior, +z superior (DICOM patient frame)"}}},
        {"gltf",
         {{"units", "m"},
          {"up", "+Y"},
          {"handedness", "right"},
          {"gltf_to_lps_mm", g},
          {"matrix_layout", "column-major 4x4"}}}}},
      {"units",
       {{"length", "mm"},
        {"area", "mm^2"},
        {"volume", "mL"},
        {"angle", "deg"},
        {"youngs_modulus", "Pa"},
        {"density", "kg/m^3"},
        {"mass", "kg"}}},
      {"organs", organs},
      {"files", files}});
  return out;
}

void write_asset_manifest(const AssetManifest& manifest, const fs::path& file) {
  const std::string text = to_json(manifest).dump(2) + "\n";
  write_file_atomically(text, file);
}

std::vector<std::string> check_asset_files(const AssetManifest& manifest, const fs::path& folder) {
  std::vector<std::string> problems;
  for (const ManifestFile& f : manifest.files) {
    const fs::path p = folder / f.path;
    std::error_code ec;
    if (!fs::is_regular_file(p, ec)) {
      problems.push_back(f.path + ": listed but missing");
      continue;
    }
    const auto bytes = static_cast<std::uint64_t>(fs::file_size(p, ec));
    if (bytes != f.bytes)
      problems.push_back(f.path + ": " + std::to_string(bytes) + " bytes, listed " + std::to_string(f.bytes));
    else if (sha256_file(p) != f.sha256)
      problems.push_back(f.path + ": SHA-256 differs from the listed " + f.sha256);
  }
  return problems;
}

}  // namespace psm
