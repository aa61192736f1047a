// Intersection guard (stages/segment/intersection_guard.h): exact triangle-pair search and the revert loop, checked
// against CGAL's Polygon_mesh_processing (tests/support/cgal_oracle.h) over fixture families.
#include <algorithm>
#include <catch2/catch.hpp>
#include <chrono>
#include <functional>
#include <cmath>
#include <ctime>
#include <iostream>
#include <random>

#include "pipeline/errors.h"
#include "stages/segment/intersection_guard.h"
#include "stages/segment/quad_sphere.h"
#include "support/cgal_oracle.h"

using namespace psm;
using psm::test::Triangles;

namespace {

using Pairs = std::vector<std::pair<std::int32_t, std::int32_t>>;

struct Mesh {
  Triangles tris;
  std::vector<Vec3> pos;
  GuardMesh view() const { return {tris, pos}; }
};

Mesh sphere(const QuadSphere& s, const Vec3& centre, double radius) {
  return {s.triangles, place_sphere(s, centre, radius)};
}

std::vector<GuardMesh> views(const std::vector<Mesh>& ms) {
  std::vector<GuardMesh> v;
  for (const Mesh& m : ms) v.push_back(m.view());
  return v;
}

std::vector<TrianglePair> find(const std::vector<Mesh>& ms, const IntersectionQueryOptions& o = {}) {
  return find_intersecting_triangles(views(ms), o).pairs;
}

//! The guard's pairs within mesh m / between meshes m < n, in the oracle's format.
Pairs self_pairs(const std::vector<TrianglePair>& ps, std::int32_t m) {
  Pairs out;
  for (const auto& p : ps)
    if (p.mesh_a == m && p.mesh_b == m) out.emplace_back(p.tri_a, p.tri_b);
  return out;
}
Pairs between_pairs(const std::vector<TrianglePair>& ps, std::int32_t m, std::int32_t n) {
  Pairs out;
  for (const auto& p : ps)
    if (p.mesh_a == m && p.mesh_b == n) out.emplace_back(p.tri_a, p.tri_b);
  return out;
}

//! Every mesh and every mesh pair clean according to CGAL.
bool cgal_clean(const std::vector<Mesh>& ms) {
  for (std::size_t m = 0; m < ms.size(); ++m) {
    if (test::cgal_self_intersects(ms[m].pos, ms[m].tris)) return false;
    for (std::size_t n = m + 1; n < ms.size(); ++n)
      if (test::cgal_meshes_intersect(ms[m].pos, ms[m].tris, ms[n].pos, ms[n].tris)) return false;
  }
  return true;
}

//! Regular octahedron with integer coordinates (exact contacts), outward orientation.
Mesh octahedron(const Vec3& c) {
  Mesh m;
  m.pos = {c + Vec3{1, 0, 0},  c + Vec3{-1, 0, 0}, c + Vec3{0, 1, 0},
           c + Vec3{0, -1, 0}, c + Vec3{0, 0, 1},  c + Vec3{0, 0, -1}};
  m.tris = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4}, {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  return m;
}

std::vector<std::int32_t> vertex_neighbours(const QuadSphere& s, std::int32_t v) {
  return {s.neighbours[v].begin(), s.neighbours[v].end()};
}

}  // namespace

TEST_CASE("guard: clean spheres, disjoint spheres and nested spheres have no pairs", "[guard]") {
  for (int side : {2, 5, 32}) {
    const QuadSphere s = make_quad_sphere(side);
    const Mesh m = sphere(s, {1.5, -2, 3}, 10.0);
    const IntersectionQueryResult r = find_intersecting_triangles({m.view()});
    CHECK(r.pairs.empty());
    CHECK(r.candidates_tested > 0);
    CHECK_FALSE(test::cgal_self_intersects(m.pos, m.tris));
  }
  const QuadSphere s = make_quad_sphere(8);
  const std::vector<Mesh> apart = {sphere(s, {0, 0, 0}, 10), sphere(s, {20.5, 0, 0}, 10), sphere(s, {0, 21, 0}, 10)};
  CHECK(find(apart).empty());
  CHECK_FALSE(test::cgal_meshes_intersect(apart[0].pos, apart[0].tris, apart[1].pos, apart[1].tris));
  // Nested without the surfaces meeting: not an intersection (CGAL's default do_intersect agrees; only the
  // bounded-side overlap test calls it one).
  const std::vector<Mesh> nested = {sphere(s, {0, 0, 0}, 10), sphere(s, {0.5, 0, 0}, 5)};
  CHECK(find(nested).empty());
  CHECK_FALSE(test::cgal_meshes_intersect(nested[0].pos, nested[0].tris, nested[1].pos, nested[1].tris));
  CHECK(test::cgal_meshes_overlap(nested[0].pos, nested[0].tris, nested[1].pos, nested[1].tris));
}

TEST_CASE("guard: overlapping spheres give exactly CGAL's pairs between them", "[guard]") {
  const QuadSphere s = make_quad_sphere(8);
  for (double d : {19.0, 12.0, 3.0}) {
    const std::vector<Mesh> ms = {sphere(s, {0, 0, 0}, 10), sphere(s, {d, 0.3, -0.2}, 10)};
    const auto ps = find(ms);
    const Pairs ref = test::cgal_intersecting_pairs_between(ms[0].pos, ms[0].tris, ms[1].pos, ms[1].tris);
    CHECK(!ps.empty());
    CHECK(test::cgal_meshes_intersect(ms[0].pos, ms[0].tris, ms[1].pos, ms[1].tris));
    CHECK(between_pairs(ps, 0, 1) == ref);
    CHECK(self_pairs(ps, 0).empty());
    CHECK(self_pairs(ps, 1).empty());
    CHECK(find(ms, {.between = false}).empty());
  }
}

TEST_CASE("guard: a vertex pushed through the opposite side gives CGAL's self pairs", "[guard]") {
  const QuadSphere s = make_quad_sphere(6);
  Mesh m = sphere(s, {0, 0, 0}, 10);
  m.pos[17] = -1.3 * m.pos[17];
  const auto ps = find({m});
  CHECK(!ps.empty());
  CHECK(test::cgal_self_intersects(m.pos, m.tris));
  CHECK(self_pairs(ps, 0) == test::cgal_self_intersecting_pairs(m.pos, m.tris));
  CHECK(find({m}, {.self = false}).empty());
}

TEST_CASE("guard: fold-overs, on a sphere and exactly coplanar", "[guard]") {
  // A vertex dragged tangentially past a neighbour: its fan folds over the triangles beyond.
  const QuadSphere s = make_quad_sphere(6);
  Mesh m = sphere(s, {0, 0, 0}, 10);
  const std::int32_t v = 40, w = vertex_neighbours(s, v)[0];
  m.pos[v] = m.pos[w] + 0.6 * (m.pos[w] - m.pos[v]);
  const auto ps = find({m});
  CHECK(!ps.empty());
  CHECK(self_pairs(ps, 0) == test::cgal_self_intersecting_pairs(m.pos, m.tris));
  // Pushed inward through the plane of its neighbours: a dent, not an intersection, even past the centre (-0.5); only
  // beyond the far side (-1.3) do its triangles cross the mesh.
  for (double depth : {0.8, 0.3, -0.5, -1.3}) {
    Mesh dent = sphere(s, {0, 0, 0}, 10);
    dent.pos[v] = depth * dent.pos[v];
    const auto dp = find({dent});
    CHECK(dp.empty() == (depth > -1));
    CHECK(self_pairs(dp, 0) == test::cgal_self_intersecting_pairs(dent.pos, dent.tris));
  }
  // Two triangles sharing the edge 0-1 in the plane z = 0: opposite vertices on the same side = fold-over.
  const std::vector<Vec3> flat = {{0, 0, 0}, {4, 0, 0}, {0, 4, 0}, {2, 1, 0}};
  const Triangles two = {{0, 1, 2}, {1, 0, 3}};
  Mesh fold{two, flat};
  CHECK(find({fold}) == std::vector<TrianglePair>{{0, 0, 0, 1}});
  CHECK(test::cgal_self_intersects(fold.pos, fold.tris));
  for (const Vec3& p3 : {Vec3{2, -1, 0}, Vec3{2, 1, 1}, Vec3{2, 1, -1e-9}}) {  // flat, bent up, bent a hair down
    fold.pos[3] = p3;
    CHECK(find({fold}).empty());
    CHECK_FALSE(test::cgal_self_intersects(fold.pos, fold.tris));
  }
}

TEST_CASE("guard: triangles sharing one vertex and touching contacts count as CGAL counts", "[guard]") {
  // One mesh, two triangles sharing vertex 0; the second is moved through a family of exact contacts.
  struct Case {
    std::vector<Vec3> pos;
    bool meet;
  };
  const std::vector<Case> cases = {
      {{{0, 0, 0}, {4, 0, 0}, {0, 4, 0}, {0, 0, 4}, {-4, 0, 4}}, false},    // only the shared vertex
      {{{0, 0, 0}, {4, 0, 0}, {0, 4, 0}, {1, 1, 0}, {1, 1, 4}}, true},      // edge 3-4 touches the first triangle
      {{{0, 0, 0}, {4, 0, 0}, {0, 4, 0}, {1, 1, -2}, {1, 1, 4}}, true},     // edge 3-4 pierces it
      {{{0, 0, 0}, {4, 0, 0}, {0, 4, 0}, {1, 1, 0}, {3, -1, 0}}, true},     // coplanar overlap
      {{{0, 0, 0}, {4, 0, 0}, {0, 4, 0}, {-1, -1, 0}, {-3, 1, 0}}, false},  // coplanar, opposite side
      {{{0, 0, 0}, {4, 0, 0}, {0, 4, 0}, {2, 0, 0}, {2, -3, 0}}, true},     // coplanar, touching along edge 0-1
  };
  for (const Case& c : cases) {
    const Mesh m{{{0, 1, 2}, {0, 3, 4}}, c.pos};
    CHECK(!find({m}).empty() == c.meet);
    CHECK(test::cgal_self_intersects(m.pos, m.tris) == c.meet);
  }
  // Non-adjacent triangles of one mesh meeting at a single point intersect.
  const Mesh point{{{0, 1, 2}, {3, 4, 5}}, {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 0}, {-1, 0, 1}, {0, -1, 1}}};
  CHECK(find({point}) == std::vector<TrianglePair>{{0, 0, 0, 1}});
  CHECK(test::cgal_self_intersects(point.pos, point.tris));
  // Two meshes touching at a vertex, along an edge, face to face; apart by a hair; overlapping.
  for (const Vec3& c : {Vec3{2, 0, 0}, Vec3{1, 1, 0}, Vec3{0.5, 0.5, 1}, Vec3{2 + 1e-9, 0, 0}, Vec3{1.5, 0.1, 0}}) {
    const std::vector<Mesh> ms = {octahedron({0, 0, 0}), octahedron(c)};
    const auto ps = find(ms);
    CHECK(!ps.empty() == test::cgal_meshes_intersect(ms[0].pos, ms[0].tris, ms[1].pos, ms[1].tris));
    CHECK(between_pairs(ps, 0, 1) ==
          test::cgal_intersecting_pairs_between(ms[0].pos, ms[0].tris, ms[1].pos, ms[1].tris));
  }
  CHECK(!find({octahedron({0, 0, 0}), octahedron({2, 0, 0})}).empty());
}

TEST_CASE("guard: huge triangles (far vertices, beyond the float range) are tested against every box", "[guard]") {
  const QuadSphere s = make_quad_sphere(6);
  for (double far : {1e4, 3e6, 1e39}) {
    std::vector<Mesh> ms = {sphere(s, {0, 0, 0}, 10), sphere(s, {25, 0, 0}, 10)};
    ms[0].pos[30] = Vec3{far, 0.5, -0.25};  // slivers through mesh 1
    ms[1].pos[7] = Vec3{-far, 0.1, 0.2};    // and through mesh 0
    const auto ps = find(ms);
    for (std::int32_t m = 0; m < 2; ++m)
      CHECK(self_pairs(ps, m) == test::cgal_self_intersecting_pairs(ms[m].pos, ms[m].tris));
    CHECK(between_pairs(ps, 0, 1) ==
          test::cgal_intersecting_pairs_between(ms[0].pos, ms[0].tris, ms[1].pos, ms[1].tris));
    CHECK(!ps.empty());
  }
}

TEST_CASE("guard: degenerate triangles are reported on their own, like CGAL's self_intersections", "[guard]") {
  Mesh m{{{0, 1, 2}, {0, 3, 1}}, {{0, 0, 0}, {4, 0, 0}, {2, 0, 0}, {2, -3, 1}}};  // triangle 0 is collinear
  CHECK(find({m}) == std::vector<TrianglePair>{{0, 0, 0, 0}});
  CHECK(test::cgal_self_intersecting_pairs(m.pos, m.tris) == Pairs{{0, 0}});
  CHECK(find({m}, {.self = false}).empty());
}

TEST_CASE("guard: random perturbations of small spheres, verdicts and pairs equal CGAL's", "[guard]") {
  int self_hits = 0, between_hits = 0;
  const int seeds = 50;
  for (int seed = 0; seed < seeds; ++seed) {
    std::mt19937 rng(static_cast<unsigned>(seed));
    std::uniform_real_distribution<double> U(-1, 1);
    const QuadSphere s = make_quad_sphere(4 + seed % 5);
    std::vector<Mesh> ms = {sphere(s, {0, 0, 0}, 10), sphere(s, {20.5 + 2 * U(rng), U(rng), U(rng)}, 10)};
    const double jitter = 0.3 + 0.1 * (seed % 10);  // mm, every vertex
    const double kick = 2.0 + 0.5 * (seed % 12);    // mm, a few vertices
    for (Mesh& m : ms) {
      for (Vec3& p : m.pos) p = p + jitter * Vec3{U(rng), U(rng), U(rng)};
      for (int k = 0; k < 3; ++k) {
        Vec3& p = m.pos[rng() % m.pos.size()];
        p = p + kick * Vec3{U(rng), U(rng), U(rng)};
      }
    }
    const auto ps = find(ms, {.threads = 1 + seed % 2});
    for (std::int32_t m = 0; m < 2; ++m) {
      const Pairs ref = test::cgal_self_intersecting_pairs(ms[m].pos, ms[m].tris);
      REQUIRE(self_pairs(ps, m) == ref);
      REQUIRE(ref.empty() != test::cgal_self_intersects(ms[m].pos, ms[m].tris));
      self_hits += !ref.empty();
    }
    const Pairs ref = test::cgal_intersecting_pairs_between(ms[0].pos, ms[0].tris, ms[1].pos, ms[1].tris);
    REQUIRE(between_pairs(ps, 0, 1) == ref);
    REQUIRE(ref.empty() != test::cgal_meshes_intersect(ms[0].pos, ms[0].tris, ms[1].pos, ms[1].tris));
    between_hits += !ref.empty();
  }
  std::cout << "[guard] random family: " << self_hits << " of " << 2 * seeds << " meshes self-intersect, "
            << between_hits << " of " << seeds << " pairs intersect\n";
  CHECK(self_hits > 10);
  CHECK(self_hits < 2 * seeds - 10);
  CHECK(between_hits > 5);
  CHECK(between_hits < seeds - 5);
}

TEST_CASE("guard: any thread count and any cell size give the same pairs", "[guard]") {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> U(-1, 1);
  const QuadSphere s = make_quad_sphere(16);
  std::vector<Mesh> ms;
  for (int m = 0; m < 4; ++m) {
    ms.push_back(sphere(s, {18.0 * (m % 2), 18.0 * (m / 2), U(rng)}, 10));
    for (Vec3& p : ms.back().pos) p = p + 0.2 * Vec3{U(rng), U(rng), U(rng)};
    for (int k = 0; k < 5; ++k) {
      Vec3& p = ms.back().pos[rng() % ms.back().pos.size()];
      p = p + 15.0 * Vec3{U(rng), U(rng), U(rng)};
    }
  }
  const IntersectionQueryResult r1 = find_intersecting_triangles(views(ms), {.threads = 1});
  REQUIRE(r1.pairs.size() > 20);
  for (const IntersectionQueryOptions& o :
       {IntersectionQueryOptions{.threads = 2}, IntersectionQueryOptions{.threads = 3},
        IntersectionQueryOptions{.cell_size_mm = 0.05, .threads = 2},  // nearly every triangle oversized
        IntersectionQueryOptions{.cell_size_mm = 100}}) {
    const IntersectionQueryResult r = find_intersecting_triangles(views(ms), o);
    CHECK(r.pairs == r1.pairs);
    if (o.cell_size_mm == 0) CHECK(r.candidates_tested == r1.candidates_tested);
  }
  const IntersectionQueryResult few = find_intersecting_triangles(views(ms), {.max_pairs = 3});
  CHECK(few.truncated);
  CHECK(few.pairs == std::vector<TrianglePair>(r1.pairs.begin(), r1.pairs.begin() + 3));
  CHECK_FALSE(r1.truncated);
}

TEST_CASE("guard: revert_until_clean ends clean by CGAL and reverts few vertices", "[guard]") {
  std::int64_t total = 0, vertices = 0, rounds = 0, between = 0;
  for (int seed = 0; seed < 12; ++seed) {
    std::mt19937 rng(100u + static_cast<unsigned>(seed));
    std::uniform_real_distribution<double> U(-1, 1);
    const QuadSphere s = make_quad_sphere(6 + seed % 3);
    std::vector<Mesh> before = {sphere(s, {0, 0, 0}, 10), sphere(s, {21, 0, 0}, 10), sphere(s, {10, 18.5, 0}, 10)};
    std::vector<std::vector<Vec3>> after;
    for (const Mesh& m : before) {
      after.push_back(m.pos);
      for (Vec3& p : after.back()) p = p + 0.4 * Vec3{U(rng), U(rng), U(rng)};  // a small step everywhere
      for (int k = 0; k < 4; ++k) {                                             // and a few wild ones
        Vec3& p = after.back()[rng() % after.back().size()];
        p = p + 12.0 * Vec3{U(rng), U(rng), U(rng)};
      }
    }
    after[1][5] = after[0][0] + Vec3{0.5, 0, 0};  // into the neighbour
    const std::vector<std::vector<Vec3>> tentative = after;
    const GuardResult r = revert_until_clean(views(before), after, {.threads = 1 + seed % 2});
    REQUIRE(r.pairs_found_first_round > 0);
    std::vector<Mesh> result = before;
    for (std::size_t m = 0; m < before.size(); ++m) {
      result[m].pos = after[m];
      std::vector<std::uint8_t> rev(after[m].size(), 0);
      for (std::int32_t v : r.reverted[m]) rev[v] = 1;
      REQUIRE(std::is_sorted(r.reverted[m].begin(), r.reverted[m].end()));
      // The contact reverts: sorted, no duplicates, a subset of the reverts.
      const auto& rb = r.reverted_between[m];
      REQUIRE(std::adjacent_find(rb.begin(), rb.end(), std::greater_equal<>()) == rb.end());
      for (std::int32_t v : rb) REQUIRE(rev[v] == 1);
      between += static_cast<std::int64_t>(rb.size());
      for (std::size_t v = 0; v < after[m].size(); ++v)
        REQUIRE(after[m][v] == (rev[v] ? before[m].pos[v] : tentative[m][v]));
      vertices += static_cast<std::int64_t>(after[m].size());
    }
    REQUIRE(cgal_clean(result));
    REQUIRE(find(result).empty());
    total += r.total_reverted;
    rounds += r.rounds;
    // Running it again on the clean result changes nothing.
    const GuardResult again = revert_until_clean(views(before), after);
    CHECK(again.rounds == 0);
    CHECK(again.total_reverted == 0);
  }
  std::cout << "[guard] revert: " << total << " of " << vertices << " vertices reverted in " << rounds
            << " rounds over 12 fixtures, " << between << " of them for contacts\n";
  CHECK(total < vertices / 10);
  CHECK(between > 0);      // every fixture pushes a vertex of mesh 1 into mesh 0
  CHECK(between < total);  // and the wild vertices make self pairs
}

TEST_CASE("guard: a mesh moved into its neighbour is reverted over several rounds, the same for any thread count",
          "[guard]") {
  const QuadSphere s = make_quad_sphere(8);
  const std::vector<Mesh> before = {sphere(s, {0, 0, 0}, 10), sphere(s, {20.5, 0.2, -0.1}, 10)};
  std::vector<std::vector<Vec3>> tentative = {before[0].pos, before[1].pos};
  for (Vec3& p : tentative[1]) p = p + Vec3{-4, 0.3, 0};  // 3.5 mm deep into mesh 0
  GuardWorkspace workspace;
  std::vector<std::vector<Vec3>> after1 = tentative, after2 = tentative;
  const GuardResult r1 = revert_until_clean(views(before), after1, {.threads = 1});
  const GuardResult r2 = revert_until_clean(views(before), after2, {.threads = 2}, &workspace);
  CHECK(r1.rounds >= 2);
  CHECK(r1.reverted == r2.reverted);
  CHECK(r1.rounds == r2.rounds);
  CHECK(after1 == after2);
  CHECK(r1.reverted[0].empty());  // mesh 0 did not move
  // A rigid translation folds nothing: every pair is between the meshes, so every revert is a contact revert.
  CHECK(r1.reverted_between == r1.reverted);
  std::vector<Mesh> result = before;
  result[1].pos = after1[1];
  CHECK(cgal_clean(result));
  std::cout << "[guard] moved into the neighbour: " << r1.pairs_found_first_round << " pairs first, " << r1.rounds
            << " rounds, " << r1.total_reverted << " of " << before[1].pos.size() << " vertices reverted\n";
}

// The later rounds keep the first round's grid and rebuild only the reverted vertices' triangles; a reference loop of
// full searches on fresh workspaces (revert every moved vertex of every intersecting pair until none is left) must
// revert the same vertices in the same number of rounds.
TEST_CASE("guard: the later rounds' kept grid reverts what rounds of full searches revert", "[guard]") {
  std::int64_t rounds_seen = 0;
  for (int seed = 0; seed < 8; ++seed) {
    std::mt19937 rng(100 + seed);
    std::uniform_real_distribution<double> U(-1, 1);
    const QuadSphere s = make_quad_sphere(6 + seed % 3);
    std::vector<Mesh> before;
    for (int m = 0; m < 3; ++m) before.push_back(sphere(s, {22.0 * m, 0.3 * m, 0}, 10));
    std::vector<std::vector<Vec3>> tentative;
    for (std::size_t m = 0; m < before.size(); ++m) {
      tentative.push_back(before[m].pos);
      // meshes 0 and 2 pushed 4 mm into mesh 1 from either side (cascading contact reverts), small noise and a few
      // wild vertices
      const double squeeze = m == 1 ? 0.0 : (m == 0 ? 4.0 : -4.0);
      for (Vec3& p : tentative.back()) p = p + Vec3{squeeze, 0, 0} + 0.3 * Vec3{U(rng), U(rng), U(rng)};
      for (int k = 0; k < 3; ++k) {
        Vec3& p = tentative.back()[rng() % tentative.back().size()];
        p = p + 9.0 * Vec3{U(rng), U(rng), U(rng)};
      }
    }
    std::vector<std::vector<Vec3>> after = tentative;
    const GuardResult r = revert_until_clean(views(before), after, {.threads = 1 + seed % 2});
    // The reference.
    std::vector<Mesh> ref = before;
    for (std::size_t m = 0; m < ref.size(); ++m) ref[m].pos = tentative[m];
    std::vector<std::vector<std::int32_t>> reverted(ref.size());
    int rounds = 0;
    for (;;) {
      GuardWorkspace fresh;
      const IntersectionQueryResult found = find_intersecting_triangles(views(ref), {.threads = 1}, &fresh);
      if (found.pairs.empty()) break;
      ++rounds;
      for (const TrianglePair& p : found.pairs)
        for (const auto& [mesh, t] : {std::pair{p.mesh_a, p.tri_a}, std::pair{p.mesh_b, p.tri_b}})
          for (std::int32_t v : before[mesh].tris[t]) {
            if (ref[mesh].pos[v] == before[mesh].pos[v]) continue;
            ref[mesh].pos[v] = before[mesh].pos[v];
            reverted[mesh].push_back(v);
          }
    }
    for (auto& rv : reverted) std::sort(rv.begin(), rv.end());
    CHECK(r.rounds == rounds);
    CHECK(r.reverted == reverted);
    for (std::size_t m = 0; m < ref.size(); ++m) CHECK(after[m] == ref[m].pos);
    rounds_seen += r.rounds;
  }
  CHECK(rounds_seen >= 16);  // the fixtures do take later rounds
}

TEST_CASE("guard: a reused workspace gives what a fresh one gives", "[guard]") {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> U(-1, 1);
  GuardWorkspace reused;
  for (int round = 0; round < 6; ++round) {
    const QuadSphere s = make_quad_sphere(4 + 3 * (round % 3));
    std::vector<Mesh> ms;
    for (int m = 0; m <= (round * 7) % 4; ++m) {
      ms.push_back(sphere(s, {17.0 * m, U(rng), U(rng)}, 10));
      for (Vec3& p : ms.back().pos) p = p + 0.5 * Vec3{U(rng), U(rng), U(rng)};
    }
    const IntersectionQueryOptions o{.threads = 1 + round % 2, .self = round != 4, .between = round != 5};
    GuardWorkspace fresh;
    const IntersectionQueryResult a = find_intersecting_triangles(views(ms), o, &fresh);
    const IntersectionQueryResult b = find_intersecting_triangles(views(ms), o, &reused);
    const IntersectionQueryResult c = find_intersecting_triangles(views(ms), o);  // the calling thread's workspace
    CHECK(b.pairs == a.pairs);
    CHECK(c.pairs == a.pairs);
    CHECK(b.candidates_tested == a.candidates_tested);
    CHECK(b.certified_vertices == a.certified_vertices);
  }
}

TEST_CASE("guard: revert_until_clean throws InternalError when before is not clean", "[guard]") {
  const QuadSphere s = make_quad_sphere(4);
  const std::vector<Mesh> before = {sphere(s, {0, 0, 0}, 10), sphere(s, {15, 0, 0}, 10)};
  std::vector<std::vector<Vec3>> after = {before[0].pos, before[1].pos};
  for (Vec3& p : after[0]) p = p + Vec3{-0.1, 0, 0};
  REQUIRE_THROWS_AS(revert_until_clean(views(before), after), InternalError);
  after = {before[0].pos, before[1].pos};
  for (Vec3& p : after[1]) p = p + Vec3{0, 0, 0.01};  // mesh 1 moves a little: its reverts lead back to the overlap
  REQUIRE_THROWS_WITH(revert_until_clean(views(before), after),
                      Catch::Contains("before the step is not intersection-free") && Catch::Contains("mesh 1"));
  // Nothing moved: no triangle is tested (pairs of unmoved triangles lie at `before`, trusted clean), `after` stays.
  after = {before[0].pos, before[1].pos};
  const GuardResult r = revert_until_clean(views(before), after);
  CHECK(r.rounds == 0);
  CHECK(r.pairs_found_first_round == 0);
}

TEST_CASE("guard: pairs of unmoved triangles are skipped without changing what is reverted", "[guard]") {
  // Two spheres that touch after a step: mesh 0 moves toward mesh 1, which stays. The first round tests only pairs
  // with a triangle of mesh 0 (every triangle of mesh 1 is unmoved), and the reverts equal those of the same step
  // given as a full search over all pairs by find_intersecting_triangles.
  const QuadSphere s = make_quad_sphere(6);
  const std::vector<Mesh> before = {sphere(s, {0, 0, 0}, 10), sphere(s, {20.5, 0, 0}, 10)};
  std::vector<std::vector<Vec3>> after = {before[0].pos, before[1].pos};
  for (Vec3& p : after[0]) p = p + Vec3{1.0, 0, 0};
  std::vector<Mesh> moved = before;
  moved[0].pos = after[0];
  const std::vector<TrianglePair> all = find(moved);
  REQUIRE_FALSE(all.empty());
  const GuardResult r = revert_until_clean(views(before), after);
  CHECK(r.pairs_found_first_round == static_cast<std::int64_t>(all.size()));
  CHECK(r.rounds >= 1);
  CHECK_FALSE(r.reverted[0].empty());
  CHECK(r.reverted[1].empty());  // mesh 1 did not move: nothing of it to revert
  moved[0].pos = after[0];
  CHECK(find(moved).empty());
}

TEST_CASE("guard: bad input is rejected with the offending value", "[guard]") {
  const QuadSphere s = make_quad_sphere(3);
  Mesh m = sphere(s, {0, 0, 0}, 5);
  Mesh bad = m;
  bad.tris[7] = {0, 1, static_cast<std::int32_t>(m.pos.size())};
  REQUIRE_THROWS_WITH(find({bad}), Catch::Contains("triangle 7") && Catch::Contains("outside [0, 54)"));
  bad = m;
  bad.tris[2] = {4, 9, 4};
  REQUIRE_THROWS_WITH(find({bad}), Catch::Contains("triangle 2 repeats a vertex index"));
  bad = m;
  bad.pos[11][1] = std::nan("");
  REQUIRE_THROWS_WITH(find({m, bad}), Catch::Contains("mesh 1 vertex 11 has a non-finite position"));
  REQUIRE_THROWS_AS(find({m}, {.cell_size_mm = -1}), InvalidInput);
  REQUIRE_THROWS_AS(find({m}, {.cell_size_mm = INFINITY}), InvalidInput);
  REQUIRE_THROWS_WITH(find({m}, {.threads = -2}), Catch::Contains("threads = -2"));
  std::vector<std::vector<Vec3>> after = {m.pos};
  REQUIRE_THROWS_WITH(revert_until_clean({m.view(), m.view()}, after), Catch::Contains("1 meshes after, 2 before"));
  after[0].pop_back();
  REQUIRE_THROWS_WITH(revert_until_clean({m.view()}, after), Catch::Contains("mesh 0 has 53 positions after, 54"));
  after = {m.pos};
  after[0][3][0] = INFINITY;
  REQUIRE_THROWS_AS(revert_until_clean({m.view()}, after), InvalidInput);
  CHECK(find({}).empty());
  CHECK(revert_until_clean({}, after = {}).rounds == 0);
}

TEST_CASE("guard: timing, 4 side-32 spheres", "[guard_bench][.bench]") {
  const QuadSphere s = make_quad_sphere(32);
  std::vector<Mesh> ms;
  for (int m = 0; m < 4; ++m) ms.push_back(sphere(s, {41.0 * (m % 2), 41.0 * (m / 2), 0}, 20));
  //! Best wall time of `reps` runs and the process CPU time of that run.
  auto time_ms = [](const auto& fn) {
    double best = 1e300, cpu_of_best = 0;
    for (int rep = 0; rep < 40; ++rep) {
      const std::clock_t c0 = std::clock();
      const auto t0 = std::chrono::steady_clock::now();
      fn();
      const double wall = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      if (wall < best) best = wall, cpu_of_best = 1000.0 * static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
    }
    return std::pair{best, cpu_of_best};
  };
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(-1, 1);
  std::vector<Mesh> jittered = ms;  // no exact symmetries left (the clean spheres have exactly coplanar quadruples)
  for (Mesh& m : jittered)
    for (Vec3& p : m.pos) p = p + 0.02 * Vec3{U(rng), U(rng), U(rng)};
  GuardWorkspace workspace;
  for (const auto* fixture : {&ms, &jittered})
    for (int t : {1, 2})
      for (bool reuse : {false, true}) {
        IntersectionQueryResult r;
        const auto [wall, cpu] = time_ms([&] {
          GuardWorkspace fresh;
          r = find_intersecting_triangles(views(*fixture), {.threads = t}, reuse ? &workspace : &fresh);
        });
        std::cout << "[guard] timing: 4 x " << s.triangles.size()
                  << (fixture == &ms ? " triangles, spheres, threads " : " triangles, jittered 0.02 mm, threads ") << t
                  << (reuse ? ", reused workspace: " : ", fresh workspace: ") << wall << " ms wall (best of 40), "
                  << cpu << " ms cpu; " << r.pairs.size() << " pairs, " << r.candidates_tested << " candidates, "
                  << r.certified_vertices << " certified stars, cell " << r.cell_size_mm << " mm\n";
      }
  std::vector<std::vector<Vec3>> tentative;
  for (const Mesh& m : ms) {
    tentative.push_back(m.pos);
    for (Vec3& p : tentative.back()) p = p + 0.3 * Vec3{U(rng), U(rng), U(rng)};
    for (int k = 0; k < 10; ++k) {
      Vec3& p = tentative.back()[rng() % tentative.back().size()];
      p = p + 8.0 * Vec3{U(rng), U(rng), U(rng)};
    }
  }
  for (int t : {1, 2}) {
    GuardResult g;
    std::vector<std::vector<Vec3>> after;
    const auto [wall, cpu] = time_ms([&] {
      after = tentative;
      g = revert_until_clean(views(ms), after, {.threads = t}, &workspace);
    });
    std::cout << "[guard] timing: revert_until_clean, jittered + 40 wild vertices, threads " << t << ": " << wall
              << " ms wall, " << cpu << " ms cpu; " << g.pairs_found_first_round << " pairs first, " << g.rounds
              << " rounds, " << g.total_reverted << " reverted\n";
  }
}
