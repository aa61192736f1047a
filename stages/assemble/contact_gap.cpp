// The contact gap of an organ's partial meshes; see contact_gap.h.
#include "stages/assemble/contact_gap.h"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "pipeline/errors.h"

namespace psm {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Primitive = CGAL::AABB_triangle_primitive<K, std::vector<K::Triangle_3>::const_iterator>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<K, Primitive>>;

K::Point_3 point(const Vec3& p) { return {p[0], p[1], p[2]}; }

//! The closest point on `targets`' triangles of every static vertex of each mesh of `from` (checked by the callers).
std::vector<std::vector<ClosestOnOther>> closest_on(const std::vector<const PartialMesh*>& from,
                                                    const std::vector<const PartialMesh*>& targets) {
  std::vector<std::vector<ClosestOnOther>> out(from.size());
  for (std::size_t m = 0; m < from.size(); ++m) out[m].resize(from[m]->vertices_lps_mm.size());
  std::vector<K::Triangle_3> triangles;
  for (const PartialMesh* target : targets) {
    const auto& q = target->vertices_lps_mm;
    for (const Triangle& t : target->triangles) {
      K::Triangle_3 tri(point(q[static_cast<std::size_t>(t[0])]), point(q[static_cast<std::size_t>(t[1])]),
                        point(q[static_cast<std::size_t>(t[2])]));
      if (!tri.is_degenerate()) triangles.push_back(tri);
    }
  }
  if (triangles.empty()) return out;
  Tree tree(triangles.begin(), triangles.end());
  tree.accelerate_distance_queries();
  for (std::size_t m = 0; m < from.size(); ++m)
    for (std::size_t v = 0; v < from[m]->vertices_lps_mm.size(); ++v) {
      if (!from[m]->is_static[v]) continue;
      const K::Point_3 c = tree.closest_point(point(from[m]->vertices_lps_mm[v]));
      const Vec3 q{c.x(), c.y(), c.z()};
      out[m][v] = {norm(q - from[m]->vertices_lps_mm[v]), q};
    }
  return out;
}

void check_flags(const PartialMesh& p, const char* what, std::size_t m) {
  if (p.is_static.size() != p.vertices_lps_mm.size())
    throw InvalidInput(std::string(what) + ": mesh " + std::to_string(m) + " has " +
                       std::to_string(p.is_static.size()) + " static flags for " +
                       std::to_string(p.vertices_lps_mm.size()) + " vertices");
}

void check_indices(const PartialMesh& p, const char* what, const char* role, std::size_t m) {
  for (const Triangle& t : p.triangles)
    for (std::int32_t v : t)
      if (v < 0 || static_cast<std::size_t>(v) >= p.vertices_lps_mm.size())
        throw InvalidInput(std::string(what) + ": " + role + " " + std::to_string(m) + ": vertex index " +
                           std::to_string(v) + " out of range");
}

}  // namespace

std::vector<std::vector<ClosestOnOther>> closest_on_other_meshes(const std::vector<PartialMesh>& meshes) {
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    check_flags(meshes[m], "closest_on_other_meshes", m);
    check_indices(meshes[m], "closest_on_other_meshes", "mesh", m);
  }
  std::vector<std::vector<ClosestOnOther>> out(meshes.size());
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    const PartialMesh& p = meshes[m];
    if (std::none_of(p.is_static.begin(), p.is_static.end(), [](std::uint8_t s) { return s != 0; })) {
      out[m].resize(p.vertices_lps_mm.size());
      continue;
    }
    std::vector<const PartialMesh*> others;
    for (std::size_t o = 0; o < meshes.size(); ++o)
      if (o != m) others.push_back(&meshes[o]);
    out[m] = std::move(closest_on({&p}, others).front());
  }
  return out;
}

std::vector<std::vector<ClosestOnOther>> closest_on_meshes(const std::vector<PartialMesh>& from,
                                                           const std::vector<PartialMesh>& targets) {
  std::vector<const PartialMesh*> f, t;
  for (std::size_t m = 0; m < from.size(); ++m) check_flags(from[m], "closest_on_meshes", m), f.push_back(&from[m]);
  for (std::size_t o = 0; o < targets.size(); ++o)
    check_indices(targets[o], "closest_on_meshes", "target", o), t.push_back(&targets[o]);
  return closest_on(f, t);
}

std::vector<ClosestOnOther> closest_on_meshes(const PartialMesh& from, const std::vector<PartialMesh>& targets) {
  check_flags(from, "closest_on_meshes", 0);
  std::vector<const PartialMesh*> t;
  for (std::size_t o = 0; o < targets.size(); ++o)
    check_indices(targets[o], "closest_on_meshes", "target", o), t.push_back(&targets[o]);
  return std::move(closest_on({&from}, t).front());
}

ContactGap contact_gap(const std::vector<PartialMesh>& meshes) {
  const std::vector<std::vector<ClosestOnOther>> closest = closest_on_other_meshes(meshes);
  ContactGap g;
  std::vector<double> distances;
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    const PartialMesh& p = meshes[m];
    std::vector<double> area(p.vertices_lps_mm.size(), 0.0);
    for (const Triangle& t : p.triangles) {
      const Vec3& a = p.vertices_lps_mm[static_cast<std::size_t>(t[0])];
      const double third = norm(cross(p.vertices_lps_mm[static_cast<std::size_t>(t[1])] - a,
                                      p.vertices_lps_mm[static_cast<std::size_t>(t[2])] - a)) /
                           6.0;
      for (std::int32_t v : t) area[static_cast<std::size_t>(v)] += third;
    }
    for (std::size_t v = 0; v < p.vertices_lps_mm.size(); ++v) {
      const double d = closest[m][v].distance_mm;
      if (d < 0.0) continue;
      g.volume_mm3 += 0.5 * area[v] * d;
      distances.push_back(d);
    }
  }
  g.static_vertices = static_cast<std::int64_t>(distances.size());
  if (!distances.empty()) {
    std::sort(distances.begin(), distances.end());
    const std::size_t n = distances.size();
    g.median_mm = n % 2 ? distances[n / 2] : 0.5 * (distances[n / 2 - 1] + distances[n / 2]);
    g.max_mm = distances.back();
  }
  return g;
}

}  // namespace psm
