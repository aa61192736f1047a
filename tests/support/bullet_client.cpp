#include "support/bullet_client.h"

#include <BulletSoftBody/btSoftBodyHelpers.h>
#include <BulletSoftBody/btSoftBodyRigidBodyCollisionConfiguration.h>
#include <BulletSoftBody/btSoftRigidDynamicsWorld.h>
#include <btBulletDynamicsCommon.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <string>
#include <unordered_set>
#include <vector>

#include "export/volume_mesh_io.h"
#include "support/test_support.h"

namespace psm::volume_test {
namespace fs = std::filesystem;

BulletRun run_bullet(const TetMesh& m, const fs::path& base, int steps, double dt_s, int piterations) {
  write_tetgen(m, base);
  const std::string ele = test::read_file(base.string() + ".ele"), face = test::read_file(base.string() + ".face"),
                    node = test::read_file(base.string() + ".node");
  btSoftBodyRigidBodyCollisionConfiguration config;
  btCollisionDispatcher dispatcher(&config);
  btDbvtBroadphase broadphase;
  btSequentialImpulseConstraintSolver solver;
  btSoftRigidDynamicsWorld world(&dispatcher, &broadphase, &solver, &config);
  world.setGravity(btVector3(0, 0, -9.81));
  btSoftBodyWorldInfo& info = world.getWorldInfo();
  info.m_gravity = btVector3(0, 0, -9.81);
  info.air_density = 0;
  info.m_sparsesdf.Initialize();
  // Bullet's own reader parses the nodes and tets. Its btetralinks option dedupes each tet edge with
  // btSoftBody::checkLink, a linear scan of every link so far (quadratic: about a minute on the phantom liver), so the
  // same links are appended here in the same order (each tet's edges 01 12 20 03 13 23, first occurrence only).
  btSoftBody* body = btSoftBodyHelpers::CreateFromTetGenData(info, ele.c_str(), face.c_str(), node.c_str(),
                                                             /*bfacelinks=*/false, /*btetralinks=*/false,
                                                             /*bfacesfromtetras=*/false);
  BulletRun r;
  REQUIRE(body != nullptr);
  {
    std::unordered_set<std::uint64_t> linked;
    const btSoftBody::Node* first = body->m_nodes.size() ? &body->m_nodes[0] : nullptr;
    constexpr int kEdge[6][2] = {{0, 1}, {1, 2}, {2, 0}, {0, 3}, {1, 3}, {2, 3}};
    for (int t = 0; t < body->m_tetras.size(); ++t)
      for (const auto& e : kEdge) {
        const auto a = static_cast<std::uint64_t>(body->m_tetras[t].m_n[e[0]] - first);
        const auto b = static_cast<std::uint64_t>(body->m_tetras[t].m_n[e[1]] - first);
        if (linked.insert(std::min(a, b) << 32 | std::max(a, b)).second)
          body->appendLink(static_cast<int>(a), static_cast<int>(b), nullptr, /*bcheckexist=*/false);
      }
  }
  r.nodes = body->m_nodes.size();
  r.tetras = body->m_tetras.size();
  r.links = body->m_links.size();
  r.faces = body->m_faces.size();
  if (r.nodes != static_cast<int>(m.vertices_lps_mm.size()) || r.tetras != static_cast<int>(m.tets.size())) {
    delete body;
    return r;
  }
  for (int i = 0; i < r.nodes; ++i)
    for (int k = 0; k < 3; ++k)
      r.max_initial_offset_mm =
          std::max(r.max_initial_offset_mm, std::abs(double(body->m_nodes[i].m_x[k]) - m.vertices_lps_mm[i][k]));
  body->scale(btVector3(1e-3, 1e-3, 1e-3));  // mm -> m
  btSoftBody::Material* mat = body->m_materials[0];
  mat->m_kLST = 0.8;  // linear (link) stiffness in [0, 1]
  mat->m_kVST = 0.8;  // volume stiffness in [0, 1]
  body->m_cfg.piterations = piterations;
  body->m_cfg.kDP = 0.05;        // damping
  body->m_cfg.kVC = 1.0;         // volume conservation
  body->setVolumeDensity(1060);  // kg/m^3 over the tets
  double zmin = 1e300, zmax = -1e300;
  for (const Vec3& p : m.vertices_lps_mm) zmin = std::min(zmin, p[2]), zmax = std::max(zmax, p[2]);
  std::vector<bool> fixed(m.vertices_lps_mm.size(), false);
  for (std::size_t i = 0; i < fixed.size(); ++i)
    if (m.vertices_lps_mm[i][2] >= zmax - 0.1 * (zmax - zmin)) {
      fixed[i] = true;
      body->setMass(static_cast<int>(i), 0);
      ++r.fixed;
    }
  const auto position_mm = [&](std::size_t i) {
    const btVector3& p = body->m_nodes[static_cast<int>(i)].m_x;
    return 1e3 * Vec3{double(p.x()), double(p.y()), double(p.z())};
  };
  std::vector<Vec3> start(m.vertices_lps_mm.size());  // Bullet's own (float) start positions
  for (std::size_t i = 0; i < start.size(); ++i) start[i] = position_mm(i);
  world.addSoftBody(body);
  const auto t0 = std::chrono::steady_clock::now();
  for (int s = 0; s < steps; ++s) world.stepSimulation(dt_s, 1, dt_s);
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::vector<Vec3> x(m.vertices_lps_mm.size());
  double dz = 0;
  int free_nodes = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    x[i] = position_mm(i);
    for (int k = 0; k < 3; ++k) r.finite = r.finite && std::isfinite(x[i][k]);
    const double dist = norm(x[i] - start[i]);
    r.max_displacement_mm = std::max(r.max_displacement_mm, dist);
    if (fixed[i]) r.max_fixed_displacement_mm = std::max(r.max_fixed_displacement_mm, dist);
    if (!fixed[i]) dz += x[i][2] - start[i][2], ++free_nodes;
  }
  r.mean_free_dz_mm = free_nodes ? dz / free_nodes : 0;
  r.min_volume_ratio = 1e300;
  const auto& X0 = m.vertices_lps_mm;
  for (const auto& t : m.tets) {
    const double v = dot(cross(x[t[1]] - x[t[0]], x[t[2]] - x[t[0]]), x[t[3]] - x[t[0]]);
    const double v0 = dot(cross(X0[t[1]] - X0[t[0]], X0[t[2]] - X0[t[0]]), X0[t[3]] - X0[t[0]]);
    if (!(v > 0)) r.inverted_tets.push_back(static_cast<std::size_t>(&t - m.tets.data()));
    r.inverted += !(v > 0);
    r.min_volume_ratio = std::min(r.min_volume_ratio, v / v0);
  }
  world.removeSoftBody(body);
  delete body;
  return r;
}

}  // namespace psm::volume_test
