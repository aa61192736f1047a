// Self-intersecting triangle pairs of one surface; see surface_intersections.h.
#include "stages/validate/surface_intersections.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/box_intersection_d.h>

#include <algorithm>
#include <iterator>

namespace psm {
namespace {

namespace PMP = CGAL::Polygon_mesh_processing;
using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = K::Point_3;
using Pairs = std::vector<std::pair<std::int32_t, std::int32_t>>;

Point point(const Vec3& p) { return {p[0], p[1], p[2]}; }

void normalise(Pairs& pairs) {
  for (auto& [i, j] : pairs)
    if (i > j) std::swap(i, j);
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
}

//! CGAL::Surface_mesh of the usable faces (face i of the result = usable face face_of[i]); false when add_face refuses.
bool surface_mesh_pairs(const SurfaceMesh& mesh, const SurfaceTopology& topo, Pairs& out) {
  using Mesh = CGAL::Surface_mesh<Point>;
  Mesh m;
  m.reserve(static_cast<Mesh::size_type>(mesh.vertices_lps_mm.size()), 0,
            static_cast<Mesh::size_type>(topo.usable_faces));
  for (const Vec3& p : mesh.vertices_lps_mm) m.add_vertex(point(p));
  std::vector<std::int32_t> face_of;
  face_of.reserve(static_cast<std::size_t>(topo.usable_faces));
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    if (topo.face_status[f] != FaceStatus::Ok) continue;
    const auto& t = mesh.triangles[f];
    const auto face = m.add_face(Mesh::Vertex_index(static_cast<std::uint32_t>(t[0])),
                                 Mesh::Vertex_index(static_cast<std::uint32_t>(t[1])),
                                 Mesh::Vertex_index(static_cast<std::uint32_t>(t[2])));
    if (face == Mesh::null_face() || face.idx() != face_of.size()) return false;
    face_of.push_back(static_cast<std::int32_t>(f));
  }
  std::vector<std::pair<Mesh::Face_index, Mesh::Face_index>> faces;
  PMP::self_intersections(m, std::back_inserter(faces));
  for (const auto& [a, b] : faces) out.emplace_back(face_of[a.idx()], face_of[b.idx()]);
  return true;
}

//! The tests of PMP's do_faces_intersect with sharing by vertex index.
class SoupPairTest {
 public:
  explicit SoupPairTest(const SurfaceMesh& mesh) : mesh_(mesh) {}

  bool intersect(std::int32_t f, std::int32_t g) const {
    const auto& a = mesh_.triangles[f];
    const auto& b = mesh_.triangles[g];
    int shared = 0, ia = -1, ib = -1;  // ia/ib: a shared vertex's position in a / b
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        if (a[i] == b[j]) {
          ++shared;
          ia = i;
          ib = j;
        }
    if (shared == 3) return true;  // the same triangle twice
    if (shared == 2) {
      int ca = -1, cb = -1;  // the vertices off the shared edge
      for (int i = 0; i < 3; ++i) {
        if (a[i] != b[0] && a[i] != b[1] && a[i] != b[2]) ca = a[i];
        if (b[i] != a[0] && b[i] != a[1] && b[i] != a[2]) cb = b[i];
      }
      int e0 = -1, e1 = -1;
      for (int i = 0; i < 3; ++i)
        if (a[i] != ca) (e0 < 0 ? e0 : e1) = a[i];
      const Point p = P(e0), q = P(e1), r = P(ca), s = P(cb);
      return CGAL::coplanar(p, q, r, s) && CGAL::coplanar_orientation(p, q, r, s) == CGAL::POSITIVE;
    }
    const K::Triangle_3 ta(P(a[0]), P(a[1]), P(a[2])), tb(P(b[0]), P(b[1]), P(b[2]));
    if (shared == 1) {
      const K::Segment_3 sa(P(a[(ia + 1) % 3]), P(a[(ia + 2) % 3])), sb(P(b[(ib + 1) % 3]), P(b[(ib + 2) % 3]));
      return CGAL::do_intersect(ta, sb) || CGAL::do_intersect(tb, sa);
    }
    return CGAL::do_intersect(ta, tb);
  }

 private:
  Point P(std::int32_t v) const { return point(mesh_.vertices_lps_mm[v]); }
  const SurfaceMesh& mesh_;
};

void soup_pairs(const SurfaceMesh& mesh, const SurfaceTopology& topo, Pairs& out) {
  using Box = CGAL::Box_intersection_d::Box_with_info_d<double, 3, std::int32_t>;
  std::vector<Box> boxes;
  boxes.reserve(static_cast<std::size_t>(topo.usable_faces));
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    if (topo.face_status[f] != FaceStatus::Ok) continue;
    const auto& t = mesh.triangles[f];
    const Point p = point(mesh.vertices_lps_mm[t[0]]), q = point(mesh.vertices_lps_mm[t[1]]),
                r = point(mesh.vertices_lps_mm[t[2]]);
    if (CGAL::collinear(p, q, r))
      out.emplace_back(static_cast<std::int32_t>(f), static_cast<std::int32_t>(f));
    else
      boxes.emplace_back(p.bbox() + q.bbox() + r.bbox(), static_cast<std::int32_t>(f));
  }
  const SoupPairTest test(mesh);
  CGAL::box_self_intersection_d(
      boxes.begin(), boxes.end(),
      [&](const Box& b, const Box& c) {
        if (test.intersect(b.info(), c.info())) out.emplace_back(b.info(), c.info());
      },
      std::ptrdiff_t(2000));
}

}  // namespace

SurfaceIntersectionResult find_surface_self_intersections(const SurfaceMesh& mesh, const SurfaceTopology& topo,
                                               SelfIntersectionMethod method) {
  SurfaceIntersectionResult result;
  const bool representable = topo.non_manifold_edges == 0 && topo.non_manifold_vertices == 0 &&
                             topo.inconsistent_orientation_edges == 0 && topo.duplicate_faces == 0;
  if (method != SelfIntersectionMethod::TriangleSoup && representable) {
    result.used_surface_mesh = surface_mesh_pairs(mesh, topo, result.pairs);
    if (!result.used_surface_mesh) result.pairs.clear();
  }
  if (!result.used_surface_mesh) soup_pairs(mesh, topo, result.pairs);
  normalise(result.pairs);
  return result;
}

}  // namespace psm
