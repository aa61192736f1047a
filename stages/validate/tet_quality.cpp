// Tet quality measures, report and boundary conformity (see tet_quality.h).
#include "stages/validate/tet_quality.h"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <numbers>
#include <tuple>

#include "pipeline/errors.h"
#include "stages/segment/rasterize.h"  // enclosed_volume_mm3

namespace psm {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kRadToDeg = 180.0 / std::numbers::pi;

//! Interior dihedral angle at edge (p, q) between the half-planes holding r and s, degrees; 0 when degenerate.
double dihedral_deg(const Vec3& p, const Vec3& q, const Vec3& r, const Vec3& s) {
  const Vec3 e = q - p;
  const double ee = dot(e, e);
  if (ee == 0) return 0;
  const Vec3 vr = (r - p) - (dot(r - p, e) / ee) * e;
  const Vec3 vs = (s - p) - (dot(s - p, e) / ee) * e;
  return std::atan2(norm(cross(vr, vs)), dot(vr, vs)) * kRadToDeg;
}

void check_indices(const TetMesh& mesh, const char* fn) {
  const auto nv = static_cast<std::int64_t>(mesh.vertices_lps_mm.size());
  for (std::size_t t = 0; t < mesh.tets.size(); ++t)
    for (std::int32_t v : mesh.tets[t])
      if (v < 0 || v >= nv)
        throw InvalidInput(std::string(fn) + ": tet " + std::to_string(t) + " has vertex index " + std::to_string(v) +
                           " out of range (" + std::to_string(nv) + " vertices)");
}

void check_regions(const TetMesh& mesh, const char* fn) {
  if (mesh.region.size() != mesh.tets.size())
    throw InvalidInput(std::string(fn) + ": " + std::to_string(mesh.region.size()) + " region entries for " +
                       std::to_string(mesh.tets.size()) + " tets");
  for (std::size_t t = 0; t < mesh.region.size(); ++t)
    if (mesh.region[t] < 0)
      throw InvalidInput(std::string(fn) + ": tet " + std::to_string(t) + " has negative region " +
                         std::to_string(mesh.region[t]));
}

Vec3 centroid(const TetMesh& m, std::size_t t) {
  const auto& k = m.tets[t];
  Vec3 c{0, 0, 0};
  for (std::int32_t v : k) c = c + m.vertices_lps_mm[v];
  return 0.25 * c;
}

MeasureStats stats_of(std::vector<double> v) {
  MeasureStats s;
  const auto finite_end = std::partition(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
  s.non_finite = static_cast<std::size_t>(v.end() - finite_end);
  v.erase(finite_end, v.end());
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  const auto at = [&](double q) { return v[static_cast<std::size_t>(std::floor(q * (v.size() - 1) + 0.5))]; };
  s.min = v.front();
  s.max = v.back();
  s.p01 = at(0.01);
  s.p05 = at(0.05);
  s.p50 = at(0.50);
  s.p95 = at(0.95);
  s.p99 = at(0.99);
  double sum = 0;
  for (double x : v) sum += x;
  s.mean = sum / static_cast<double>(v.size());
  return s;
}

void add_to(Histogram& h, double x) {
  if (!std::isfinite(x)) return;
  const auto n = static_cast<std::int64_t>(h.counts.size());
  auto i = static_cast<std::int64_t>(std::floor((x - h.lo) / h.bin_width));
  h.counts[static_cast<std::size_t>(std::clamp<std::int64_t>(i, 0, n - 1))]++;
}

nlohmann::json stats_json(const MeasureStats& s) {
  return {{"min", s.min}, {"p01", s.p01}, {"p05", s.p05}, {"p50", s.p50}, {"p95", s.p95},
          {"p99", s.p99}, {"max", s.max}, {"mean", s.mean}, {"non_finite", s.non_finite}};
}
nlohmann::json worst_json(const WorstElement& w) {
  return {{"tet", w.tet}, {"centroid_lps_mm", w.centroid_lps_mm}, {"value", std::isfinite(w.value) ? nlohmann::json(w.value) : nlohmann::json("inf")}};
}
nlohmann::json hist_json(const Histogram& h) { return {{"lo", h.lo}, {"bin_width", h.bin_width}, {"counts", h.counts}}; }

}  // namespace

TetElementQuality tet_element_quality(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  TetElementQuality q;
  const std::array<Vec3, 4> p{a, b, c, d};
  const Vec3 e1 = b - a, e2 = c - a, e3 = d - a;
  const double det = dot(cross(e1, e2), e3);  // 6 V
  q.volume_mm3 = det / 6.0;
  // Edges (i, j) with the remaining vertices (k, l).
  static constexpr int kEdges[6][4] = {{0, 1, 2, 3}, {0, 2, 1, 3}, {0, 3, 1, 2}, {1, 2, 0, 3}, {1, 3, 0, 2}, {2, 3, 0, 1}};
  double lmin = kInf, lmax = 0;
  q.min_dihedral_deg = kInf;
  q.max_dihedral_deg = -kInf;
  for (const auto& e : kEdges) {
    const double l = norm(p[e[1]] - p[e[0]]);
    lmin = std::min(lmin, l);
    lmax = std::max(lmax, l);
    const double ang = dihedral_deg(p[e[0]], p[e[1]], p[e[2]], p[e[3]]);
    q.min_dihedral_deg = std::min(q.min_dihedral_deg, ang);
    q.max_dihedral_deg = std::max(q.max_dihedral_deg, ang);
  }
  q.zero_volume = lmin == 0 || std::abs(det) <= 1e-12 * lmax * lmax * lmax;
  q.inverted = !q.zero_volume && det < 0;
  const double area = 0.5 * (norm(cross(b - a, c - a)) + norm(cross(b - a, d - a)) + norm(cross(c - a, d - a)) +
                             norm(cross(c - b, d - b)));
  if (q.zero_volume) {
    q.radius_edge_ratio = kInf;
    q.radius_ratio = 0;
    q.aspect_ratio = kInf;
    q.scaled_jacobian = 0;
    return q;
  }
  const Vec3 off = (1.0 / (2.0 * det)) * (dot(e1, e1) * cross(e2, e3) + dot(e2, e2) * cross(e3, e1) +
                                          dot(e3, e3) * cross(e1, e2));
  const double R = norm(off);
  const double r = 3.0 * std::abs(q.volume_mm3) / area;
  q.radius_edge_ratio = R / lmin;
  q.radius_ratio = 3.0 * r / R;
  q.aspect_ratio = lmax / (2.0 * std::sqrt(6.0) * r);
  // Corners in orientation-preserving (even) permutations: each det equals 6V.
  static constexpr int kCorners[4][4] = {{0, 1, 2, 3}, {1, 0, 3, 2}, {2, 3, 0, 1}, {3, 2, 1, 0}};
  q.scaled_jacobian = kInf;
  for (const auto& k : kCorners) {
    const Vec3 u = p[k[1]] - p[k[0]], v = p[k[2]] - p[k[0]], w = p[k[3]] - p[k[0]];
    const double prod = norm(u) * norm(v) * norm(w);
    q.scaled_jacobian = std::min(q.scaled_jacobian, std::sqrt(2.0) * dot(cross(u, v), w) / prod);
  }
  return q;
}

std::vector<TetElementQuality> tet_mesh_quality(const TetMesh& mesh) {
  check_indices(mesh, "tet_mesh_quality");
  std::vector<TetElementQuality> out(mesh.tets.size());
  const auto& X = mesh.vertices_lps_mm;
  for (std::size_t t = 0; t < mesh.tets.size(); ++t) {
    const auto& k = mesh.tets[t];
    out[t] = tet_element_quality(X[k[0]], X[k[1]], X[k[2]], X[k[3]]);
  }
  return out;
}

TetQualityReport tet_quality_report(const TetMesh& mesh) {
  check_regions(mesh, "tet_quality_report");
  const std::vector<TetElementQuality> q = tet_mesh_quality(mesh);
  TetQualityReport r;
  r.tet_count = mesh.tets.size();
  r.vertex_count = mesh.vertices_lps_mm.size();
  std::int32_t max_region = -1;
  for (std::int32_t g : mesh.region) max_region = std::max(max_region, g);
  r.region_volume_mm3.assign(std::max<std::size_t>(mesh.organs.size(), static_cast<std::size_t>(max_region + 1)), 0.0);
  r.dihedral_deg = {0.0, 10.0, std::vector<std::size_t>(18, 0)};
  r.radius_ratio_hist = {0.0, 0.1, std::vector<std::size_t>(10, 0)};
  std::vector<double> vol, dmin, dmax, re, rr, ar, sj;
  for (auto* v : {&vol, &dmin, &dmax, &re, &rr, &ar, &sj}) v->reserve(q.size());
  const auto worse = [&](WorstElement& w, std::size_t t, double value, bool lower_is_worse) {
    if (w.tet < 0 || (lower_is_worse ? value < w.value : value > w.value)) {
      w.tet = static_cast<std::int64_t>(t);
      w.value = value;
    }
  };
  const auto& X = mesh.vertices_lps_mm;
  for (std::size_t t = 0; t < q.size(); ++t) {
    const TetElementQuality& e = q[t];
    r.inverted_count += e.inverted;
    r.zero_volume_count += e.zero_volume;
    r.total_volume_mm3 += e.volume_mm3;
    r.region_volume_mm3[static_cast<std::size_t>(mesh.region[t])] += e.volume_mm3;
    vol.push_back(e.volume_mm3);
    dmin.push_back(e.min_dihedral_deg);
    dmax.push_back(e.max_dihedral_deg);
    re.push_back(e.radius_edge_ratio);
    rr.push_back(e.radius_ratio);
    ar.push_back(e.aspect_ratio);
    sj.push_back(e.scaled_jacobian);
    const auto& k = mesh.tets[t];
    static constexpr int kEdges[6][4] = {{0, 1, 2, 3}, {0, 2, 1, 3}, {0, 3, 1, 2}, {1, 2, 0, 3}, {1, 3, 0, 2}, {2, 3, 0, 1}};
    for (const auto& ed : kEdges) add_to(r.dihedral_deg, dihedral_deg(X[k[ed[0]]], X[k[ed[1]]], X[k[ed[2]]], X[k[ed[3]]]));
    add_to(r.radius_ratio_hist, e.radius_ratio);
    worse(r.worst_min_dihedral, t, e.min_dihedral_deg, true);
    worse(r.worst_max_dihedral, t, e.max_dihedral_deg, false);
    worse(r.worst_radius_edge, t, e.radius_edge_ratio, false);
    worse(r.worst_radius_ratio, t, e.radius_ratio, true);
    worse(r.worst_scaled_jacobian, t, e.scaled_jacobian, true);
  }
  for (WorstElement* w : {&r.worst_min_dihedral, &r.worst_max_dihedral, &r.worst_radius_edge, &r.worst_radius_ratio,
                          &r.worst_scaled_jacobian})
    if (w->tet >= 0) w->centroid_lps_mm = centroid(mesh, static_cast<std::size_t>(w->tet));
  r.volume_mm3 = stats_of(std::move(vol));
  r.min_dihedral_deg = stats_of(std::move(dmin));
  r.max_dihedral_deg = stats_of(std::move(dmax));
  r.radius_edge_ratio = stats_of(std::move(re));
  r.radius_ratio = stats_of(std::move(rr));
  r.aspect_ratio = stats_of(std::move(ar));
  r.scaled_jacobian = stats_of(std::move(sj));
  return r;
}

nlohmann::json to_json(const TetQualityReport& r) {
  return {{"tet_count", r.tet_count},
          {"vertex_count", r.vertex_count},
          {"inverted_count", r.inverted_count},
          {"zero_volume_count", r.zero_volume_count},
          {"total_volume_mm3", r.total_volume_mm3},
          {"region_volume_mm3", r.region_volume_mm3},
          {"volume_mm3", stats_json(r.volume_mm3)},
          {"min_dihedral_deg", stats_json(r.min_dihedral_deg)},
          {"max_dihedral_deg", stats_json(r.max_dihedral_deg)},
          {"radius_edge_ratio", stats_json(r.radius_edge_ratio)},
          {"radius_ratio", stats_json(r.radius_ratio)},
          {"aspect_ratio", stats_json(r.aspect_ratio)},
          {"scaled_jacobian", stats_json(r.scaled_jacobian)},
          {"dihedral_deg_histogram", hist_json(r.dihedral_deg)},
          {"radius_ratio_histogram", hist_json(r.radius_ratio_hist)},
          {"worst",
           {{"min_dihedral_deg", worst_json(r.worst_min_dihedral)},
            {"max_dihedral_deg", worst_json(r.worst_max_dihedral)},
            {"radius_edge_ratio", worst_json(r.worst_radius_edge)},
            {"radius_ratio", worst_json(r.worst_radius_ratio)},
            {"scaled_jacobian", worst_json(r.worst_scaled_jacobian)}}}};
}

std::vector<TetBoundaryFace> tet_boundary_faces(const TetMesh& mesh) {
  check_indices(mesh, "tet_boundary_faces");
  check_regions(mesh, "tet_boundary_faces");
  // Outward, counter-clockwise faces of a positive tet (a, b, c, d).
  static constexpr int kFaces[4][3] = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  struct Entry {
    std::array<std::int32_t, 3> key;
    std::uint32_t tet;
    std::uint8_t face;
  };
  std::vector<Entry> all;
  all.reserve(mesh.tets.size() * 4);
  for (std::size_t t = 0; t < mesh.tets.size(); ++t)
    for (std::uint8_t f = 0; f < 4; ++f) {
      std::array<std::int32_t, 3> key{mesh.tets[t][kFaces[f][0]], mesh.tets[t][kFaces[f][1]], mesh.tets[t][kFaces[f][2]]};
      std::sort(key.begin(), key.end());
      all.push_back({key, static_cast<std::uint32_t>(t), f});
    }
  std::sort(all.begin(), all.end(), [](const Entry& x, const Entry& y) { return std::tie(x.key, x.tet) < std::tie(y.key, y.tet); });
  const auto oriented = [&](const Entry& e) {
    const auto& k = mesh.tets[e.tet];
    return std::array<std::int32_t, 3>{k[kFaces[e.face][0]], k[kFaces[e.face][1]], k[kFaces[e.face][2]]};
  };
  std::vector<TetBoundaryFace> out;
  for (std::size_t i = 0; i < all.size();) {
    std::size_t j = i + 1;
    while (j < all.size() && all[j].key == all[i].key) ++j;
    if (j - i == 2) {
      const Entry& x = all[i];
      const Entry& y = all[i + 1];
      const std::int32_t rx = mesh.region[x.tet], ry = mesh.region[y.tet];
      if (rx != ry) {
        const Entry& lo = rx < ry ? x : y;
        out.push_back({oriented(lo), std::min(rx, ry), std::max(rx, ry)});
      }
    } else {
      for (std::size_t k = i; k < j; ++k) out.push_back({oriented(all[k]), mesh.region[all[k].tet], -1});
    }
    i = j;
  }
  std::sort(out.begin(), out.end(), [](const TetBoundaryFace& x, const TetBoundaryFace& y) {
    return std::tie(x.organ, x.other_organ, x.vertices) < std::tie(y.organ, y.other_organ, y.vertices);
  });
  return out;
}

BoundaryConformity check_boundary(const TetMesh& mesh, const std::vector<SurfaceMesh>& surfaces, double tol_mm) {
  using K = CGAL::Exact_predicates_inexact_constructions_kernel;
  using Tri = K::Triangle_3;
  using Primitive = CGAL::AABB_triangle_primitive<K, std::vector<Tri>::const_iterator>;
  using Tree = CGAL::AABB_tree<CGAL::AABB_traits<K, Primitive>>;
  if (!(tol_mm >= 0)) throw InvalidInput("check_boundary: tol_mm must be >= 0, got " + std::to_string(tol_mm));
  BoundaryConformity out;
  const std::vector<TetBoundaryFace> faces = tet_boundary_faces(mesh);
  const TetQualityReport q = tet_quality_report(mesh);

  // Region -> surface: by organ name when every organ has a match, else by index.
  std::vector<const SurfaceMesh*> of_region(q.region_volume_mm3.size(), nullptr);
  bool by_name = !mesh.organs.empty() && mesh.organs.size() == of_region.size();
  if (by_name)
    for (std::size_t r = 0; r < of_region.size(); ++r) {
      for (const SurfaceMesh& s : surfaces)
        if (s.organ == mesh.organs[r]) of_region[r] = &s;
      by_name = by_name && of_region[r] != nullptr;
    }
  if (!by_name)
    for (std::size_t r = 0; r < of_region.size(); ++r) {
      if (r >= surfaces.size())
        throw InvalidInput("check_boundary: region " + std::to_string(r) + " has no input surface (" +
                           std::to_string(surfaces.size()) + " given)");
      of_region[r] = &surfaces[r];
    }

  std::vector<Tri> tris;
  for (const SurfaceMesh& s : surfaces)
    for (const auto& t : s.triangles) {
      const auto P = [&](int i) {
        const Vec3& v = s.vertices_lps_mm.at(static_cast<std::size_t>(t[i]));
        return K::Point_3(v[0], v[1], v[2]);
      };
      tris.emplace_back(P(0), P(1), P(2));
    }
  if (tris.empty()) throw InvalidInput("check_boundary: the input surfaces have no triangles");
  Tree tree(tris.begin(), tris.end());
  tree.accelerate_distance_queries();
  const auto& X = mesh.vertices_lps_mm;
  // Each boundary vertex is measured once (it has several faces), each face's centroid on its own.
  std::vector<double> vertex_mm(X.size(), -1.0);
  auto distance = [&](const Vec3& p) {
    return std::sqrt(CGAL::to_double(tree.squared_distance(K::Point_3(p[0], p[1], p[2]))));
  };
  for (const TetBoundaryFace& f : faces) {
    (f.other_organ < 0 ? out.boundary_faces : out.interface_faces)++;
    const Vec3 c = (1.0 / 3.0) * (X[f.vertices[0]] + X[f.vertices[1]] + X[f.vertices[2]]);
    double worst = distance(c);
    for (const auto v : f.vertices) {
      double& d = vertex_mm[static_cast<std::size_t>(v)];
      if (d < 0) d = distance(X[static_cast<std::size_t>(v)]);
      worst = std::max(worst, d);
    }
    out.max_distance_mm = std::max(out.max_distance_mm, worst);
    out.faces_off_surface += worst > tol_mm;
  }
  for (std::size_t r = 0; r < of_region.size(); ++r) {
    RegionVolumeCheck v;
    v.organ = r < mesh.organs.size() ? mesh.organs[r] : of_region[r]->organ;
    v.tet_volume_mm3 = q.region_volume_mm3[r];
    v.surface_volume_mm3 = enclosed_volume_mm3(*of_region[r]);
    v.rel_difference = v.surface_volume_mm3 != 0 ? (v.tet_volume_mm3 - v.surface_volume_mm3) / v.surface_volume_mm3
                                                 : (v.tet_volume_mm3 == 0 ? 0.0 : kInf);
    out.max_abs_rel_volume_difference = std::max(out.max_abs_rel_volume_difference, std::abs(v.rel_difference));
    out.regions.push_back(v);
  }
  out.conforming = out.faces_off_surface == 0;
  return out;
}

}  // namespace psm
