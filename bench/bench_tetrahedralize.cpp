// Tetrahedralization benchmark (issue: volumetric meshes): the phantom's reference liver meshed as a ~50k-triangle
// surface (surface_of_mask), then TetGen through psmesh's tetrahedralize() and CGAL's own Mesh_3 (polyhedral domain
// on the same surface, with perturbation and exudation) at target edge lengths of 5, 3 and 1 mm. Each run is in a
// forked child so that wall time, peak memory (the child's and TetGen's grandchild's maximum resident set) and the
// tet quality measured by stages/validate/tet_quality.h are its own. Prints one table row per run and a JSON line.
//   usage: bench_tetrahedralize [edges_mm...]   (default 5 3 1)
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Mesh_complex_3_in_triangulation_3.h>
#include <CGAL/Mesh_criteria_3.h>
#include <CGAL/Mesh_triangulation_3.h>
#include <CGAL/Polyhedral_mesh_domain_3.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/make_mesh_3.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "samples/phantom.h"
#include "stages/assemble/mask_surface.h"
#include "stages/segment/rasterize.h"
#include "stages/tetrahedralize/tetgen_mesh.h"
#include "stages/validate/tet_quality.h"

using namespace psm;

namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Polyhedron = CGAL::Surface_mesh<K::Point_3>;
using Domain = CGAL::Polyhedral_mesh_domain_3<Polyhedron, K>;
using Tr = CGAL::Mesh_triangulation_3<Domain, CGAL::Default, CGAL::Sequential_tag>::type;
using C3t3 = CGAL::Mesh_complex_3_in_triangulation_3<Tr>;
using Criteria = CGAL::Mesh_criteria_3<Tr>;

struct Run {
  std::string mesher;
  double edge_mm = 0, seconds = 0, peak_mib = 0, volume_ml = 0, min_dihedral = 0, max_radius_edge = 0;
  std::size_t tets = 0, vertices = 0, under_10 = 0;
};

TetMesh cgal_mesh_3(const SurfaceMesh& s, double edge_mm) {
  Polyhedron poly;
  std::vector<Polyhedron::Vertex_index> v;
  for (const Vec3& p : s.vertices_lps_mm) v.push_back(poly.add_vertex(K::Point_3(p[0], p[1], p[2])));
  for (const auto& t : s.triangles) poly.add_face(v[t[0]], v[t[1]], v[t[2]]);
  Domain domain(poly);
  namespace p = CGAL::parameters;
  // The same size target for the surface and the cells, CGAL's usual angle and radius-edge bounds.
  const Criteria criteria(p::facet_angle = 25.0, p::facet_size = edge_mm, p::facet_distance = 0.1 * edge_mm,
                          p::cell_radius_edge_ratio = 2.0, p::cell_size = edge_mm);
  const C3t3 c3t3 = CGAL::make_mesh_3<C3t3>(domain, criteria, p::perturb(), p::exude());
  TetMesh m;
  m.organs = {"liver"};
  std::map<Tr::Vertex_handle, std::int32_t> index;
  for (auto c = c3t3.cells_in_complex_begin(); c != c3t3.cells_in_complex_end(); ++c) {
    std::array<std::int32_t, 4> t{};
    for (int k = 0; k < 4; ++k) {
      const auto vh = c->vertex(k);
      auto [it, fresh] = index.try_emplace(vh, static_cast<std::int32_t>(m.vertices_lps_mm.size()));
      if (fresh) {
        const auto& q = vh->point().point();
        m.vertices_lps_mm.push_back({q.x(), q.y(), q.z()});
      }
      t[k] = it->second;
    }
    const auto& X = m.vertices_lps_mm;
    if (dot(cross(X[t[1]] - X[t[0]], X[t[2]] - X[t[0]]), X[t[3]] - X[t[0]]) < 0) std::swap(t[2], t[3]);
    m.tets.push_back(t);
    m.region.push_back(0);
  }
  return m;
}

//! Runs `mesher` at `edge_mm` in a forked child; the child writes its Run as JSON into a pipe.
Run run_forked(const SurfaceMesh& s, const std::string& mesher, double edge_mm) {
  int fd[2];
  if (pipe(fd) != 0) std::exit(2);
  const pid_t pid = fork();
  if (pid == 0) {
    close(fd[0]);
    Run r;
    r.mesher = mesher;
    r.edge_mm = edge_mm;
    const auto t0 = std::chrono::steady_clock::now();
    TetMesh m;
    if (mesher == "tetgen") {
      TetrahedralizeOptions o;
      o.target_edge_mm = edge_mm;
      m = tetrahedralize({s}, o).parts.at(0).mesh;
    } else {
      m = cgal_mesh_3(s, edge_mm);
    }
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const TetQualityReport q = tet_quality_report(m);
    r.tets = q.tet_count;
    r.vertices = q.vertex_count;
    r.volume_ml = q.total_volume_mm3 / 1000.0;
    r.min_dihedral = q.min_dihedral_deg.min;
    r.max_radius_edge = q.radius_edge_ratio.max;
    for (const TetElementQuality& e : tet_mesh_quality(m)) r.under_10 += e.min_dihedral_deg < 10.0;
    rusage self{}, kids{};
    getrusage(RUSAGE_SELF, &self);
    getrusage(RUSAGE_CHILDREN, &kids);
    r.peak_mib = static_cast<double>(std::max(self.ru_maxrss, kids.ru_maxrss)) / 1024.0;  // KiB -> MiB
    const std::string j = nlohmann::json{
        {"seconds", r.seconds},
        {"peak_mib", r.peak_mib},
        {"tets", r.tets},
        {"vertices", r.vertices},
        {"volume_ml", r.volume_ml},
        {"min_dihedral", r.min_dihedral},
        {"max_radius_edge", r.max_radius_edge},
        {"under_10",
         r.under_10}}.dump();
    if (write(fd[1], j.data(), j.size()) < 0) _exit(3);
    _exit(0);
  }
  close(fd[1]);
  std::string text;
  char buf[4096];
  for (ssize_t n; (n = read(fd[0], buf, sizeof buf)) > 0;) text.append(buf, static_cast<std::size_t>(n));
  close(fd[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  Run r;
  r.mesher = mesher;
  r.edge_mm = edge_mm;
  if (text.empty()) {
    std::fprintf(stderr, "%s at %g mm failed (status %d)\n", mesher.c_str(), edge_mm, status);
    return r;
  }
  const auto j = nlohmann::json::parse(text);
  r.seconds = j["seconds"];
  r.peak_mib = j["peak_mib"];
  r.tets = j["tets"];
  r.vertices = j["vertices"];
  r.volume_ml = j["volume_ml"];
  r.min_dihedral = j["min_dihedral"];
  r.max_radius_edge = j["max_radius_edge"];
  r.under_10 = j["under_10"];
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<double> edges;
  for (int i = 1; i < argc; ++i) edges.push_back(std::atof(argv[i]));
  if (edges.empty()) edges = {5.0, 3.0, 1.0};
  const Phantom ph = make_phantom();
  SurfaceMesh s = surface_of_mask(ph.liver, MaskSurfaceOptions{}).surface;
  s.organ = "liver";
  std::printf("surface: phantom reference liver, %zu triangles, %zu vertices, %.1f mL\n", s.triangles.size(),
              s.vertices_lps_mm.size(), enclosed_volume_mm3(s) / 1000.0);
  std::fflush(stdout);  // before fork(): the children must not inherit buffered output
  std::printf("%-8s %7s %10s %9s %11s %9s %9s %10s %9s %9s\n", "mesher", "edge_mm", "tets", "seconds", "tets/s",
              "peak_MiB", "vol_mL", "min_dih", "under10", "max_r/e");
  nlohmann::json all = nlohmann::json::array();
  for (double e : edges)
    for (const char* mesher : {"tetgen", "cgal"}) {
      const Run r = run_forked(s, mesher, e);
      std::printf("%-8s %7.1f %10zu %9.2f %11.0f %9.0f %9.2f %10.2f %9zu %9.2f\n", r.mesher.c_str(), r.edge_mm, r.tets,
                  r.seconds, r.seconds > 0 ? r.tets / r.seconds : 0.0, r.peak_mib, r.volume_ml, r.min_dihedral,
                  r.under_10, r.max_radius_edge);
      std::fflush(stdout);
      all.push_back({{"mesher", r.mesher},
                     {"edge_mm", r.edge_mm},
                     {"tets", r.tets},
                     {"seconds", r.seconds},
                     {"peak_mib", r.peak_mib},
                     {"volume_ml", r.volume_ml},
                     {"min_dihedral_deg", r.min_dihedral},
                     {"tets_under_10_deg", r.under_10},
                     {"max_radius_edge", r.max_radius_edge}});
    }
  std::printf("%s\n", all.dump().c_str());
  return 0;
}
