// Abaqus .inp mesh writer and the CalculiX gravity deck (see volume_mesh_io.h).
#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <set>

#include "export/volume_mesh_detail.h"
#include "export/volume_mesh_io.h"
#include "pipeline/errors.h"

namespace psm {
namespace {

using volume_io_detail::validate;
using volume_io_detail::write_atomically;

// CalculiX reads at most 132 characters per line and 80 per name.
constexpr std::size_t kMaxLine = 132;
constexpr std::size_t kMaxBaseName = 60;  // leaves room for "_<region>", "_SURFACE", "M_"
constexpr std::size_t kIdsPerLine = 8;
constexpr int kMaxNumber = 20;  // CalculiX reads a real from the first 20 characters of a field

//! The shortest text that reads back as v, or when that is longer than 20 characters, v with as many significant digits
//! as fit in 20 (>= 12 for coordinates below 1e100).
std::string abaqus_real(double v) {
  char b[64];
  const auto r = std::to_chars(b, b + sizeof b, v);
  if (r.ec == std::errc() && r.ptr - b <= kMaxNumber) return std::string(b, r.ptr);
  for (int digits = 16;; --digits) {
    const int n = std::snprintf(b, sizeof b, "%.*g", digits, v);
    if (n <= kMaxNumber || digits == 1) return std::string(b, static_cast<std::size_t>(n));
  }
}

//! Abaqus face number (1..4) of the face opposite local corner c: S1 = 1-2-3 (opposite corner 4), S2 = 1-4-2
//! (opposite 3), S3 = 2-4-3 (opposite 1), S4 = 3-4-1 (opposite 2).
int abaqus_face(int opposite_corner) {
  static constexpr int kFace[4] = {3, 4, 2, 1};
  return kFace[opposite_corner];
}

std::string upper(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

//! Data lines of an id list, kIdsPerLine per line.
std::string id_lines(const std::vector<std::int64_t>& ids) {
  std::string o;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    o += std::to_string(ids[i]);
    o += (i + 1 == ids.size() || (i + 1) % kIdsPerLine == 0) ? "\n" : ", ";
  }
  return o;
}

std::string mesh_text(const TetMesh& m, const AbaqusInpOptions& options) {
  const std::vector<std::string> names = abaqus_set_names(m);
  const auto nreg = static_cast<std::int32_t>(names.size());
  std::string o = "*HEADING\npsmesh tetrahedral mesh (C3D4), coordinates LPS millimetres\n";
  o += "** Frame: LPS (x = patient left, y = posterior, z = superior), lengths in mm. A deck including this file must\n"
       "** use consistent units, e.g. mm, tonne, s, N, MPa.\n"
       "** " +
       std::to_string(m.vertices_lps_mm.size()) + " nodes (id = vertex index + 1), " + std::to_string(m.tets.size()) +
       " elements (id = tet index + 1), positive orientation.\n";
  for (std::int32_t r = 0; r < nreg; ++r) {
    std::string organ = volume_io_detail::organ_name(m, r).substr(0, 40);
    for (char& c : organ)
      if (static_cast<unsigned char>(c) < 32) c = ' ';
    o += "** region " + std::to_string(r) + ": " + organ + " -> ELSET " + names[r] + "\n";
  }
  if (!m.vertices_lps_mm.empty()) o += "*NODE, NSET=NALL\n";
  for (std::size_t i = 0; i < m.vertices_lps_mm.size(); ++i) {
    const Vec3& p = m.vertices_lps_mm[i];
    o += std::to_string(i + 1) + ", " + abaqus_real(p[0]) + ", " + abaqus_real(p[1]) + ", " + abaqus_real(p[2]) + "\n";
  }
  if (!m.tets.empty()) o += "*ELEMENT, TYPE=C3D4, ELSET=EALL\n";
  for (std::size_t t = 0; t < m.tets.size(); ++t) {
    const auto& k = m.tets[t];
    o += std::to_string(t + 1) + ", " + std::to_string(k[0] + 1) + ", " + std::to_string(k[1] + 1) + ", " +
         std::to_string(k[2] + 1) + ", " + std::to_string(k[3] + 1) + "\n";
  }
  std::vector<std::vector<std::int64_t>> elements(static_cast<std::size_t>(nreg));
  for (std::size_t t = 0; t < m.tets.size(); ++t) elements[m.region[t]].push_back(static_cast<std::int64_t>(t + 1));
  for (std::int32_t r = 0; r < nreg; ++r)
    if (!elements[r].empty()) o += "*ELSET, ELSET=" + names[r] + "\n" + id_lines(elements[r]);
  if (!options.organ_surface_node_sets && !options.organ_element_surfaces) return o;

  const auto faces = volume_io_detail::region_boundary_faces(m);
  std::vector<std::set<std::int64_t>> nodes(static_cast<std::size_t>(nreg));
  std::vector<std::string> surfaces(static_cast<std::size_t>(nreg));
  for (const auto& f : faces) {
    const std::int32_t r = m.region[f.tet];
    for (std::int32_t v : f.vertices) nodes[r].insert(v + 1);
    surfaces[r] += std::to_string(f.tet + 1) + ", S" + std::to_string(abaqus_face(f.local_face)) + "\n";
  }
  for (std::int32_t r = 0; r < nreg; ++r) {
    if (elements[r].empty()) continue;
    if (options.organ_surface_node_sets)
      o += "*NSET, NSET=" + names[r] + "_SURFACE\n" + id_lines({nodes[r].begin(), nodes[r].end()});
    if (options.organ_element_surfaces) o += "*SURFACE, NAME=" + names[r] + "_FACES, TYPE=ELEMENT\n" + surfaces[r];
  }
  return o;
}

}  // namespace

std::vector<std::string> abaqus_set_names(const TetMesh& m) {
  const std::int32_t nreg = volume_io_detail::region_count(m);
  std::set<std::string> taken = {"EALL", "NALL", "PSM_FIXED"};
  std::vector<std::string> out;
  for (std::int32_t r = 0; r < nreg; ++r) {
    std::string s = volume_io_detail::organ_name(m, r);
    for (char& c : s)
      if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_') c = '_';
    if (!std::isalpha(static_cast<unsigned char>(s[0]))) s = "R_" + s;
    if (s.size() > kMaxBaseName) s.resize(kMaxBaseName);
    if (taken.count(upper(s))) (s += '_') += std::to_string(r);
    taken.insert(upper(s));
    out.push_back(s);
  }
  return out;
}

void write_abaqus_inp(const TetMesh& m, const std::filesystem::path& file, const AbaqusInpOptions& options) {
  validate(m, "write_abaqus_inp");
  for (std::size_t i = 0; i < m.vertices_lps_mm.size(); ++i)
    for (double x : m.vertices_lps_mm[i])
      if (!std::isfinite(x))
        throw InvalidInput("write_abaqus_inp: vertex " + std::to_string(i) + " has a non-finite coordinate");
  write_atomically(mesh_text(m, options), file);
}

CalculixDeck write_calculix_gravity_deck(const TetMesh& m, const std::filesystem::path& deck_file,
                                         const CalculixGravityDeckOptions& options) {
  const char* fn = "write_calculix_gravity_deck";
  validate(m, fn);
  const auto bad = [&](const std::string& why) { return InvalidInput(std::string(fn) + ": " + why); };
  if (deck_file.extension() != ".inp") throw bad("deck file '" + deck_file.string() + "' does not end in .inp");
  CalculixDeck d;
  d.deck_file = deck_file;
  d.job = deck_file.stem().string();
  d.mesh_file = deck_file.parent_path() / (d.job + "_mesh.inp");
  d.region_sets = abaqus_set_names(m);
  const std::string include = "*INCLUDE, INPUT=" + d.mesh_file.filename().string();
  if (d.job.empty() || include.size() > kMaxLine) throw bad("deck name '" + d.job + "' is empty or too long");
  const std::size_t nreg = d.region_sets.size();
  if (options.materials.size() != 1 && options.materials.size() != nreg)
    throw bad(std::to_string(options.materials.size()) + " materials for " + std::to_string(nreg) +
              " regions (give one, or one per region)");
  for (std::size_t i = 0; i < options.materials.size(); ++i) {
    const CalculixMaterial& mat = options.materials[i];
    const std::string which = "material " + std::to_string(i) + ": ";
    if (!(mat.youngs_modulus_mpa > 0) || !std::isfinite(mat.youngs_modulus_mpa))
      throw bad(which + "Young's modulus " + abaqus_real(mat.youngs_modulus_mpa) + " MPa is not > 0");
    if (!(mat.poisson_ratio > -1 && mat.poisson_ratio < 0.5))
      throw bad(which + "Poisson ratio " + abaqus_real(mat.poisson_ratio) + " is outside (-1, 0.5)");
    if (!(mat.density_tonne_per_mm3 > 0) || !std::isfinite(mat.density_tonne_per_mm3))
      throw bad(which + "density " + abaqus_real(mat.density_tonne_per_mm3) + " t/mm^3 is not > 0");
  }
  if (options.fixed_vertices.empty()) throw bad("no fixed vertices (the body would be free: no static solution)");
  std::set<std::int64_t> fixed;
  for (std::int32_t v : options.fixed_vertices) {
    if (v < 0 || static_cast<std::size_t>(v) >= m.vertices_lps_mm.size())
      throw bad("fixed vertex " + std::to_string(v) + " out of range (" + std::to_string(m.vertices_lps_mm.size()) +
                " vertices)");
    fixed.insert(v + 1);
  }
  const Vec3 g = options.gravity_direction_lps;
  const double gn = norm(g);
  if (!(gn > 0) || !std::isfinite(gn)) throw bad("gravity direction has zero or non-finite length");
  if (!(options.gravity_mm_per_s2 >= 0) || !std::isfinite(options.gravity_mm_per_s2))
    throw bad("gravity " + abaqus_real(options.gravity_mm_per_s2) + " mm/s^2 is negative or not finite");

  std::vector<bool> used(nreg, false);
  for (std::int32_t r : m.region) used[r] = true;
  std::string o =
      "** psmesh CalculiX deck: linear static sag under gravity.\n"
      "** Units: mm, tonne, s, N, MPa (N/mm^2); density t/mm^3; gravity mm/s^2. Axes LPS (x = left,\n"
      "** y = posterior, z = superior). Run: ccx -i " +
      d.job + "  (writes " + d.job + ".dat and " + d.job + ".frd)\n";
  o += include + "\n*NSET, NSET=" + d.fixed_set + "\n" + id_lines({fixed.begin(), fixed.end()});
  for (std::size_t r = 0; r < nreg; ++r) {
    if (!used[r]) continue;
    const CalculixMaterial& mat = options.materials[options.materials.size() == 1 ? 0 : r];
    const std::string& set = d.region_sets[r];
    o += "*MATERIAL, NAME=M_" + set + "\n*ELASTIC\n" + abaqus_real(mat.youngs_modulus_mpa) + ", " +
         abaqus_real(mat.poisson_ratio) + "\n*DENSITY\n" + abaqus_real(mat.density_tonne_per_mm3) +
         "\n*SOLID SECTION, ELSET=" + set + ", MATERIAL=M_" + set + "\n";
  }
  o += "*BOUNDARY\n" + d.fixed_set + ", 1, 3\n*STEP\n*STATIC\n*DLOAD\nEALL, GRAV, " +
       abaqus_real(options.gravity_mm_per_s2) + ", " + abaqus_real(g[0] / gn) + ", " + abaqus_real(g[1] / gn) + ", " +
       abaqus_real(g[2] / gn) + "\n";
  o += "*NODE PRINT, NSET=NALL\nU\n*NODE PRINT, NSET=" + d.fixed_set +
       ", TOTALS=YES\nRF\n*NODE FILE\nU\n*EL FILE\nS\n"
       "*END STEP\n";
  write_abaqus_inp(m, d.mesh_file);
  write_atomically(o, deck_file);
  return d;
}

}  // namespace psm
