// CGAL-based oracle for the intersection guard tests; see cgal_oracle.h.
#include "support/cgal_oracle.h"

#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/intersection.h>
#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <CGAL/Surface_mesh.h>

#include <algorithm>
#include <iterator>
#include <stdexcept>
#include <string>

namespace psm::test {
namespace {

namespace PMP = CGAL::Polygon_mesh_processing;
using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Mesh = CGAL::Surface_mesh<K::Point_3>;
using Face = Mesh::Face_index;

//! Vertex i and face t of the Surface_mesh are vertex i and triangle t of the arrays.
Mesh make_mesh(const std::vector<Vec3>& pos, const Triangles& tris) {
  Mesh m;
  for (const Vec3& p : pos) m.add_vertex(K::Point_3(p[0], p[1], p[2]));
  for (std::size_t t = 0; t < tris.size(); ++t) {
    const auto& f = tris[t];
    const Face face = m.add_face(Mesh::Vertex_index(static_cast<std::uint32_t>(f[0])),
                                 Mesh::Vertex_index(static_cast<std::uint32_t>(f[1])),
                                 Mesh::Vertex_index(static_cast<std::uint32_t>(f[2])));
    if (face == Mesh::null_face() || face.idx() != t)
      throw std::invalid_argument("cgal_oracle: triangle " + std::to_string(t) + " cannot be added (not manifold)");
  }
  return m;
}

void require_non_degenerate(const std::vector<Vec3>& pos, const Triangles& tris) {
  for (std::size_t t = 0; t < tris.size(); ++t) {
    const auto& f = tris[t];
    auto P = [&](int k) {
      const Vec3& p = pos[static_cast<std::size_t>(f[k])];
      return K::Point_3(p[0], p[1], p[2]);
    };
    if (CGAL::collinear(P(0), P(1), P(2)))
      throw std::invalid_argument("cgal_oracle: triangle " + std::to_string(t) + " is degenerate");
  }
}

bool meshes_intersect(const std::vector<Vec3>& a_pos, const Triangles& a_tris, const std::vector<Vec3>& b_pos,
                      const Triangles& b_tris, bool bounded_sides) {
  require_non_degenerate(a_pos, a_tris);
  require_non_degenerate(b_pos, b_tris);
  const Mesh a = make_mesh(a_pos, a_tris), b = make_mesh(b_pos, b_tris);
  return PMP::do_intersect(a, b, CGAL::parameters::do_overlap_test_of_bounded_sides(bounded_sides),
                           CGAL::parameters::do_overlap_test_of_bounded_sides(bounded_sides));
}

}  // namespace

bool cgal_self_intersects(const std::vector<Vec3>& pos, const Triangles& tris) {
  return PMP::does_self_intersect(make_mesh(pos, tris));
}

std::vector<std::pair<std::int32_t, std::int32_t>> cgal_self_intersecting_pairs(const std::vector<Vec3>& pos,
                                                                                const Triangles& tris) {
  const Mesh m = make_mesh(pos, tris);
  std::vector<std::pair<Face, Face>> faces;
  PMP::self_intersections(m, std::back_inserter(faces));
  std::vector<std::pair<std::int32_t, std::int32_t>> out;
  for (const auto& [f, g] : faces) {
    const auto i = static_cast<std::int32_t>(f.idx()), j = static_cast<std::int32_t>(g.idx());
    out.emplace_back(std::min(i, j), std::max(i, j));
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

bool cgal_meshes_intersect(const std::vector<Vec3>& a_pos, const Triangles& a_tris, const std::vector<Vec3>& b_pos,
                           const Triangles& b_tris) {
  return meshes_intersect(a_pos, a_tris, b_pos, b_tris, false);
}

bool cgal_meshes_overlap(const std::vector<Vec3>& a_pos, const Triangles& a_tris, const std::vector<Vec3>& b_pos,
                         const Triangles& b_tris) {
  return meshes_intersect(a_pos, a_tris, b_pos, b_tris, true);
}

std::vector<std::pair<std::int32_t, std::int32_t>> cgal_intersecting_pairs_between(const std::vector<Vec3>& a_pos,
                                                                                   const Triangles& a_tris,
                                                                                   const std::vector<Vec3>& b_pos,
                                                                                   const Triangles& b_tris) {
  require_non_degenerate(a_pos, a_tris);
  require_non_degenerate(b_pos, b_tris);
  const Mesh b = make_mesh(b_pos, b_tris);
  using Primitive = CGAL::AABB_face_graph_triangle_primitive<Mesh>;
  using Tree = CGAL::AABB_tree<CGAL::AABB_traits<K, Primitive>>;
  const Tree tree(faces(b).first, faces(b).second, b);
  std::vector<std::pair<std::int32_t, std::int32_t>> out;
  for (std::size_t t = 0; t < a_tris.size(); ++t) {
    auto P = [&](int k) {
      const Vec3& p = a_pos[static_cast<std::size_t>(a_tris[t][k])];
      return K::Point_3(p[0], p[1], p[2]);
    };
    std::vector<Face> hit;
    tree.all_intersected_primitives(K::Triangle_3(P(0), P(1), P(2)), std::back_inserter(hit));
    for (Face f : hit) out.emplace_back(static_cast<std::int32_t>(t), static_cast<std::int32_t>(f.idx()));
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace psm::test
