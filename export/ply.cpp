// Binary little-endian PLY writer/reader for SurfaceMesh + per-vertex labels (see ply.h).
#include "export/ply.h"

#include <cstring>
#include <fstream>
#include <sstream>

#include "export/atomic_file.h"
#include "export/binary_append.h"
#include "pipeline/errors.h"

namespace psm {
namespace {

template <class T>
T get(const std::string& data, std::size_t& at, const std::filesystem::path& file) {
  if (at + sizeof(T) > data.size()) throw IoError(file.string() + ": PLY body is truncated");
  T v;
  std::memcpy(&v, data.data() + at, sizeof(T));
  at += sizeof(T);
  return v;
}

}  // namespace

void write_ply(const PlyMesh& ply, const std::filesystem::path& file) {
  const SurfaceMesh& m = ply.mesh;
  const auto nv = m.vertices_lps_mm.size();
  if (!ply.vertex_labels.empty() && ply.vertex_labels.size() != nv)
    throw InvalidInput("write_ply: " + std::to_string(ply.vertex_labels.size()) + " labels for " +
                       std::to_string(nv) + " vertices");
  for (const auto& t : m.triangles)
    for (std::int32_t v : t)
      if (v < 0 || static_cast<std::size_t>(v) >= nv)
        throw InvalidInput("write_ply: triangle index " + std::to_string(v) + " out of range (" +
                           std::to_string(nv) + " vertices)");
  std::ostringstream h;
  h << "ply\nformat binary_little_endian 1.0\ncomment psmesh: coordinates are LPS millimetres (DICOM patient frame)\n";
  if (!m.organ.empty()) h << "comment organ " << m.organ << "\n";
  if (!ply.label_legend.empty()) h << "comment " << ply.label_legend << "\n";
  h << "element vertex " << nv << "\nproperty double x\nproperty double y\nproperty double z\n";
  if (!ply.vertex_labels.empty()) h << "property uchar label\n";
  h << "element face " << m.triangles.size() << "\nproperty list uchar int vertex_indices\nend_header\n";
  std::string out = h.str();
  out.reserve(out.size() + nv * 25 + m.triangles.size() * 13);
  for (std::size_t i = 0; i < nv; ++i) {
    for (int a = 0; a < 3; ++a) append_binary<double>(out, m.vertices_lps_mm[i][a]);
    if (!ply.vertex_labels.empty()) append_binary<std::uint8_t>(out, ply.vertex_labels[i]);
  }
  for (const auto& t : m.triangles) {
    append_binary<std::uint8_t>(out, 3);
    for (std::int32_t v : t) append_binary<std::int32_t>(out, v);
  }
  write_file_atomically(out, file);
}

PlyMesh read_ply(const std::filesystem::path& file) {
  std::ifstream f(file, std::ios::binary);
  if (!f) throw InputNotFound("cannot open " + file.string());
  std::string data((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  const auto end = data.find("end_header\n");
  if (data.rfind("ply\n", 0) != 0 || end == std::string::npos) throw IoError(file.string() + ": not a PLY file");
  std::istringstream header(data.substr(0, end));
  std::string line, element;
  std::size_t nv = 0, nf = 0;
  bool has_label = false, float_xyz = false, binary_le = false;
  PlyMesh ply;
  while (std::getline(header, line)) {
    std::istringstream w(line);
    std::string word;
    w >> word;
    if (word == "format") {
      std::string fmt;
      w >> fmt;
      binary_le = fmt == "binary_little_endian";
    } else if (word == "comment") {
      std::string rest;
      std::getline(w, rest);
      if (rest.rfind(" organ ", 0) == 0) ply.mesh.organ = rest.substr(7);
      if (rest.rfind(" label", 0) == 0) ply.label_legend = rest.substr(1);
    } else if (word == "element") {
      std::size_t count = 0;
      w >> element >> count;
      (element == "vertex" ? nv : nf) = count;
    } else if (word == "property" && element == "vertex") {
      std::string type, name;
      w >> type >> name;
      if (name == "label") has_label = true;
      else if (name == "x") float_xyz = type == "float";
    }
  }
  if (!binary_le) throw IoError(file.string() + ": only binary little-endian PLY is read");
  std::size_t at = end + 11;
  ply.mesh.vertices_lps_mm.resize(nv);
  if (has_label) ply.vertex_labels.resize(nv);
  for (std::size_t i = 0; i < nv; ++i) {
    for (int a = 0; a < 3; ++a)
      ply.mesh.vertices_lps_mm[i][a] = float_xyz ? get<float>(data, at, file) : get<double>(data, at, file);
    if (has_label) ply.vertex_labels[i] = get<std::uint8_t>(data, at, file);
  }
  ply.mesh.triangles.resize(nf);
  for (std::size_t t = 0; t < nf; ++t) {
    if (get<std::uint8_t>(data, at, file) != 3) throw IoError(file.string() + ": face " + std::to_string(t) +
                                                              " is not a triangle");
    for (int c = 0; c < 3; ++c) ply.mesh.triangles[t][c] = get<std::int32_t>(data, at, file);
  }
  return ply;
}

}  // namespace psm
