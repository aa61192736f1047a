// VTK / VTU / MSH 2.2 / TetGen writers and the MSH 2.2 / TetGen readers (see volume_mesh_io.h).
#include "export/volume_mesh_io.h"

#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>

#include "pipeline/errors.h"
#include "stages/validate/tet_quality.h"

namespace psm {
namespace {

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

void write_atomically(const std::string& text, const std::filesystem::path& file) {
  const std::filesystem::path tmp = file.string() + ".tmp";
  {
    std::ofstream f(tmp, std::ios::binary);
    f.write(text.data(), static_cast<std::streamsize>(text.size()));
    f.close();
    if (!f) throw OutputError("cannot write " + tmp.string());
  }
  std::error_code ec;
  std::filesystem::rename(tmp, file, ec);
  if (ec) throw OutputError("cannot rename " + tmp.string() + " to " + file.string() + ": " + ec.message());
}

std::string organ_name(const TetMesh& m, std::int32_t r) {
  if (r >= 0 && static_cast<std::size_t>(r) < m.organs.size() && !m.organs[r].empty()) return m.organs[r];
  return "region" + std::to_string(r);
}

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
  std::string o = "# vtk DataFile Version 3.0\npsmesh tetrahedral mesh, coordinates LPS millimetres\nASCII\n"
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
  std::string o = "<?xml version=\"1.0\"?>\n<!-- psmesh tetrahedral mesh, coordinates LPS millimetres -->\n"
                  "<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\">\n<UnstructuredGrid>\n";
  o += "<Piece NumberOfPoints=\"" + std::to_string(m.vertices_lps_mm.size()) + "\" NumberOfCells=\"" + nt + "\">\n";
  o += "<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n";
  for (const Vec3& p : m.vertices_lps_mm) o += num(p[0]) + " " + num(p[1]) + " " + num(p[2]) + "\n";
  o += "</DataArray>\n</Points>\n<Cells>\n<DataArray type=\"Int32\" Name=\"connectivity\" format=\"ascii\">\n";
  for (const auto& t : m.tets)
    o += std::to_string(t[0]) + " " + std::to_string(t[1]) + " " + std::to_string(t[2]) + " " + std::to_string(t[3]) + "\n";
  o += "</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n";
  for (std::size_t i = 0; i < m.tets.size(); ++i) o += std::to_string(4 * (i + 1)) + "\n";
  o += "</DataArray>\n<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n";
  for (std::size_t i = 0; i < m.tets.size(); ++i) o += "10\n";
  o += "</DataArray>\n</Cells>\n<CellData Scalars=\"region\">\n<DataArray type=\"Int32\" Name=\"region\" format=\"ascii\">\n";
  for (std::int32_t r : m.region) o += std::to_string(r) + "\n";
  o += "</DataArray>\n<DataArray type=\"Float64\" Name=\"min_dihedral_deg\" format=\"ascii\">\n";
  for (const auto& e : q) o += num(e.min_dihedral_deg) + "\n";
  o += "</DataArray>\n</CellData>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n";
  write_atomically(o, file);
}

void write_msh22(const TetMesh& m, const std::filesystem::path& file) {
  validate(m, "write_msh22");
  std::int32_t nreg = static_cast<std::int32_t>(m.organs.size());
  for (std::int32_t r : m.region) nreg = std::max(nreg, r + 1);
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
    for (std::int32_t v : t) o += " " + std::to_string(v + 1);
    o += "\n";
  }
  o += "$EndElements\n";
  write_atomically(o, file);
}

void write_tetgen(const TetMesh& m, const std::filesystem::path& base) {
  validate(m, "write_tetgen");
  std::string node = "# psmesh tetrahedral mesh, coordinates LPS millimetres\n" +
                     std::to_string(m.vertices_lps_mm.size()) + " 3 0 0\n";
  for (std::size_t i = 0; i < m.vertices_lps_mm.size(); ++i) {
    const Vec3& p = m.vertices_lps_mm[i];
    node += std::to_string(i) + " " + num(p[0]) + " " + num(p[1]) + " " + num(p[2]) + "\n";
  }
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
  if (!next_data_line(ef, line) || !(line >> nt >> corners) || corners < 4) throw IoError(ele_file.string() + ": bad header");
  line >> tattr;
  for (std::size_t i = 0; i < nt; ++i) {
    long id = 0;
    std::array<std::int32_t, 4> t{};
    if (!next_data_line(ef, line) || !(line >> id)) throw IoError(ele_file.string() + ": truncated at tet " + std::to_string(i));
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

}  // namespace psm
