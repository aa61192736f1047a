// METHOD.md §3 steps 2-4 on one quad-sphere: displacement averaging (eq. 3.1), flip detection (eq. 3.2), contour run
// handling and self-intersection avoidance (hash grid checked against an all-pairs reference).
#include <algorithm>
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>
#include <set>

#include "pipeline/errors.h"
#include "stages/segment/displacement.h"
#include "stages/segment/quad_sphere.h"
#include "stages/segment/self_intersection.h"

using namespace psm;

namespace {

const Vec3 kStepCentre{5, -3, 2};

//! Positions on a sphere of radius r0 and targets on the concentric sphere of radius r1 (a uniform inflation).
MeshState inflation(const QuadSphere& s, double r0, double r1) {
  std::vector<Vec3> P = place_sphere(s, kStepCentre, r0);
  std::vector<Vec3> T = place_sphere(s, kStepCentre, r1);
  return make_mesh_state(P, std::vector<std::optional<Vec3>>(T.begin(), T.end()));
}

std::int32_t face_vertex(const QuadSphere& s, int face, int i, int j) { return (face * s.side + i) * s.side + j; }

void expect_vec(const Vec3& got, const Vec3& want) {
  for (int a = 0; a < 3; ++a) CHECK(got[a] == Approx(want[a]).margin(1e-12));
}

std::vector<std::int32_t> flagged(const std::vector<std::uint8_t>& f) {
  std::vector<std::int32_t> out;
  for (std::size_t i = 0; i < f.size(); ++i)
    if (f[i]) out.push_back(static_cast<std::int32_t>(i));
  return out;
}

//! The all-pairs reference of find_self_intersections (same predicate, no grid).
SelfIntersectionResult all_pairs_self_intersections(const QuadSphere& s, const MeshState& st, double tau,
                                                    IntersectionMarking marking = IntersectionMarking::BothEnds) {
  SelfIntersectionResult r;
  const auto n = static_cast<std::int32_t>(st.positions.size());
  std::vector<std::uint8_t> marked(n, 0);
  for (std::int32_t i = 0; i < n; ++i) {
    if (!st.targets[i] || st.labels[i] == VertexLabel::Static) continue;
    const Vec3& vi = st.positions[i];
    const Vec3& ti = *st.targets[i];
    const double r2 = dot(ti - vi, ti - vi);
    if (!(r2 > 0)) continue;
    for (std::int32_t k = 0; k < n; ++k) {
      if (k == i || std::find(s.neighbours[i].begin(), s.neighbours[i].end(), k) != s.neighbours[i].end()) continue;
      const Vec3 tk = st.targets[k] ? *st.targets[k] : st.positions[k];
      const Vec3 d0 = st.positions[k] - vi, d1 = tk - vi;
      if (!(dot(d0, d0) < r2) && !(dot(d1, d1) < r2)) continue;
      ++r.candidates_tested;
      if (!is_flipping_pair(vi, st.positions[k], ti, tk, tau)) continue;
      r.pairs.emplace_back(i, k);
      marked[i] = 1;
      if (marking == IntersectionMarking::BothEnds && st.labels[k] != VertexLabel::Static) marked[k] = 1;
    }
  }
  for (std::int32_t v = 0; v < n; ++v)
    if (marked[v]) r.vertices.push_back(v);
  return r;
}

//! A jittered sphere with noisy targets: 20 % solitary, 2 % static, `shot` (a fraction) shot through the mesh.
MeshState random_fixture(const QuadSphere& s, unsigned seed, double shot) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0), u01(0.0, 1.0);
  const double R = 10.0;
  const double edge = R * 1.5707963 / s.side;
  std::vector<Vec3> P = place_sphere(s, kStepCentre, R);
  std::vector<std::optional<Vec3>> T(P.size());
  for (std::size_t i = 0; i < P.size(); ++i) {
    const Vec3& n = s.unit_positions[i];
    P[i] = P[i] + Vec3{0.2 * edge * u(rng), 0.2 * edge * u(rng), 0.2 * edge * u(rng)};
    const double roll = u01(rng);
    if (roll < 0.2) continue;  // solitary
    if (roll < 0.2 + shot) {
      T[i] = kStepCentre + (-R * (1.0 + u01(rng))) * n;  // through the centre, out the other side
      continue;
    }
    T[i] = P[i] + (3.0 * edge * (u01(rng) - 0.3)) * n +
           Vec3{0.6 * edge * u(rng), 0.6 * edge * u(rng), 0.6 * edge * u(rng)};
  }
  MeshState st = make_mesh_state(P, T);
  for (std::size_t i = 0; i < P.size(); ++i)
    if (st.targets[i] && u01(rng) < 0.02) {
      st.labels[i] = VertexLabel::Static;
      st.targets[i] = st.positions[i];
    }
  return st;
}

void expect_same(const SelfIntersectionResult& a, const SelfIntersectionResult& b) {
  CHECK(a.vertices == b.vertices);
  CHECK(a.pairs == b.pairs);
  CHECK(a.candidates_tested == b.candidates_tested);
}

}  // namespace

// ------------------------------------------------------------------------------------------------ eq. 3.1 averaging

TEST_CASE("averaging: eq. 3.1 on a patch, hand-computed", "[segment]") {
  const QuadSphere s = make_quad_sphere(4);
  const std::int32_t c = face_vertex(s, 0, 1, 1);  // interior of face 0: its 4 neighbours are on the face
  const auto nb = s.neighbours[c];
  // Integer positions so every difference is exact.
  std::vector<Vec3> P(s.unit_positions.size());
  for (std::size_t i = 0; i < P.size(); ++i)
    P[i] = {std::round(8 * s.unit_positions[i][0]), std::round(8 * s.unit_positions[i][1]) + 100,
            std::round(8 * s.unit_positions[i][2])};
  std::vector<std::optional<Vec3>> T(P.size());
  T[c] = P[c] + Vec3{3, 0, 0};
  T[nb[0]] = P[nb[0]] + Vec3{0, 6, 0};
  T[nb[2]] = P[nb[2]] + Vec3{0, 0, 9};
  const MeshState st = make_mesh_state(P, T);
  const MeshState out = average_displacements(s, st);

  // c: own + 2 of its 4 neighbours, N = 2: v + (3, 6, 9) / 3.
  REQUIRE(out.targets[c]);
  expect_vec(*out.targets[c], P[c] + Vec3{1, 2, 3});
  CHECK(out.labels[c] == VertexLabel::Free);
  // nb[0]: its only neighbour with a target is c (nb[0] and nb[2] are opposite across c): (d_nb0 + d_c) / 2.
  expect_vec(*out.targets[nb[0]], P[nb[0]] + Vec3{1.5, 3, 0});
  expect_vec(*out.targets[nb[2]], P[nb[2]] + Vec3{1.5, 0, 4.5});
  // Solitary nb[1]: one neighbour (c) with a target, N = 1 -> v + d_c / 1; it becomes Free.
  REQUIRE(out.targets[nb[1]]);
  expect_vec(*out.targets[nb[1]], P[nb[1]] + Vec3{3, 0, 0});
  CHECK(out.labels[nb[1]] == VertexLabel::Free);
  CHECK(st.labels[nb[1]] == VertexLabel::Solitary);
  // A solitary vertex without any neighbour target stays solitary.
  const std::int32_t far = face_vertex(s, 1, 2, 2);
  CHECK_FALSE(out.targets[far]);
  CHECK(out.labels[far] == VertexLabel::Solitary);
  // Positions never change.
  CHECK(out.positions == st.positions);
}

TEST_CASE("averaging: solitary vertex gets the neighbours' mean; static vertices neither contribute nor change",
          "[segment]") {
  const QuadSphere s = make_quad_sphere(6);
  const std::int32_t c = face_vertex(s, 3, 2, 3);
  const auto nb = s.neighbours[c];
  std::vector<Vec3> P = place_sphere(s, kStepCentre, 10.0);
  std::vector<std::optional<Vec3>> T(P.size());
  T[nb[0]] = P[nb[0]] + Vec3{2, 0, 0};
  T[nb[1]] = P[nb[1]] + Vec3{0, 4, 0};
  T[nb[3]] = P[nb[3]] + Vec3{1, 2, 6};
  MeshState st = make_mesh_state(P, T);
  MeshState out = average_displacements(s, st);
  // N = 3, solitary: v + (3, 6, 6) / 3.
  REQUIRE(out.targets[c]);
  expect_vec(*out.targets[c], P[c] + Vec3{1, 2, 2});

  // Make nb[3] static (its target = a restored position far away): c now averages nb[0] and nb[1] only, N = 2.
  st.labels[nb[3]] = VertexLabel::Static;
  st.targets[nb[3]] = P[nb[3]] + Vec3{50, 50, 50};
  out = average_displacements(s, st);
  expect_vec(*out.targets[c], P[c] + Vec3{1, 2, 0});
  CHECK(out.labels[nb[3]] == VertexLabel::Static);
  CHECK(*out.targets[nb[3]] == *st.targets[nb[3]]);

  // The label/target invariant is checked.
  MeshState bad = st;
  bad.labels[c] = VertexLabel::Free;  // Free without a target
  CHECK_THROWS_AS(average_displacements(s, bad), InvalidInput);
  bad = st;
  bad.positions.pop_back();
  CHECK_THROWS_AS(average_displacements(s, bad), InvalidInput);
}

TEST_CASE("averaging: a uniform inflation is a fixed point", "[segment]") {
  const QuadSphere s = make_quad_sphere(8);
  const MeshState st = inflation(s, 10.0, 12.0);
  const MeshState out = average_displacements(s, st);
  double worst = 0;  // tangential parts cancel only approximately on the curved grid: bounded, not zero
  for (std::size_t i = 0; i < st.positions.size(); ++i) worst = std::max(worst, norm(*out.targets[i] - *st.targets[i]));
  CHECK(worst < 0.05 * 2.0);
}

// --------------------------------------------------------------------------------------------- eq. 3.2 flip detection

TEST_CASE("flips: eq. 3.2 pair test and its boundary value", "[segment]") {
  const Vec3 vi{1, 0, 0}, vj{0, 0, 0};
  const Vec3 ti{3, 4, 7}, tj{0, 0, 7};           // cos = 3/5 exactly
  CHECK(is_flipping_pair(vi, vj, ti, tj, 0.6));  // <= tau flips: the boundary value flips
  CHECK_FALSE(is_flipping_pair(vi, vj, ti, tj, std::nextafter(0.6, 0.0)));
  CHECK_FALSE(is_flipping_pair(vi, vj, ti, tj, 0.4));
  CHECK(is_flipping_pair(vi, vj, ti, tj, std::nextafter(0.6, 1.0)));
  // Orthogonal: cos = 0.
  CHECK(is_flipping_pair(vi, vj, Vec3{0, 2, 0}, Vec3{0, 0, 0}, 0.0));
  CHECK_FALSE(is_flipping_pair(vi, vj, Vec3{0, 2, 0}, Vec3{0, 0, 0}, -1e-300));
  // Reversed and degenerate edges.
  CHECK(is_flipping_pair(vi, vj, vj, vi, 0.4));
  CHECK(is_flipping_pair(vi, vj, ti, ti, 0.4));  // targets coincide: no direction
  CHECK(is_flipping_pair(vi, vi, ti, tj, -1.0));
  CHECK_FALSE(is_flipping_pair(vi, vj, vi, vj, 0.4));
}

TEST_CASE("flips: uniform inflation has none; two swapped neighbours both flip", "[segment]") {
  for (int side : {4, 8, 16}) {
    const QuadSphere s = make_quad_sphere(side);
    MeshState st = inflation(s, 10.0, 12.0);
    CHECK(flagged(detect_flips(s, st, {})).empty());
    CHECK(flagged(detect_flips(s, st, {.tau = 0.999})).empty());

    const std::int32_t a = face_vertex(s, 2, side / 2, side / 2);
    const std::int32_t b = s.neighbours[a][0];  // predecessor of a on a's first ring
    std::swap(st.targets[a], st.targets[b]);
    const std::vector<std::int32_t> f = flagged(detect_flips(s, st, {}));
    CHECK(f == std::vector<std::int32_t>{std::min(a, b), std::max(a, b)});

    // Run handling: {b, a} is a run of 2 on the first ring, b comes first -> b is kept, a loses its target. On the
    // other rings each is a run of 1.
    const FlipRunResult runs = resolve_flip_runs(s, st, detect_flips(s, st, {}));
    CHECK(runs.kept == std::vector<std::int32_t>{b});
    CHECK(runs.dropped == std::vector<std::int32_t>{a});
    CHECK(runs.state.labels[b] == VertexLabel::Flipping);
    CHECK(runs.state.targets[b]);
    CHECK(runs.state.labels[a] == VertexLabel::Solitary);
    CHECK_FALSE(runs.state.targets[a]);
    CHECK_NOTHROW(validate_mesh_state(s, runs.state, "test"));

    // Solitary neighbours are not tested: make b solitary, nothing flips.
    MeshState st2 = st;
    st2.targets[b].reset();
    st2.labels[b] = VertexLabel::Solitary;
    st2.targets[a] = place_sphere(s, kStepCentre, 12.0)[a];
    CHECK(flagged(detect_flips(s, st2, {})).empty());
    // A static end is tested but not flagged.
    MeshState st3 = st;
    st3.labels[b] = VertexLabel::Static;
    CHECK(flagged(detect_flips(s, st3, {})) == std::vector<std::int32_t>{a});
  }
  const QuadSphere s = make_quad_sphere(4);
  CHECK_THROWS_AS(detect_flips(s, inflation(s, 1, 2), {.tau = 1.0}), InvalidInput);
  CHECK_THROWS_AS(detect_flips(s, inflation(s, 1, 2), {.tau = std::nan("")}), InvalidInput);
}

// -------------------------------------------------------------------------------------------- contour run handling

TEST_CASE("flip runs: centres of runs of length 1, 3, 4 and a wrap-around run", "[segment]") {
  // 24 positions: runs {4}, {7,8,9}, {12..15} and the wrap-around run {22,23,0,1}.
  std::vector<std::uint8_t> f(24, 0);
  for (int p : {4, 7, 8, 9, 12, 13, 14, 15, 22, 23, 0, 1}) f[p] = 1;
  const std::vector<std::int32_t> expected{4, 8, 13, 23};  // 4: L=1; 8: middle of 3; 13, 23: earlier middle of 4
  CHECK(flagged(ring_run_centres(f)) == expected);

  // Wrap-around run of 5 (21..1) -> 23; a single non-flipping position bounds a run of 5 on a ring of 6.
  std::vector<std::uint8_t> g(24, 0);
  for (int p : {21, 22, 23, 0, 1}) g[p] = 1;
  CHECK(flagged(ring_run_centres(g)) == std::vector<std::int32_t>{23});
  std::vector<std::uint8_t> h{1, 1, 0, 1, 1, 1};
  CHECK(flagged(ring_run_centres(h)) == std::vector<std::int32_t>{5});  // run 3,4,5,0,1
  // Run of 2: the earlier one; whole ring flipping: nothing kept; nothing flipping: nothing kept.
  CHECK(flagged(ring_run_centres({0, 1, 1, 0})) == std::vector<std::int32_t>{1});
  CHECK(flagged(ring_run_centres({1, 0, 0, 1})) == std::vector<std::int32_t>{3});
  CHECK(flagged(ring_run_centres(std::vector<std::uint8_t>(8, 1))).empty());
  CHECK(flagged(ring_run_centres(std::vector<std::uint8_t>(8, 0))).empty());
  CHECK(ring_run_centres({}).empty());

  // The same pattern on a real ring of a side-6 sphere (4 * 6 = 24 vertices); the other ring of each flagged vertex
  // meets this ring only at that vertex and one more that is far away, so it is a run of 1 there.
  const QuadSphere s = make_quad_sphere(6);
  const MeshState st = inflation(s, 10.0, 11.0);
  const auto& ring = s.rings[7];
  REQUIRE(ring.size() == 24);
  std::vector<std::uint8_t> flips(s.unit_positions.size(), 0);
  for (std::size_t p = 0; p < ring.size(); ++p) flips[ring[p]] = f[p];
  const FlipRunResult r = resolve_flip_runs(s, st, flips);
  std::set<std::int32_t> want_kept;
  for (int p : expected) want_kept.insert(ring[p]);
  CHECK(std::set<std::int32_t>(r.kept.begin(), r.kept.end()) == want_kept);
  CHECK(r.kept.size() + r.dropped.size() == 12);
  for (std::int32_t v : r.dropped) CHECK_FALSE(r.state.targets[v]);

  // Whole ring flipping: every vertex of it loses its target.
  std::vector<std::uint8_t> all(s.unit_positions.size(), 0);
  for (std::int32_t v : ring) all[v] = 1;
  const FlipRunResult w = resolve_flip_runs(s, st, all);
  CHECK(w.kept.empty());
  CHECK(w.dropped.size() == 24);
}

TEST_CASE("flip runs: a 3 x 3 flipping patch keeps its centre only; flags without target are ignored", "[segment]") {
  const QuadSphere s = make_quad_sphere(8);
  MeshState st = inflation(s, 10.0, 11.0);
  std::vector<std::uint8_t> flips(s.unit_positions.size(), 0);
  for (int i = 2; i <= 4; ++i)
    for (int j = 2; j <= 4; ++j) flips[face_vertex(s, 4, i, j)] = 1;
  FlipRunResult r = resolve_flip_runs(s, st, flips);
  CHECK(r.kept == std::vector<std::int32_t>{face_vertex(s, 4, 3, 3)});
  CHECK(r.dropped.size() == 8);

  // A flagged vertex without a target counts as non-flipping. Making the centre solitary splits row i = 3 and column
  // j = 3 into runs of 1, so the 4 edge midpoints (2,3), (4,3), (3,2), (3,4) are centres of both their runs (of 3 on
  // the other ring) and are kept; the 4 corners are ends of both their runs and are dropped.
  const std::int32_t centre = face_vertex(s, 4, 3, 3);
  st.targets[centre].reset();
  st.labels[centre] = VertexLabel::Solitary;
  r = resolve_flip_runs(s, st, flips);
  std::vector<std::int32_t> mids{face_vertex(s, 4, 2, 3), face_vertex(s, 4, 4, 3), face_vertex(s, 4, 3, 2),
                                 face_vertex(s, 4, 3, 4)};
  std::sort(mids.begin(), mids.end());
  CHECK(r.kept == mids);
  CHECK(r.dropped.size() == 4);
  CHECK_FALSE(r.state.targets[centre]);
  CHECK_THROWS_AS(resolve_flip_runs(s, st, std::vector<std::uint8_t>(3, 0)), InvalidInput);
}

// ------------------------------------------------------------------------------------------- self-intersection (§3.4)

TEST_CASE("self-intersection: inflation is clean; a vertex pushed through the far side is caught", "[segment]") {
  const QuadSphere s = make_quad_sphere(16);
  MeshState st = inflation(s, 10.0, 15.0);
  SelfIntersectionResult r = find_self_intersections(s, st, {});
  CHECK(r.vertices.empty());
  CHECK(r.candidates_tested > 0);  // balls of radius 5 hold many non-neighbours, and they all pass
  CHECK(r.cell_size_mm == Approx(5.0));

  st = inflation(s, 10.0, 10.5);
  const std::int32_t v = face_vertex(s, 1, 5, 9);
  st.targets[v] = kStepCentre + (-13.0) * s.unit_positions[v];  // through the centre, 3 mm out of the opposite side
  r = find_self_intersections(s, st, {});
  CHECK(std::binary_search(r.vertices.begin(), r.vertices.end(), v));
  // Its ball (radius 23 mm) holds the whole mesh and every pair (v, k) fails: cos = -2.5 (1 - cos theta) / |..| < 0.
  // With BothEnds every vertex but v's 4 neighbours is marked; all failing pairs are v's.
  for (const auto& [i, k] : r.pairs) CHECK(i == v);
  CHECK(r.vertices.size() == s.unit_positions.size() - 4);
  expect_same(r, all_pairs_self_intersections(s, st, 0.4));
  const SelfIntersectionResult owner = find_self_intersections(s, st, {.marking = IntersectionMarking::BallOwner});
  CHECK(owner.vertices == std::vector<std::int32_t>{v});
  CHECK(owner.pairs == r.pairs);
  expect_same(owner, all_pairs_self_intersections(s, st, 0.4, IntersectionMarking::BallOwner));

  const MeshState marked = mark_mesh_intersecting(st, r.vertices);
  CHECK(marked.labels[v] == VertexLabel::MeshIntersecting);
  CHECK_FALSE(marked.targets[v]);
  CHECK_NOTHROW(validate_mesh_state(s, marked, "test"));
  std::vector<Vec3> delta(s.unit_positions.size(), Vec3{1, 1, 1});
  zero_mesh_intersecting_deltas(marked, delta);
  CHECK(delta[v] == Vec3{0, 0, 0});
  CHECK(delta[(v + 1) % delta.size()] == Vec3{1, 1, 1});
  CHECK_THROWS_AS(mark_mesh_intersecting(st, {-1}), InvalidInput);
  CHECK_THROWS_AS(find_self_intersections(s, st, {.cell_size_mm = -1.0}), InvalidInput);
  CHECK_THROWS_AS(find_self_intersections(s, st, {.tau = 1.5}), InvalidInput);
}

TEST_CASE("self-intersection: hash grid equals the all-pairs reference on random fixtures, any thread count",
          "[segment]") {
  std::int64_t total_vertices = 0, total_candidates = 0;
  std::int64_t calm_both = 0, calm_owner = 0, calm_total = 0, shot_both = 0, shot_owner = 0, shot_total = 0;
  for (int side : {8, 16}) {
    const QuadSphere s = make_quad_sphere(side);
    for (unsigned seed = 0; seed < 20; ++seed) {
      const MeshState st = random_fixture(s, 1000u * side + seed, seed % 2 ? 0.01 : 0.0);
      const SelfIntersectionResult ref = all_pairs_self_intersections(s, st, 0.4);
      const SelfIntersectionResult one = find_self_intersections(s, st, {.threads = 1});
      const SelfIntersectionResult two = find_self_intersections(s, st, {.threads = 2});
      expect_same(one, ref);
      expect_same(two, one);
      const SelfIntersectionResult owner_ref = all_pairs_self_intersections(s, st, 0.4, IntersectionMarking::BallOwner);
      expect_same(find_self_intersections(s, st, {.marking = IntersectionMarking::BallOwner, .threads = 2}), owner_ref);
      (seed % 2 ? shot_owner : calm_owner) += static_cast<std::int64_t>(owner_ref.vertices.size());
      (seed % 2 ? shot_both : calm_both) += static_cast<std::int64_t>(ref.vertices.size());
      (seed % 2 ? shot_total : calm_total) += static_cast<std::int64_t>(st.positions.size());
      CHECK(two.cell_size_mm == one.cell_size_mm);
      total_vertices += static_cast<std::int64_t>(ref.vertices.size());
      total_candidates += ref.candidates_tested;
      if (seed < 3) {  // tiny cells (many cells per ball, the scan-all fallback) and one huge cell give the same
        expect_same(find_self_intersections(s, st, {.cell_size_mm = 1e-3, .threads = 2}), ref);
        expect_same(find_self_intersections(s, st, {.cell_size_mm = 1e3}), ref);
      }
    }
  }
  CHECK(calm_owner > 0);
  CHECK(calm_both < calm_total / 2);
  CHECK(total_candidates > total_vertices);
  WARN("random fixtures: " << total_vertices << " mesh-intersecting vertices, " << total_candidates
                           << " candidate pairs over 40 fixtures; without shot vertices: both-ends " << calm_both
                           << ", ball-owner " << calm_owner << " of " << calm_total << "; with 1 % shot: both-ends "
                           << shot_both << ", ball-owner " << shot_owner << " of " << shot_total);
}

// ----------------------------------------------------------------------------------------- measurements [.bench]

TEST_CASE("self-intersection: hash grid vs all-pairs timings", "[segment_bench][.bench]") {
  using Clock = std::chrono::steady_clock;
  auto ms = [](Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); };
  for (int side : {24, 64}) {
    const QuadSphere s = make_quad_sphere(side);
    const MeshState st = random_fixture(s, 7u, 0.0);
    for (int threads : {1, 2}) {
      const auto t0 = Clock::now();
      const SelfIntersectionResult r = find_self_intersections(s, st, {.threads = threads});
      WARN("side " << side << " (" << s.unit_positions.size() << " vertices) hash grid, " << threads
                   << " thread(s): " << ms(Clock::now() - t0) << " ms, " << r.candidates_tested << " candidates, "
                   << r.vertices.size() << " marked, cell " << r.cell_size_mm << " mm");
    }
    // Large balls: a uniform inflation by half the radius (every ball holds ~6 % of the mesh, all pairs pass).
    const MeshState big = inflation(s, 10.0, 15.0);
    const auto t1 = Clock::now();
    const SelfIntersectionResult rb = find_self_intersections(s, big, {.threads = 2});
    WARN("side " << side << " inflation 10 -> 15 mm, 2 threads: " << ms(Clock::now() - t1) << " ms, "
                 << rb.candidates_tested << " candidates, " << rb.vertices.size() << " marked");
    const auto t0 = Clock::now();
    const SelfIntersectionResult ref = all_pairs_self_intersections(s, st, 0.4);
    WARN("side " << side << " all-pairs reference: " << ms(Clock::now() - t0) << " ms, " << ref.vertices.size()
                 << " marked");
  }
}
