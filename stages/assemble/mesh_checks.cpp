// Surface validation; see mesh_checks.h.
#include "stages/assemble/mesh_checks.h"

#include <CGAL/Bbox_3.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/box_intersection_d.h>
#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <CGAL/Surface_mesh.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "pipeline/errors.h"
#include "stages/segment/rasterize.h"
#include "stages/validate/surface_validation.h"

namespace psm {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using CMesh = CGAL::Surface_mesh<K::Point_3>;

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t i = std::min(v.size() - 1, static_cast<std::size_t>(std::floor(q * static_cast<double>(v.size() - 1) + 0.5)));
  return v[i];
}

Vec3 face_normal(const std::vector<Vec3>& p, const std::array<std::int32_t, 3>& t) {
  const Vec3 n = cross(p[static_cast<std::size_t>(t[1])] - p[static_cast<std::size_t>(t[0])],
                       p[static_cast<std::size_t>(t[2])] - p[static_cast<std::size_t>(t[0])]);
  const double l = norm(n);
  return l > 0 ? (1.0 / l) * n : Vec3{0, 0, 0};
}

}  // namespace


bool self_intersects(const std::vector<Vec3>& positions, const std::vector<std::array<std::int32_t, 3>>& triangles) {
  CMesh m;
  for (const Vec3& p : positions) m.add_vertex(K::Point_3(p[0], p[1], p[2]));
  for (const auto& t : triangles)
    if (m.add_face(CMesh::Vertex_index(static_cast<std::uint32_t>(t[0])), CMesh::Vertex_index(static_cast<std::uint32_t>(t[1])),
                   CMesh::Vertex_index(static_cast<std::uint32_t>(t[2]))) == CMesh::null_face())
      throw TopologyError("self_intersects: faces do not form a manifold surface");
  return CGAL::Polygon_mesh_processing::does_self_intersect(m);
}

std::vector<double> face_edge_lengths_mm(const std::vector<Vec3>& positions,
                                         const std::vector<std::array<std::int32_t, 3>>& triangles,
                                         const std::vector<std::uint8_t>& only) {
  std::vector<double> e;
  for (const auto& t : triangles)
    for (int k = 0; k < 3; ++k) {
      const auto a = static_cast<std::size_t>(t[k]), b = static_cast<std::size_t>(t[(k + 1) % 3]);
      if (only.empty() || only[a] || only[b]) e.push_back(norm(positions[a] - positions[b]));
    }
  return e;
}

double median_or(std::vector<double> values, double none) {
  if (values.empty()) return none;
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2), values.end());
  return values[values.size() / 2];
}

struct MovedFaceCheck::State {
  std::vector<std::array<std::int32_t, 3>> triangles;
  double margin_mm = 0.0;
  CMesh mesh;
  std::vector<std::size_t> touched, range;
  std::vector<std::int32_t> moved_vertices;
  std::vector<Vec3> base;  //!< the moved vertices' positions at the last collection
  int rebases = 0;

  //! Collects the candidate faces at `positions`: the moved faces, and every face whose box meets a moved face's box
  //! grown by the margin (closed boxes: touching counts).
  void rebase(const std::vector<Vec3>& positions) {
    using Box = CGAL::Box_intersection_d::Box_with_info_d<double, 3, std::size_t>;
    auto box = [&](std::size_t f, double grow) {
      CGAL::Bbox_3 b;
      for (std::int32_t v : triangles[f]) {
        const Vec3& p = positions[static_cast<std::size_t>(v)];
        b += CGAL::Bbox_3(p[0] - grow, p[1] - grow, p[2] - grow, p[0] + grow, p[1] + grow, p[2] + grow);
      }
      return Box(b, f);
    };
    std::vector<Box> all, near;
    for (std::size_t f = 0; f < triangles.size(); ++f) all.push_back(box(f, 0.0));
    for (std::size_t f : touched) near.push_back(box(f, margin_mm));
    std::vector<std::uint8_t> in(triangles.size(), 0);
    for (std::size_t f : touched) in[f] = 1;
    CGAL::box_intersection_d(near.begin(), near.end(), all.begin(), all.end(),
                             [&](const Box&, const Box& other) { in[other.info()] = 1; });
    range.clear();
    for (std::size_t f = 0; f < triangles.size(); ++f)
      if (in[f]) range.push_back(f);
    base.clear();
    for (std::int32_t v : moved_vertices) base.push_back(positions[static_cast<std::size_t>(v)]);
    ++rebases;
  }
};

MovedFaceCheck::MovedFaceCheck(const std::vector<std::array<std::int32_t, 3>>& triangles,
                               const std::vector<std::uint8_t>& moved, double margin_mm)
    : s_(std::make_shared<State>()) {
  if (!(margin_mm >= 0.0)) throw InvalidInput("MovedFaceCheck: margin_mm must be >= 0");
  State& s = *s_;
  s.triangles = triangles;
  s.margin_mm = margin_mm;
  for (std::size_t v = 0; v < moved.size(); ++v) s.mesh.add_vertex(K::Point_3(0, 0, 0));
  for (std::size_t f = 0; f < triangles.size(); ++f) {
    const auto& t = triangles[f];
    for (std::int32_t v : t)
      if (v < 0 || static_cast<std::size_t>(v) >= moved.size()) throw InvalidInput("MovedFaceCheck: index out of range");
    if (s.mesh.add_face(CMesh::Vertex_index(static_cast<std::uint32_t>(t[0])),
                        CMesh::Vertex_index(static_cast<std::uint32_t>(t[1])),
                        CMesh::Vertex_index(static_cast<std::uint32_t>(t[2]))) == CMesh::null_face())
      throw TopologyError("MovedFaceCheck: faces do not form a manifold surface");
    if (moved[static_cast<std::size_t>(t[0])] || moved[static_cast<std::size_t>(t[1])] ||
        moved[static_cast<std::size_t>(t[2])])
      s.touched.push_back(f);
  }
  for (std::size_t v = 0; v < moved.size(); ++v)
    if (moved[v]) s.moved_vertices.push_back(static_cast<std::int32_t>(v));
}

int MovedFaceCheck::rebases() const { return s_->rebases; }
std::size_t MovedFaceCheck::candidates() const { return s_->range.size(); }

bool MovedFaceCheck::intersects(const std::vector<Vec3>& positions) {
  State& s = *s_;
  if (positions.size() != s.mesh.number_of_vertices())
    throw InvalidInput("MovedFaceCheck: " + std::to_string(positions.size()) + " positions for " +
                       std::to_string(s.mesh.number_of_vertices()) + " vertices");
  if (s.touched.empty()) return false;
  // A moved face's box lies within its box at the base grown by the largest move since: within the margin, the
  // candidate faces still hold every face it can meet.
  double moved_mm = s.rebases == 0 ? std::numeric_limits<double>::infinity() : 0.0;
  for (std::size_t i = 0; i < s.base.size() && moved_mm <= s.margin_mm; ++i)
    moved_mm = std::max(moved_mm, norm(positions[static_cast<std::size_t>(s.moved_vertices[i])] - s.base[i]));
  if (moved_mm > s.margin_mm) s.rebase(positions);
  for (std::size_t v = 0; v < positions.size(); ++v) {
    const Vec3& p = positions[v];
    s.mesh.point(CMesh::Vertex_index(static_cast<std::uint32_t>(v))) = K::Point_3(p[0], p[1], p[2]);
  }
  std::vector<CMesh::Face_index> range;
  range.reserve(s.range.size());
  for (std::size_t f : s.range) range.push_back(CMesh::Face_index(static_cast<std::uint32_t>(f)));
  return CGAL::Polygon_mesh_processing::does_self_intersect(range, s.mesh);
}

SurfaceCheck check_surface(const SurfaceMesh& mesh) {
  const SurfaceValidationReport v = validate_surface(mesh);
  SurfaceCheck c;
  c.valid = v.valid_organ_surface();
  for (const std::string& p : v.problems()) c.reasons += (c.reasons.empty() ? "" : "; ") + p;
  c.volume_mm3 = v.volume_mm3;
  c.min_angle_deg = v.min_angle_deg;
  return c;
}

DihedralStats dihedral_stats(const SurfaceMesh& mesh, const std::vector<std::uint8_t>& seam) {
  const auto& T = mesh.triangles;
  std::map<std::pair<std::int32_t, std::int32_t>, std::size_t> he;
  for (std::size_t f = 0; f < T.size(); ++f)
    for (int k = 0; k < 3; ++k) he[{T[f][k], T[f][(k + 1) % 3]}] = f;
  std::vector<double> s, r;
  for (const auto& [e, f] : he) {
    if (e.first > e.second) continue;
    const auto it = he.find({e.second, e.first});
    if (it == he.end()) continue;
    const Vec3 n1 = face_normal(mesh.vertices_lps_mm, T[f]), n2 = face_normal(mesh.vertices_lps_mm, T[it->second]);
    const double angle = std::acos(std::clamp(dot(n1, n2), -1.0, 1.0)) * 180.0 / M_PI;
    const bool on_seam = (static_cast<std::size_t>(e.first) < seam.size() && seam[static_cast<std::size_t>(e.first)]) ||
                         (static_cast<std::size_t>(e.second) < seam.size() && seam[static_cast<std::size_t>(e.second)]);
    (on_seam ? s : r).push_back(angle);
  }
  DihedralStats d;
  d.seam_edges = static_cast<std::int64_t>(s.size());
  d.rest_edges = static_cast<std::int64_t>(r.size());
  d.seam_median_deg = percentile(s, 0.5);
  d.seam_p95_deg = percentile(s, 0.95);
  d.rest_median_deg = percentile(r, 0.5);
  d.rest_p95_deg = percentile(r, 0.95);
  return d;
}

std::vector<Vec3> area_weighted_normals(const std::vector<Vec3>& positions,
                                        const std::vector<std::array<std::int32_t, 3>>& triangles) {
  std::vector<Vec3> n(positions.size(), Vec3{0, 0, 0});
  for (const auto& t : triangles) {
    const Vec3 a = cross(positions[static_cast<std::size_t>(t[1])] - positions[static_cast<std::size_t>(t[0])],
                         positions[static_cast<std::size_t>(t[2])] - positions[static_cast<std::size_t>(t[0])]);
    for (std::int32_t v : t) n[static_cast<std::size_t>(v)] = n[static_cast<std::size_t>(v)] + a;
  }
  for (Vec3& v : n) {
    const double l = norm(v);
    if (l > 0) v = (1.0 / l) * v;
  }
  return n;
}

}  // namespace psm
