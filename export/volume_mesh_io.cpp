// VTK / VTU / MSH 2.2 / MSH 4.1 / TetGen / MEDIT writers and the MSH 2.2 / TetGen / MEDIT readers (see
// volume_mesh_io.h), plus the helpers shared with abaqus_inp.cpp (volume_mesh_detail.h).
#include "export/volume_mesh_io.h"

#include "export/atomic_file.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>

#include "export/volume_mesh_detail.h"
#include "pipeline/errors.h"
#include "stages/validate/tet_quality.h"

namespace psm {
namespace volume_io_detail {

void validate(const TetMesh& m, const char* fn) {
  const auto nv = static_cast<std::int64_t>(m.vertices_lps_mm.size());
  for (std::size_t t = 0; t < m.tets.size(); ++t)
    for (std::int32_t v : m.tets[t])
      if (v < 0 || v >= nv)
        throw InvalidInput(std::string(fn) + ": tet " + std::to_string(t) + " has vertex index " + std::to_string(v) +
                           " out of range (" + std::to_string(nv) + " vertices)");
  if (m.region.size() != m.tets.size())
    throw InvalidInput(std::string(fn) + ": " + std::to_string(m.region.size()) + " region entries for " +
                       std::to_string(m.tets.size()) + " tets");
  for (std::int32_t r : m.region)
    if (r < 0) throw InvalidInput(std::string(fn) + ": negative region " + std::to_string(r));
}

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

void write_atomically(const std::string& text, const std::filesystem::path& file) { write_file_atomically(text, file); }

std::string organ_name(const TetMesh& m, std::int32_t r) {
  if (r >= 0 && static_cast<std::size_t>(r) < m.organs.size() && !m.organs[r].empty()) return m.organs[r];
  return "region" + std::to_string(r);
}

std::int32_t region_count(const TetMesh& m) {
  std::int32_t n = static_cast<std::int32_t>(m.organs.size());
  for (std::int32_t r : m.region) n = std::max(n, r + 1);
  return n;
}

std::vector<RegionBoundaryFace> region_boundary_faces(const TetMesh& m) {
  // Outward (counter-clockwise from outside) faces of a positive tet (a, b, c, d), indexed by the opposite corner.
  static constexpr int kFace[4][3] = {{1, 2, 3}, {0, 3, 2}, {0, 1, 3}, {0, 2, 1}};
  struct Entry {
    std::array<std::int32_t, 3> key;
    std::int32_t tet;
    int face;
  };
  std::vector<Entry> all;
  all.reserve(m.tets.size() * 4);
  for (std::size_t t = 0; t < m.tets.size(); ++t)
    for (int f = 0; f < 4; ++f) {
      std::array<std::int32_t, 3> key{m.tets[t][kFace[f][0]], m.tets[t][kFace[f][1]], m.tets[t][kFace[f][2]]};
      std::sort(key.begin(), key.end());
      all.push_back({key, static_cast<std::int32_t>(t), f});
    }
  std::sort(all.begin(), all.end(), [](const Entry& a, const Entry& b) {
    return a.key != b.key ? a.key < b.key : a.tet != b.tet ? a.tet < b.tet : a.face < b.face;
  });
  std::vector<RegionBoundaryFace> out;
  for (std::size_t i = 0; i < all.size();) {
    std::size_t j = i;
    while (j < all.size() && all[j].key == all[i].key) ++j;
    // Interior face: exactly two tets of the same region share it. Otherwise every tet sees a boundary face.
    const bool interior = j - i == 2 && m.region[all[i].tet] == m.region[all[i + 1].tet];
    if (!interior)
      for (std::size_t k = i; k < j; ++k) {
        const auto& t = m.tets[all[k].tet];
        const int* c = kFace[all[k].face];
        out.push_back({all[k].tet, all[k].face, {t[c[0]], t[c[1]], t[c[2]]}});
      }
    i = j;
  }
  std::sort(out.begin(), out.end(), [](const RegionBoundaryFace& a, const RegionBoundaryFace& b) {
    return a.tet != b.tet ? a.tet < b.tet : a.local_face < b.local_face;
  });
  return out;
}

}  // namespace volume_io_detail

namespace {

using volume_io_detail::num;
using volume_io_detail::organ_name;
using volume_io_detail::validate;
using volume_io_detail::write_atomically;

std::ifstream open_in(const std::filesystem::path& file) {
  std::ifstream f(file);
  if (!f) throw InputNotFound("cannot open " + file.string());
  return f;
}

//! Next non-empty, non-comment ('#') line of a TetGen file.
bool next_data_line(std::istream& in, std::istringstream& line) {
  std::string s;
  while (std::getline(in, s)) {
    const auto hash = s.find('#');
    if (hash != std::string::npos) s.erase(hash);
    if (s.find_first_not_of(" \t\r") == std::string::npos) continue;
    line.clear();
    line.str(s);
    return true;
  }
  return false;
}

}  // namespace

void write_vtk(const TetMesh& m, const std::filesystem::path& file) {
  validate(m, "write_vtk");
  const auto q = tet_mesh_quality(m);
  std::string o =
      "# vtk DataFile Version 3.0\npsmesh tetrahedral mesh, coordinates LPS millimetres\nASCII\n"
      "DATASET UNSTRUCTURED_GRID\n";
  o += "POINTS " + std::to_string(m.vertices_lps_mm.size()) + " double\n";
  for (const Vec3& p : m.vertices_lps_mm) o += num(p[0]) + " " + num(p[1]) + " " + num(p[2]) + "\n";
  o += "CELLS " + std::to_string(m.tets.size()) + " " + std::to_string(m.tets.size() * 5) + "\n";
  for (const auto& t : m.tets)
    o += "4 " + std::to_string(t[0]) + " " + std::to_string(t[1]) + " " + std::to_string(t[2]) + " " +
         std::to_string(t[3]) + "\n";
  o += "CELL_TYPES " + std::to_string(m.tets.size()) + "\n";
  for (std::size_t i = 0; i < m.tets.size(); ++i) o += "10\n";
  o += "CELL_DATA " + std::to_string(m.tets.size()) + "\nSCALARS region int 1\nLOOKUP_TABLE default\n";
  for (std::int32_t r : m.region) o += std::to_string(r) + "\n";
  o += "SCALARS min_dihedral_deg double 1\nLOOKUP_TABLE default\n";
  for (const auto& e : q) o += num(e.min_dihedral_deg) + "\n";
  write_atomically(o, file);
}

void write_vtu(const TetMesh& m, const std::filesystem::path& file) {
  validate(m, "write_vtu");
  const auto q = tet_mesh_quality(m);
  const std::string nt = std::to_string(m.tets.size());
  std::string o =
      "<?xml version=\"1.0\"?>\n<!-- psmesh tetrahedral mesh, coordinates LPS millimetres -->\n"
      "<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\">\n<UnstructuredGrid>\n";
  o += "<Piece NumberOfPoints=\"" + std::to_string(m.vertices_lps_mm.size()) + "\" NumberOfCells=\"" + nt + "\">\n";
  o += "<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n";
  for (const Vec3& p : m.vertices_lps_mm) o += num(p[0]) + " " + num(p[1]) + " " + num(p[2]) + "\n";
  o += "</DataArray>\n</Points>\n<Cells>\n<DataArray type=\"Int32\" Name=\"connectivity\" format=\"ascii\">\n";
  for (const auto& t : m.tets)
    o += std::to_string(t[0]) + " " + std::to_string(t[1]) + " " + std::to_string(t[2]) + " " + std::to_string(t[3]) +
         "\n";
  o += "</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n";
  for (std::size_t i = 0; i < m.tets.size(); ++i) o += std::to_string(4 * (i + 1)) + "\n";
  o += "</DataArray>\n<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n";
  for (std::size_t i = 0; i < m.tets.size(); ++i) o += "10\n";
  o += "</DataArray>\n</Cells>\n<CellData Scalars=\"region\">\n<DataArray type=\"Int32\" Name=\"region\" "
       "format=\"ascii\">\n";
  for (std::int32_t r : m.region) o += std::to_string(r) + "\n";
  o += "</DataArray>\n<DataArray type=\"Float64\" Name=\"min_dihedral_deg\" format=\"ascii\">\n";
  for (const auto& e : q) o += num(e.min_dihedral_deg) + "\n";
  o += "</DataArray>\n</CellData>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n";
  write_atomically(o, file);
}

void write_msh22(const TetMesh& m, const std::filesystem::path& file) {
  validate(m, "write_msh22");
  const std::int32_t nreg = volume_io_detail::region_count(m);
  std::string o = "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$PhysicalNames\n" + std::to_string(nreg) + "\n";
  for (std::int32_t r = 0; r < nreg; ++r) o += "3 " + std::to_string(r + 1) + " \"" + organ_name(m, r) + "\"\n";
  o += "$EndPhysicalNames\n$Nodes\n" + std::to_string(m.vertices_lps_mm.size()) + "\n";
  for (std::size_t i = 0; i < m.vertices_lps_mm.size(); ++i) {
    const Vec3& p = m.vertices_lps_mm[i];
    o += std::to_string(i + 1) + " " + num(p[0]) + " " + num(p[1]) + " " + num(p[2]) + "\n";
  }
  o += "$EndNodes\n$Elements\n" + std::to_string(m.tets.size()) + "\n";
  for (std::size_t i = 0; i < m.tets.size(); ++i) {
    const auto& t = m.tets[i];
    const std::string tag = std::to_string(m.region[i] + 1);
    o += std::to_string(i + 1) + " 4 2 " + tag + " " + tag;
    for (std::int32_t v : t) (o += ' ') += std::to_string(v + 1);
    o += "\n";
  }
  o += "$EndElements\n";
  write_atomically(o, file);
}

void write_msh41(const TetMesh& m, const std::filesystem::path& file) {
  validate(m, "write_msh41");
  const std::int32_t nreg = volume_io_detail::region_count(m);
  const std::size_t nv = m.vertices_lps_mm.size(), nt = m.tets.size();
  std::vector<std::vector<std::size_t>> tets_of(static_cast<std::size_t>(nreg));
  for (std::size_t t = 0; t < nt; ++t) tets_of[m.region[t]].push_back(t);
  std::vector<std::int32_t> volumes;  // regions with tets: one volume entity each, tag = region + 1
  for (std::int32_t r = 0; r < nreg; ++r)
    if (!tets_of[r].empty()) volumes.push_back(r);
  // Each node is listed once, on the volume of the lowest region using it; unused nodes on the first volume. Without
  // any tet the nodes go on volume 1, which then has no physical group.
  const bool bare = volumes.empty() && nv > 0;
  const std::int32_t fallback = volumes.empty() ? 0 : volumes.front();
  std::vector<std::int32_t> owner(nv, nreg);
  for (std::size_t t = 0; t < nt; ++t)
    for (std::int32_t v : m.tets[t]) owner[v] = std::min(owner[v], m.region[t]);
  for (auto& o : owner)
    if (o == nreg) o = fallback;
  std::vector<std::vector<std::size_t>> nodes_of(static_cast<std::size_t>(std::max(nreg, 1)));
  for (std::size_t v = 0; v < nv; ++v) nodes_of[owner[v]].push_back(v);

  const auto bbox = [&](const auto& vertex_ids) {
    Vec3 lo{0, 0, 0}, hi{0, 0, 0};
    bool first = true;
    for (std::size_t v : vertex_ids) {
      const Vec3& p = m.vertices_lps_mm[v];
      for (int k = 0; k < 3; ++k) {
        lo[k] = first ? p[k] : std::min(lo[k], p[k]);
        hi[k] = first ? p[k] : std::max(hi[k], p[k]);
      }
      first = false;
    }
    return num(lo[0]) + " " + num(lo[1]) + " " + num(lo[2]) + " " + num(hi[0]) + " " + num(hi[1]) + " " + num(hi[2]);
  };
  std::string o =
      "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$Comments\npsmesh tetrahedral mesh, coordinates LPS "
      "millimetres; volume entity and physical group = region + 1\n$EndComments\n";
  o += "$PhysicalNames\n" + std::to_string(nreg) + "\n";
  for (std::int32_t r = 0; r < nreg; ++r) {
    std::string name = organ_name(m, r);
    std::replace(name.begin(), name.end(), '"', '\'');
    o += "3 " + std::to_string(r + 1) + " \"" + name + "\"\n";
  }
  o += "$EndPhysicalNames\n$Entities\n0 0 0 " + std::to_string(volumes.size() + (bare ? 1 : 0)) + "\n";
  for (std::int32_t r : volumes) {
    std::vector<std::size_t> used;
    for (std::size_t t : tets_of[r])
      for (std::int32_t v : m.tets[t]) used.push_back(static_cast<std::size_t>(v));
    o += std::to_string(r + 1) + " " + bbox(used) + " 1 " + std::to_string(r + 1) + " 0\n";
  }
  if (bare) o += "1 " + bbox(nodes_of[0]) + " 0 0\n";
  std::size_t blocks = 0;
  for (const auto& n : nodes_of) blocks += n.empty() ? 0 : 1;
  o += "$EndEntities\n$Nodes\n" + std::to_string(blocks) + " " + std::to_string(nv) + " " + (nv ? "1 " : "0 ") +
       std::to_string(nv) + "\n";
  for (std::size_t r = 0; r < nodes_of.size(); ++r) {
    if (nodes_of[r].empty()) continue;
    o += "3 " + std::to_string(r + 1) + " 0 " + std::to_string(nodes_of[r].size()) + "\n";
    for (std::size_t v : nodes_of[r]) o += std::to_string(v + 1) + "\n";
    for (std::size_t v : nodes_of[r]) {
      const Vec3& p = m.vertices_lps_mm[v];
      o += num(p[0]) + " " + num(p[1]) + " " + num(p[2]) + "\n";
    }
  }
  // Element tag = tet index + 1 (tags may be unordered across blocks), so files keep the tets' identity.
  o += "$EndNodes\n$Elements\n" + std::to_string(volumes.size()) + " " + std::to_string(nt) + " " + (nt ? "1 " : "0 ") +
       std::to_string(nt) + "\n";
  for (std::int32_t r : volumes) {
    o += "3 " + std::to_string(r + 1) + " 4 " + std::to_string(tets_of[r].size()) + "\n";
    for (std::size_t t : tets_of[r]) {
      o += std::to_string(t + 1);
      for (std::int32_t v : m.tets[t]) (o += ' ') += std::to_string(v + 1);
      o += "\n";
    }
  }
  o += "$EndElements\n";
  write_atomically(o, file);
}

void write_medit(const TetMesh& m, const std::filesystem::path& file) {
  validate(m, "write_medit");
  const auto faces = tet_boundary_faces(m);
  std::string o =
      "MeshVersionFormatted 2\nDimension 3\n"
      "# psmesh tetrahedral mesh, coordinates LPS millimetres\n"
      "# Tetrahedra reference = region + 1; Triangles reference = organ + 1 on an organ's outer boundary, "
      "0 on a contact face between two organs\n";
  for (std::int32_t r = 0; r < volume_io_detail::region_count(m); ++r)
    o += "# reference " + std::to_string(r + 1) + " = " + organ_name(m, r) + "\n";
  o += "Vertices\n" + std::to_string(m.vertices_lps_mm.size()) + "\n";
  for (const Vec3& p : m.vertices_lps_mm) o += num(p[0]) + " " + num(p[1]) + " " + num(p[2]) + " 0\n";
  o += "Tetrahedra\n" + std::to_string(m.tets.size()) + "\n";
  for (std::size_t t = 0; t < m.tets.size(); ++t) {
    for (std::int32_t v : m.tets[t]) o += std::to_string(v + 1) + " ";
    o += std::to_string(m.region[t] + 1) + "\n";
  }
  o += "Triangles\n" + std::to_string(faces.size()) + "\n";
  for (const auto& f : faces) {
    for (std::int32_t v : f.vertices) o += std::to_string(v + 1) + " ";
    o += std::to_string(f.other_organ < 0 ? f.organ + 1 : 0) + "\n";
  }
  o += "End\n";
  write_atomically(o, file);
}

void write_tetgen(const TetMesh& m, const std::filesystem::path& base) {
  validate(m, "write_tetgen");
  // The comment goes last: Bullet's CreateFromTetGenData (and other line-counting readers) take the first line as the
  // header and the next n lines as the points, without skipping comments.
  std::string node = std::to_string(m.vertices_lps_mm.size()) + " 3 0 0\n";
  for (std::size_t i = 0; i < m.vertices_lps_mm.size(); ++i) {
    const Vec3& p = m.vertices_lps_mm[i];
    node += std::to_string(i) + " " + num(p[0]) + " " + num(p[1]) + " " + num(p[2]) + "\n";
  }
  node += "# psmesh tetrahedral mesh, coordinates LPS millimetres\n";
  std::string ele = std::to_string(m.tets.size()) + " 4 1\n";
  for (std::size_t i = 0; i < m.tets.size(); ++i) {
    const auto& t = m.tets[i];
    ele += std::to_string(i) + " " + std::to_string(t[0]) + " " + std::to_string(t[1]) + " " + std::to_string(t[2]) +
           " " + std::to_string(t[3]) + " " + std::to_string(m.region[i]) + "\n";
  }
  const auto faces = tet_boundary_faces(m);
  std::string face = std::to_string(faces.size()) + " 1\n";
  for (std::size_t i = 0; i < faces.size(); ++i) {
    const auto& f = faces[i];
    face += std::to_string(i) + " " + std::to_string(f.vertices[0]) + " " + std::to_string(f.vertices[1]) + " " +
            std::to_string(f.vertices[2]) + " " + std::to_string(f.other_organ < 0 ? f.organ + 1 : 0) + "\n";
  }
  write_atomically(node, base.string() + ".node");
  write_atomically(ele, base.string() + ".ele");
  write_atomically(face, base.string() + ".face");
}

TetMesh read_msh22(const std::filesystem::path& file) {
  std::ifstream f = open_in(file);
  const auto bad = [&](const std::string& why) { return IoError(file.string() + ": " + why); };
  TetMesh m;
  std::map<long, std::int32_t> node_index;
  std::map<int, std::string> names;
  std::string tok;
  bool saw_format = false;
  while (f >> tok) {
    if (tok == "$MeshFormat") {
      std::string version;
      int type = -1, size = 0;
      if (!(f >> version >> type >> size) || version.rfind("2.", 0) != 0 || type != 0)
        throw bad("not an ASCII MSH 2.x file");
      saw_format = true;
    } else if (tok == "$PhysicalNames") {
      std::size_t n = 0;
      if (!(f >> n)) throw bad("bad $PhysicalNames");
      for (std::size_t i = 0; i < n; ++i) {
        int dim = 0, tag = 0;
        std::string name;
        if (!(f >> dim >> tag) || !std::getline(f, name)) throw bad("truncated $PhysicalNames");
        const auto a = name.find('"'), b = name.rfind('"');
        if (a != std::string::npos && b > a) name = name.substr(a + 1, b - a - 1);
        if (dim == 3) names[tag] = name;
      }
    } else if (tok == "$Nodes") {
      std::size_t n = 0;
      if (!(f >> n)) throw bad("bad $Nodes");
      for (std::size_t i = 0; i < n; ++i) {
        long id = 0;
        Vec3 p{};
        if (!(f >> id >> p[0] >> p[1] >> p[2])) throw bad("truncated $Nodes");
        node_index[id] = static_cast<std::int32_t>(m.vertices_lps_mm.size());
        m.vertices_lps_mm.push_back(p);
      }
    } else if (tok == "$Elements") {
      std::size_t n = 0;
      if (!(f >> n)) throw bad("bad $Elements");
      std::string line;
      std::getline(f, line);
      for (std::size_t i = 0; i < n; ++i) {
        if (!std::getline(f, line)) throw bad("truncated $Elements");
        std::istringstream ls(line);
        long id = 0;
        int type = 0, ntags = 0;
        if (!(ls >> id >> type >> ntags)) throw bad("bad element line: " + line);
        std::vector<long> tags(static_cast<std::size_t>(ntags));
        for (long& t : tags)
          if (!(ls >> t)) throw bad("bad element tags: " + line);
        if (type != 4) continue;
        std::array<std::int32_t, 4> tet{};
        for (auto& v : tet) {
          long nid = 0;
          if (!(ls >> nid) || !node_index.count(nid)) throw bad("bad tetrahedron nodes: " + line);
          v = node_index[nid];
        }
        m.tets.push_back(tet);
        m.region.push_back(tags.empty() ? 0 : static_cast<std::int32_t>(tags[0] - 1));
      }
    }
  }
  if (!saw_format) throw bad("no $MeshFormat section");
  for (const auto& [tag, name] : names) {
    if (tag < 1) continue;
    if (m.organs.size() < static_cast<std::size_t>(tag)) m.organs.resize(static_cast<std::size_t>(tag));
    m.organs[static_cast<std::size_t>(tag - 1)] = name;
  }
  return m;
}

TetMesh read_tetgen(const std::filesystem::path& base) {
  const std::filesystem::path node_file = base.string() + ".node", ele_file = base.string() + ".ele";
  std::ifstream nf = open_in(node_file), ef = open_in(ele_file);
  TetMesh m;
  std::istringstream line;
  std::size_t n = 0;
  int dim = 0, nattr = 0, nmark = 0;
  if (!next_data_line(nf, line) || !(line >> n >> dim) || dim != 3) throw IoError(node_file.string() + ": bad header");
  line >> nattr >> nmark;
  long first = 0;
  for (std::size_t i = 0; i < n; ++i) {
    long id = 0;
    Vec3 p{};
    if (!next_data_line(nf, line) || !(line >> id >> p[0] >> p[1] >> p[2]))
      throw IoError(node_file.string() + ": truncated at point " + std::to_string(i));
    if (i == 0) first = id;
    m.vertices_lps_mm.push_back(p);
  }
  std::size_t nt = 0;
  int corners = 0, tattr = 0;
  if (!next_data_line(ef, line) || !(line >> nt >> corners) || corners < 4)
    throw IoError(ele_file.string() + ": bad header");
  line >> tattr;
  for (std::size_t i = 0; i < nt; ++i) {
    long id = 0;
    std::array<std::int32_t, 4> t{};
    if (!next_data_line(ef, line) || !(line >> id))
      throw IoError(ele_file.string() + ": truncated at tet " + std::to_string(i));
    for (auto& v : t) {
      long x = 0;
      if (!(line >> x) || x - first < 0 || x - first >= static_cast<long>(n))
        throw IoError(ele_file.string() + ": bad vertex index in tet " + std::to_string(i));
      v = static_cast<std::int32_t>(x - first);
    }
    for (int c = 4; c < corners; ++c) {
      long skip = 0;
      line >> skip;
    }
    double attr = 0;
    if (tattr > 0) line >> attr;
    m.tets.push_back(t);
    m.region.push_back(static_cast<std::int32_t>(attr));
  }
  return m;
}

TetMesh read_medit(const std::filesystem::path& file) {
  std::ifstream f = open_in(file);
  const auto bad = [&](const std::string& why) { return IoError(file.string() + ": " + why); };
  // Whitespace-separated tokens with '#' comments removed.
  std::string line;
  std::istringstream ls;
  const auto next = [&](std::string& tok) {
    while (!(ls >> tok)) {
      if (!std::getline(f, line)) return false;
      const auto hash = line.find('#');
      if (hash != std::string::npos) line.erase(hash);
      ls.clear();
      ls.str(line);
    }
    return true;
  };
  const auto integer = [&](const char* what) {
    std::string tok;
    long long v = 0;
    std::size_t used = 0;
    if (!next(tok)) throw bad(std::string("truncated ") + what);
    try {
      v = std::stoll(tok, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != tok.size()) throw bad(std::string("expected an integer in ") + what + ", got '" + tok + "'");
    return v;
  };
  const auto real = [&](const char* what) {
    std::string tok;
    if (!next(tok)) throw bad(std::string("truncated ") + what);
    char* end = nullptr;
    const double v = std::strtod(tok.c_str(), &end);
    if (end != tok.c_str() + tok.size()) throw bad(std::string("expected a number in ") + what + ", got '" + tok + "'");
    return v;
  };
  // Sections skipped: keyword -> integers per entry (beyond the dimension-sized ones).
  static const std::map<std::string, int> kSkip = {
      {"Edges", 3},         {"Triangles", 4},         {"Quadrilaterals", 5},   {"Hexahedra", 9},        {"Hexaedra", 9},
      {"Prisms", 7},        {"Pyramids", 6},          {"Corners", 1},          {"RequiredVertices", 1}, {"Ridges", 1},
      {"RequiredEdges", 1}, {"RequiredTriangles", 1}, {"NormalAtVertices", 2}, {"TangentAtVertices", 2}};
  TetMesh m;
  int dim = 0;
  bool saw_version = false;
  std::string key;
  while (next(key)) {
    if (key == "End") break;
    if (key == "MeshVersionFormatted") {
      const long long v = integer("MeshVersionFormatted");
      if (v < 0 || v > 4) throw bad("unsupported MeshVersionFormatted " + std::to_string(v));
      saw_version = true;
    } else if (key == "Dimension") {
      dim = static_cast<int>(integer("Dimension"));
      if (dim != 3) throw bad("Dimension " + std::to_string(dim) + " (only 3 is supported)");
    } else if (key == "Vertices") {
      if (dim != 3) throw bad("Vertices before Dimension 3");
      const long long n = integer("Vertices");
      if (n < 0) throw bad("negative vertex count");
      for (long long i = 0; i < n; ++i) {
        Vec3 p{real("Vertices"), real("Vertices"), real("Vertices")};
        integer("Vertices");  // reference
        m.vertices_lps_mm.push_back(p);
      }
    } else if (key == "Tetrahedra") {
      const long long n = integer("Tetrahedra");
      if (n < 0) throw bad("negative tetrahedron count");
      for (long long i = 0; i < n; ++i) {
        std::array<std::int32_t, 4> t{};
        for (auto& v : t) {
          const long long x = integer("Tetrahedra");
          if (x < 1 || x > static_cast<long long>(m.vertices_lps_mm.size()))
            throw bad("tetrahedron " + std::to_string(i + 1) + " has vertex " + std::to_string(x) + " out of range (" +
                      std::to_string(m.vertices_lps_mm.size()) + " vertices)");
          v = static_cast<std::int32_t>(x - 1);
        }
        const long long ref = integer("Tetrahedra");
        m.tets.push_back(t);
        m.region.push_back(ref > 0 ? static_cast<std::int32_t>(ref - 1) : 0);
      }
    } else if (key == "Normals" || key == "Tangents") {
      const long long n = integer(key.c_str());
      for (long long i = 0; i < n * dim; ++i) real(key.c_str());
    } else if (auto it = kSkip.find(key); it != kSkip.end()) {
      const long long n = integer(key.c_str());
      if (n < 0) throw bad("negative count in " + key);
      for (long long i = 0; i < n * it->second; ++i) real(key.c_str());
    } else {
      throw bad("unknown MEDIT keyword '" + key + "'");
    }
  }
  if (!saw_version) throw bad("no MeshVersionFormatted line (not a MEDIT .mesh file)");
  return m;
}

}  // namespace psm
