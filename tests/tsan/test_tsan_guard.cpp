// ThreadSanitizer tests of the intersection guard (stages/segment/intersection_guard.cpp) on its own, on inputs the
// deformation tests rarely produce: many intersecting pairs within and between meshes, a cell size small enough that
// nearly every triangle takes the oversized path, a reused workspace, and several callers at once, each on its own
// per-thread workspace (the default when none is passed) and each running workers of its own.
#include <algorithm>
#include <catch2/catch.hpp>
#include <random>
#include <thread>
#include <vector>

#include "stages/segment/intersection_guard.h"
#include "stages/segment/quad_sphere.h"

using namespace psm;

namespace {

const QuadSphere& sphere12() {
  static const QuadSphere s = make_quad_sphere(12);
  return s;
}

//! Positions of a side-12 quad-sphere at `centre`, radius 10 mm, every vertex jittered by up to `jitter_mm` per axis
//! (a fixed seed: the same fixture every run).
std::vector<Vec3> jittered_sphere(const Vec3& centre, double jitter_mm, unsigned seed) {
  std::vector<Vec3> p = place_sphere(sphere12(), centre, 10.0);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-jitter_mm, jitter_mm);
  for (Vec3& v : p) v = v + Vec3{u(rng), u(rng), u(rng)};
  return p;
}

std::vector<GuardMesh> views(const std::vector<std::vector<Vec3>>& positions) {
  std::vector<GuardMesh> m;
  for (const auto& p : positions) m.push_back({sphere12().triangles, p});
  return m;
}

//! Three overlapping jittered spheres; in the first, one vertex pushed through the far side (self pairs).
std::vector<std::vector<Vec3>> tangled() {
  std::vector<std::vector<Vec3>> p{jittered_sphere({0, 0, 0}, 0.2, 1), jittered_sphere({12, 0, 0}, 0.2, 2),
                                   jittered_sphere({6, 10, 0}, 0.2, 3)};
  p[0][100] = Vec3{0, 0, 0} - 1.5 * p[0][100];
  return p;
}

}  // namespace

TEST_CASE("tsan guard: the same pairs for any thread count, cell size and workspace", "[tsan][guard]") {
  const auto positions = tangled();
  const std::vector<GuardMesh> meshes = views(positions);
  const IntersectionQueryResult one = find_intersecting_triangles(meshes, {.threads = 1});
  REQUIRE(one.pairs.size() > 50);
  const auto self =
      std::count_if(one.pairs.begin(), one.pairs.end(), [](const TrianglePair& p) { return p.mesh_a == p.mesh_b; });
  CHECK(self > 0);
  CHECK(self < static_cast<std::ptrdiff_t>(one.pairs.size()));
  GuardWorkspace reused;
  for (int threads : {2, 4}) {
    INFO(threads << " threads");
    CHECK(find_intersecting_triangles(meshes, {.threads = threads}).pairs == one.pairs);
    CHECK(find_intersecting_triangles(meshes, {.threads = threads}, &reused).pairs == one.pairs);
    // Cells of 0.05 mm: nearly every triangle covers more than 512 cells and is tested against all boxes.
    CHECK(find_intersecting_triangles(meshes, {.cell_size_mm = 0.05, .threads = threads}, &reused).pairs == one.pairs);
  }
}

TEST_CASE("tsan guard: four callers at once, each with workers and its own thread's workspace", "[tsan][guard]") {
  const auto positions = tangled();
  const std::vector<GuardMesh> meshes = views(positions);
  const IntersectionQueryResult one = find_intersecting_triangles(meshes, {.threads = 1});
  std::vector<int> equal(4, 0);
  std::vector<std::thread> callers;
  for (int c = 0; c < 4; ++c)
    callers.emplace_back([&, c] {
      for (int round = 0; round < 3; ++round)
        equal[static_cast<std::size_t>(c)] += find_intersecting_triangles(meshes, {.threads = 2}).pairs == one.pairs;
    });
  for (auto& t : callers) t.join();
  CHECK(equal == std::vector<int>{3, 3, 3, 3});
}

TEST_CASE("tsan guard: revert_until_clean gives the same clean result on 1/2/4 threads", "[tsan][guard]") {
  // Clean before: three disjoint spheres. After: the middle one moved 8 mm into the first, all jittered.
  const std::vector<std::vector<Vec3>> before{place_sphere(sphere12(), {0, 0, 0}, 10.0),
                                              place_sphere(sphere12(), {25, 0, 0}, 10.0),
                                              place_sphere(sphere12(), {50, 0, 0}, 10.0)};
  std::vector<std::vector<Vec3>> moved{jittered_sphere({0, 0, 0}, 0.3, 4), jittered_sphere({17, 0, 0}, 0.3, 5),
                                       jittered_sphere({50, 0, 0}, 0.3, 6)};
  std::vector<std::vector<Vec3>> after1 = moved;
  const GuardResult r1 = revert_until_clean(views(before), after1, {.threads = 1});
  CHECK(r1.rounds >= 1);
  CHECK(r1.total_reverted > 0);
  CHECK(find_intersecting_triangles(views(after1), {.threads = 1}).pairs.empty());
  GuardWorkspace workspace;
  for (int threads : {2, 4}) {
    INFO(threads << " threads");
    std::vector<std::vector<Vec3>> after = moved;
    const GuardResult r = revert_until_clean(views(before), after, {.threads = threads}, &workspace);
    CHECK(after == after1);
    CHECK(r.reverted == r1.reverted);
    CHECK(r.rounds == r1.rounds);
    CHECK(r.pairs_found_first_round == r1.pairs_found_first_round);
  }
}
