// OBJ / binary STL / binary PLY surface writers with an LPS or RAS frame, and the Slicer-style frame reader
// (see surface_io.h).
#include "export/surface_io.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "export/atomic_file.h"
#include "export/binary_append.h"
#include "pipeline/errors.h"
#include "psmesh/version.h"

namespace psm {
namespace {

void validate(const SurfaceMesh& m, const char* fn) {
  const auto nv = static_cast<std::int64_t>(m.vertices_lps_mm.size());
  for (std::size_t i = 0; i < m.vertices_lps_mm.size(); ++i)
    if (!all_finite(m.vertices_lps_mm[i]))
      throw InvalidInput(std::string(fn) + ": vertex " + std::to_string(i) + " of '" + m.organ + "' is not finite");
  for (std::size_t t = 0; t < m.triangles.size(); ++t)
    for (std::int32_t v : m.triangles[t])
      if (v < 0 || v >= nv)
        throw InvalidInput(std::string(fn) + ": triangle " + std::to_string(t) + " of '" + m.organ +
                           "' has vertex index " + std::to_string(v) + " out of range (" + std::to_string(nv) +
                           " vertices)");
}

std::string text_9g(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.9g", v);
  return b;
}

Vec3 unit(const Vec3& v) {
  const double n = norm(v);
  return n > 0 ? Vec3{v[0] / n, v[1] / n, v[2] / n} : Vec3{0, 0, 0};
}

Vec3 face_cross(const SurfaceMesh& m, const std::array<std::int32_t, 3>& t) {
  const auto& X = m.vertices_lps_mm;
  return cross(X[t[1]] - X[t[0]], X[t[2]] - X[t[0]]);
}

//! Unit area-weighted vertex normals in LPS (sum of face cross products, which weight by twice the area).
std::vector<Vec3> vertex_normals_lps(const SurfaceMesh& m) {
  std::vector<Vec3> n(m.vertices_lps_mm.size(), Vec3{0, 0, 0});
  for (const auto& t : m.triangles) {
    const Vec3 c = face_cross(m, t);
    for (std::int32_t v : t) n[v] = n[v] + c;
  }
  for (Vec3& v : n) v = unit(v);
  return n;
}

std::string organ_or_unnamed(const SurfaceMesh& m) { return m.organ.empty() ? "unnamed" : m.organ; }

//! Organ name safe for one-line headers: control characters replaced by '_'.
std::string one_line(const std::string& s) {
  std::string r = s;
  for (char& c : r)
    if (std::iscntrl(static_cast<unsigned char>(c))) c = '_';
  return r;
}

//! Slicer's vtkMRMLModelStorageNode::GetCoordinateSystemFromFileHeader: "SPACE=RAS" anywhere wins, then "SPACE=LPS".
std::optional<SurfaceFrame> frame_in(const std::string& text) {
  if (text.find("SPACE=RAS") != std::string::npos) return SurfaceFrame::RAS;
  if (text.find("SPACE=LPS") != std::string::npos) return SurfaceFrame::LPS;
  return std::nullopt;
}

std::string lower_extension(const std::filesystem::path& p) {
  std::string e = p.extension().string();
  for (char& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return e;
}

}  // namespace

const char* surface_frame_name(SurfaceFrame frame) { return frame == SurfaceFrame::RAS ? "RAS" : "LPS"; }

void write_obj(const SurfaceMesh& m, const std::filesystem::path& file, const SurfaceWriteOptions& options) {
  validate(m, "write_obj");
  const SurfaceFrame fr = options.frame;
  const std::string organ = one_line(organ_or_unnamed(m));
  std::string o = std::string("# psmesh ") + PSMESH_VERSION + " output. SPACE=" + surface_frame_name(fr) + "\n";
  o += std::string("# units: millimetres; frame: ") +
       (fr == SurfaceFrame::RAS ? "RAS (x = right, y = anterior, z = superior)"
                                : "LPS (x = left, y = posterior, z = superior), DICOM patient frame") +
       "\n# faces counter-clockwise seen from outside\n# organ: " + organ + "\no " + organ + "\n";
  o.reserve(o.size() + m.vertices_lps_mm.size() * (options.vertex_normals ? 80 : 40) + m.triangles.size() * 30);
  for (const Vec3& p : m.vertices_lps_mm) {
    const Vec3 q = lps_to_frame(p, fr);
    o += "v " + text_9g(q[0]) + " " + text_9g(q[1]) + " " + text_9g(q[2]) + "\n";
  }
  if (options.vertex_normals)
    for (const Vec3& n : vertex_normals_lps(m)) {
      const Vec3 q = lps_to_frame(n, fr);
      o += "vn " + text_9g(q[0]) + " " + text_9g(q[1]) + " " + text_9g(q[2]) + "\n";
    }
  for (const auto& t : m.triangles) {
    o += "f";
    for (std::int32_t v : t) {
      const std::string i = std::to_string(v + 1);
      o += " " + (options.vertex_normals ? i + "//" + i : i);
    }
    o += "\n";
  }
  write_file_atomically(o, file);
}

void write_stl_binary(const SurfaceMesh& m, const std::filesystem::path& file, const SurfaceWriteOptions& options) {
  validate(m, "write_stl_binary");
  if (m.triangles.size() > 0xffffffffu)
    throw InvalidInput("write_stl_binary: " + std::to_string(m.triangles.size()) + " triangles exceed the STL limit");
  const SurfaceFrame fr = options.frame;
  std::string header = std::string("psmesh ") + PSMESH_VERSION + " output. SPACE=" + surface_frame_name(fr) +
                       " units=mm organ=" + one_line(organ_or_unnamed(m));
  header.resize(80, ' ');
  std::string o = header;
  o.reserve(84 + m.triangles.size() * 50);
  append_binary<std::uint32_t>(o, static_cast<std::uint32_t>(m.triangles.size()));
  for (const auto& t : m.triangles) {
    const Vec3 n = lps_to_frame(unit(face_cross(m, t)), fr);
    for (int a = 0; a < 3; ++a) append_binary<float>(o, static_cast<float>(n[a]));
    for (std::int32_t v : t) {
      const Vec3 q = lps_to_frame(m.vertices_lps_mm[v], fr);
      for (int a = 0; a < 3; ++a) append_binary<float>(o, static_cast<float>(q[a]));
    }
    append_binary<std::uint16_t>(o, 0);
  }
  write_file_atomically(o, file);
}

void write_surface_ply(const SurfaceMesh& m, const std::filesystem::path& file, const SurfaceWriteOptions& options) {
  validate(m, "write_surface_ply");
  const SurfaceFrame fr = options.frame;
  std::string o = std::string("ply\nformat binary_little_endian 1.0\ncomment SPACE=") + surface_frame_name(fr) +
                  "\ncomment psmesh " + PSMESH_VERSION + " output, coordinates in millimetres\ncomment organ " +
                  one_line(organ_or_unnamed(m)) + "\nelement vertex " + std::to_string(m.vertices_lps_mm.size()) +
                  "\nproperty float x\nproperty float y\nproperty float z\n";
  if (options.vertex_normals) o += "property float nx\nproperty float ny\nproperty float nz\n";
  o += "element face " + std::to_string(m.triangles.size()) + "\nproperty list uchar int vertex_indices\nend_header\n";
  const std::vector<Vec3> normals = options.vertex_normals ? vertex_normals_lps(m) : std::vector<Vec3>{};
  for (std::size_t i = 0; i < m.vertices_lps_mm.size(); ++i) {
    const Vec3 q = lps_to_frame(m.vertices_lps_mm[i], fr);
    for (int a = 0; a < 3; ++a) append_binary<float>(o, static_cast<float>(q[a]));
    if (options.vertex_normals) {
      const Vec3 n = lps_to_frame(normals[i], fr);
      for (int a = 0; a < 3; ++a) append_binary<float>(o, static_cast<float>(n[a]));
    }
  }
  for (const auto& t : m.triangles) {
    append_binary<std::uint8_t>(o, 3);
    for (std::int32_t v : t) append_binary<std::int32_t>(o, v);
  }
  write_file_atomically(o, file);
}

std::optional<SurfaceFrame> read_surface_frame(const std::filesystem::path& file) {
  std::ifstream f(file, std::ios::binary);
  if (!f) throw InputNotFound("read_surface_frame: cannot open " + file.string());
  const std::string ext = lower_extension(file);
  std::string line;
  if (ext == ".obj") {
    // The leading comment lines (blank lines allowed) together, as vtkOBJReader collects them.
    std::string comments;
    while (std::getline(f, line)) {
      const auto first = line.find_first_not_of(" \t\r");
      if (first == std::string::npos) continue;
      if (line[first] != '#') break;
      comments += line + "\n";
    }
    return frame_in(comments);
  }
  if (ext == ".stl") {
    char head[80] = {};
    f.read(head, sizeof head);
    std::string h(head, static_cast<std::size_t>(f.gcount()));
    if (h.rfind("solid", 0) == 0) h = h.substr(0, h.find('\n'));  // ASCII STL: the solid line
    return frame_in(h);
  }
  if (ext == ".ply") {
    while (std::getline(f, line) && line.rfind("end_header", 0) != 0)
      if (line.rfind("comment", 0) == 0)
        if (auto fr = frame_in(line)) return fr;
    return std::nullopt;
  }
  return std::nullopt;
}

}  // namespace psm
