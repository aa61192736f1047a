// Quad-sphere and Laplacian-deformation invariants (METHOD.md §1, §3 step 5), over families of sphere sizes.
#include <algorithm>
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <iostream>
#include <map>
#include <numbers>
#include <random>
#include <set>
#include <string>

#include "pipeline/errors.h"
#include "stages/segment/laplacian.h"
#include "stages/segment/quad_sphere.h"
#include "support/test_support.h"

using namespace psm;

namespace {

using Edge = std::pair<std::int32_t, std::int32_t>;

double max_dist(const std::vector<Vec3>& a, const std::vector<Vec3>& b) {
  double d = 0;
  for (std::size_t i = 0; i < a.size(); ++i) d = std::max(d, norm(a[i] - b[i]));
  return d;
}

//! Applies L (uniform weights) to a vector field: the reference the solver's normal equations are checked against.
std::vector<Vec3> apply_L(const QuadSphere& s, const std::vector<Vec3>& X) {
  return laplacian_coordinates(s.neighbours, X);
}

//! Applies L^T: (L^T Y)_j = -Y_j + sum_{i : j in N_i} Y_i / |N_i|.
std::vector<Vec3> apply_Lt(const QuadSphere& s, const std::vector<Vec3>& Y) {
  std::vector<Vec3> out(Y.size());
  for (std::size_t j = 0; j < Y.size(); ++j) out[j] = -1.0 * Y[j];
  for (std::size_t i = 0; i < Y.size(); ++i)
    for (std::int32_t j : s.neighbours[i]) out[j] = out[j] + 0.25 * Y[i];
  return out;
}

double sq_norm(const std::vector<Vec3>& X) {
  double e = 0;
  for (const auto& x : X) e += dot(x, x);
  return e;
}

//! ||L V - delta||^2 + w^2 ||P V - V_p||^2.
double energy(const QuadSphere& s, const std::vector<Vec3>& V, const std::vector<Vec3>& delta,
              const std::vector<Constraint>& C, double w) {
  std::vector<Vec3> r = apply_L(s, V);
  for (std::size_t i = 0; i < r.size(); ++i) r[i] = r[i] - delta[i];
  double e = sq_norm(r);
  for (const auto& c : C) e += w * w * dot(V[c.vertex] - c.target_lps_mm, V[c.vertex] - c.target_lps_mm);
  return e;
}

std::vector<std::int32_t> random_subset(std::int32_t n, double fraction, unsigned seed) {
  std::vector<std::int32_t> all(n);
  for (std::int32_t i = 0; i < n; ++i) all[i] = i;
  std::mt19937 rng(seed);
  std::shuffle(all.begin(), all.end(), rng);
  all.resize(std::max<std::int32_t>(1, static_cast<std::int32_t>(fraction * n)));
  return all;
}

double edge_length_ratio(const QuadSphere& s) {
  double lo = 1e300, hi = 0;
  for (std::size_t v = 0; v < s.neighbours.size(); ++v)
    for (std::int32_t j : s.neighbours[v]) {
      const double l = norm(s.unit_positions[v] - s.unit_positions[j]);
      lo = std::min(lo, l);
      hi = std::max(hi, l);
    }
  return hi / lo;
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------- spheres

TEST_CASE("quad sphere: 6 side^2 unit vertices of degree 4, symmetric adjacency", "[segment]") {
  for (int side = 2; side <= 40; ++side) {
    CAPTURE(side);
    const QuadSphere s = make_quad_sphere(side);
    const auto V = static_cast<std::int32_t>(6 * side * side);
    REQUIRE(s.side == side);
    REQUIRE(static_cast<std::int32_t>(s.unit_positions.size()) == V);
    REQUIRE(static_cast<std::int32_t>(s.neighbours.size()) == V);
    bool ok = true;
    for (std::int32_t v = 0; v < V && ok; ++v) {
      ok = ok && std::abs(norm(s.unit_positions[v]) - 1.0) < 1e-14;
      const auto& nb = s.neighbours[v];
      const std::set<std::int32_t> distinct(nb.begin(), nb.end());
      ok = ok && distinct.size() == 4 && !distinct.count(v);
      for (std::int32_t j : nb) {
        ok = ok && j >= 0 && j < V;
        if (!ok) break;
        const auto& back = s.neighbours[j];
        ok = ok && std::count(back.begin(), back.end(), v) == 1;
      }
      // Documented order: counter-clockwise seen from outside (each consecutive pair turns left about the normal).
      const Vec3& p = s.unit_positions[v];
      for (int k = 0; k < 4 && ok; ++k)
        ok = dot(cross(s.unit_positions[nb[k]] - p, s.unit_positions[nb[(k + 1) % 4]] - p), p) > 0;
    }
    REQUIRE(ok);
  }
}

TEST_CASE("quad sphere: triangulation is a closed, outward, genus-0 2-manifold", "[segment]") {
  for (int side = 2; side <= 40; ++side) {
    CAPTURE(side);
    const QuadSphere s = make_quad_sphere(side);
    const auto V = static_cast<std::int64_t>(s.unit_positions.size());
    const auto F = static_cast<std::int64_t>(s.triangles.size());
    REQUIRE(F == 12LL * side * side - 4);
    std::map<Edge, int> directed;
    bool outward = true;
    for (const auto& t : s.triangles) {
      for (int k = 0; k < 3; ++k) ++directed[{t[k], t[(k + 1) % 3]}];
      const Vec3 n =
          cross(s.unit_positions[t[1]] - s.unit_positions[t[0]], s.unit_positions[t[2]] - s.unit_positions[t[0]]);
      const Vec3 centroid = (1.0 / 3.0) * (s.unit_positions[t[0]] + s.unit_positions[t[1]] + s.unit_positions[t[2]]);
      outward = outward && dot(n, centroid) > 0;
    }
    REQUIRE(outward);
    // Closed 2-manifold, consistently oriented: every directed edge once, and its reverse once.
    bool manifold = true;
    for (const auto& [e, count] : directed) {
      const auto rev = directed.find({e.second, e.first});
      manifold = manifold && count == 1 && rev != directed.end() && rev->second == 1;
    }
    REQUIRE(manifold);
    const auto E = static_cast<std::int64_t>(directed.size()) / 2;
    REQUIRE(V - E + F == 2);
    const double vol = test::signed_volume(s.unit_positions, s.triangles);
    REQUIRE(vol > 0);
    REQUIRE(vol < 4.0 / 3.0 * std::numbers::pi);  // inscribed polyhedron
  }
  // Converges to the ball's volume: the inscribed polyhedron's deficit is O(h^2), h ~ pi / (2 side).
  double previous = 0;
  for (int side : {8, 16, 32, 64}) {
    const QuadSphere s = make_quad_sphere(side);
    const double vol = test::signed_volume(s.unit_positions, s.triangles);
    const double rel_deficit = 1.0 - vol / (4.0 / 3.0 * std::numbers::pi);
    CAPTURE(side, rel_deficit);
    REQUIRE(vol > previous);
    REQUIRE(rel_deficit < 2.0 / (side * side));
    previous = vol;
  }
}

TEST_CASE("quad sphere: 3 side ordered rings of 4 side vertices, two per vertex, spanning its neighbours",
          "[segment]") {
  for (int side = 2; side <= 40; ++side) {
    CAPTURE(side);
    const QuadSphere s = make_quad_sphere(side);
    const auto V = static_cast<std::int32_t>(s.unit_positions.size());
    REQUIRE(static_cast<int>(s.rings.size()) == 3 * side);
    REQUIRE(static_cast<std::int32_t>(s.ring_slots.size()) == V);
    std::vector<int> seen(V, 0);
    bool ok = true;
    for (std::size_t r = 0; r < s.rings.size() && ok; ++r) {
      const auto& ring = s.rings[r];
      ok = ring.size() == static_cast<std::size_t>(4 * side);
      for (std::size_t p = 0; p < ring.size() && ok; ++p) {
        const std::int32_t v = ring[p], next = ring[(p + 1) % ring.size()];
        ++seen[v];
        const auto& nb = s.neighbours[v];
        ok = std::count(nb.begin(), nb.end(), next) == 1;  // consecutive (and wrap-around) are mesh neighbours
        // ring_slots points back here
        const auto& slots = s.ring_slots[v];
        ok = ok && ((slots[0].ring == int(r) && slots[0].position == int(p)) ||
                    (slots[1].ring == int(r) && slots[1].position == int(p)));
      }
    }
    REQUIRE(ok);
    for (std::int32_t v = 0; v < V && ok; ++v) {
      ok = seen[v] == 2;
      const auto& slots = s.ring_slots[v];
      ok = ok && slots[0].ring / side != slots[1].ring / side;  // around two different axes
      // The two ring predecessors and successors are exactly the 4 neighbours, in the documented slots.
      std::array<std::int32_t, 4> around{};
      for (int k = 0; k < 2; ++k) {
        const auto& ring = s.rings[slots[k].ring];
        const int n = static_cast<int>(ring.size());
        around[2 * k] = ring[(slots[k].position + n - 1) % n];
        around[2 * k + 1] = ring[(slots[k].position + 1) % n];
      }
      const auto& nb = s.neighbours[v];
      ok = ok && nb[0] == around[0] && nb[2] == around[1];
      ok = ok && ((nb[1] == around[2] && nb[3] == around[3]) || (nb[1] == around[3] && nb[3] == around[2]));
    }
    REQUIRE(ok);
  }
}

TEST_CASE("quad sphere: rejects bad sides; place_sphere scales and moves", "[segment]") {
  CHECK_THROWS_AS(make_quad_sphere(1), InvalidInput);
  CHECK_THROWS_AS(make_quad_sphere(0), InvalidInput);
  CHECK_THROWS_AS(make_quad_sphere(-3), InvalidInput);
  const QuadSphere s = make_quad_sphere(6);
  const Vec3 c{-12.5, 40.0, 310.25};
  const auto P = place_sphere(s, c, 17.5);
  REQUIRE(P.size() == s.unit_positions.size());
  for (const auto& p : P) REQUIRE(std::abs(norm(p - c) - 17.5) < 1e-12);
  CHECK_THROWS_AS(place_sphere(s, c, 0.0), InvalidInput);
  CHECK_THROWS_AS(place_sphere(s, c, -1.0), InvalidInput);
  CHECK_THROWS_AS(place_sphere(s, c, NAN), InvalidInput);
  CHECK_THROWS_AS(place_sphere(s, {0, NAN, 0}, 1.0), InvalidInput);
}

TEST_CASE("quad sphere: equal-angle map keeps edge lengths within a factor 1.5", "[segment]") {
  for (int side : {4, 16, 32, 64}) {
    CAPTURE(side);
    REQUIRE(edge_length_ratio(make_quad_sphere(side)) < 1.5);
  }
}

// -------------------------------------------------------------------------------------------------------- Laplacian

TEST_CASE("laplacian: constants map to zero, sphere coordinates point inwards", "[segment]") {
  for (int side : {2, 3, 8, 17}) {
    const QuadSphere s = make_quad_sphere(side);
    // Integer-valued constants: 4c and 4c/4 are exact, so each row's sum -1 + 4 * 1/4 = 0 shows exactly.
    const std::vector<Vec3> constant(s.unit_positions.size(), Vec3{3, -2, 1024});
    for (const auto& d : laplacian_coordinates(s.neighbours, constant)) REQUIRE((d == Vec3{0, 0, 0}));
    for (const auto& d : laplacian_coordinates(s.neighbours, std::vector<Vec3>(constant.size(), Vec3{0.1, 0.3, 7.7})))
      REQUIRE(norm(d) < 1e-14);
    const auto delta = laplacian_coordinates(s.neighbours, s.unit_positions);
    for (std::size_t i = 0; i < delta.size(); ++i) REQUIRE(dot(delta[i], s.unit_positions[i]) < 0);
  }
  const QuadSphere s = make_quad_sphere(4);
  CHECK_THROWS_AS(laplacian_coordinates(s.neighbours, std::vector<Vec3>(5)), InvalidInput);
  CHECK_THROWS_AS(laplacian_coordinates(std::vector<std::vector<std::int32_t>>{{1}, {}}, std::vector<Vec3>(2)),
                  InvalidInput);
  CHECK_THROWS_AS(laplacian_coordinates(std::vector<std::vector<std::int32_t>>{{1}, {2}}, std::vector<Vec3>(2)),
                  InvalidInput);
}

TEST_CASE("laplacian: tangential relaxation moves along the surface only", "[segment]") {
  // A planar star: vertex 0 at (0.3, -0.2, 0.5) with its 4 neighbours around the origin in z = 0, normal +z. delta_0
  // = (0, 0, 0) - v_0 = (-0.3, 0.2, -0.5); its tangential part (-0.3, 0.2, 0), half of it with lambda 0.5.
  const std::vector<std::array<std::int32_t, 4>> star{
      {1, 2, 3, 4}, {0, 2, 0, 4}, {0, 1, 0, 3}, {0, 2, 0, 4}, {0, 1, 0, 3}};
  const std::vector<Vec3> pos{{0.3, -0.2, 0.5}, {1, 0, 0}, {0, 1, 0}, {-1, 0, 0}, {0, -1, 0}};
  const std::vector<Vec3> up(5, Vec3{0, 0, 1});
  const std::vector<Vec3> half = relax_tangentially(star, pos, up, 0.5);
  CHECK(half[0][0] == Approx(0.15));
  CHECK(half[0][1] == Approx(-0.1));
  CHECK(half[0][2] == 0.5);
  CHECK(relax_tangentially(star, pos, up, 0.0) == pos);
  CHECK(relax_tangentially(star, pos, up, 1.0)[0] == Vec3{0, 0, 0.5});
  // On a sphere whose vertices were slid toward the north pole (polar angle t -> t^1.5 / sqrt(pi)), every move is
  // orthogonal to the normal and the tangential part of the Laplacian coordinates (the unevenness) shrinks.
  const QuadSphere s = make_quad_sphere(12);
  std::vector<Vec3> p, normals;
  for (const Vec3& u : s.unit_positions) {
    const double t = std::acos(std::clamp(u[2], -1.0, 1.0)), phi = std::atan2(u[1], u[0]);
    const double t2 = std::pow(t, 1.5) / std::sqrt(std::numbers::pi);
    normals.push_back({std::sin(t2) * std::cos(phi), std::sin(t2) * std::sin(phi), std::cos(t2)});
    p.push_back(Vec3{5, -3, 2} + 20.0 * normals.back());
  }
  const std::vector<Vec3> r = relax_tangentially(s.neighbours, p, normals, 0.5);
  for (std::size_t i = 0; i < p.size(); ++i) REQUIRE(std::abs(dot(r[i] - p[i], normals[i])) < 1e-12);
  auto unevenness = [&](const std::vector<Vec3>& x) {
    const std::vector<Vec3> d = laplacian_coordinates(s.neighbours, x);
    double sum = 0;
    for (std::size_t i = 0; i < x.size(); ++i) {
      const Vec3 n = (1.0 / norm(x[i] - Vec3{5, -3, 2})) * (x[i] - Vec3{5, -3, 2});  // the sphere's normal
      sum += norm(d[i] - dot(d[i], n) * n);
    }
    return sum / static_cast<double>(x.size());
  };
  CHECK(unevenness(r) < unevenness(p));
  // Repeated (normals from the centre), it evens the spacing out much further.
  std::vector<Vec3> q = p;
  for (int k = 0; k < 20; ++k) {
    for (std::size_t i = 0; i < q.size(); ++i)
      normals[i] = (1.0 / norm(q[i] - Vec3{5, -3, 2})) * (q[i] - Vec3{5, -3, 2});
    q = relax_tangentially(s.neighbours, q, normals, 0.5);
  }
  INFO("unevenness " << unevenness(p) << " -> " << unevenness(r) << " -> " << unevenness(q));
  CHECK(unevenness(q) < 0.5 * unevenness(p));
  CHECK_THROWS_WITH(relax_tangentially(star, pos, up, 1.5), Catch::Contains("lambda"));
  CHECK_THROWS_WITH(relax_tangentially(star, pos, std::vector<Vec3>(4), 0.5), Catch::Contains("normals"));
}

TEST_CASE("laplacian solve: all vertices constrained", "[segment]") {
  const QuadSphere s = make_quad_sphere(10);
  const auto n = s.unit_positions.size();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> U(-20, 20);
  std::vector<Vec3> T(n);
  for (auto& t : T) t = {U(rng), U(rng), U(rng)};
  std::vector<Constraint> all;
  for (std::size_t i = 0; i < n; ++i) all.push_back({static_cast<std::int32_t>(i), T[i]});

  SECTION("consistent delta = L T: the optimum is T itself (both residuals zero), for any weight") {
    for (double w : {0.1, 1.0, 1e3}) {
      LaplacianSolver solver(s.neighbours, {.constraint_weight = w});
      REQUIRE(max_dist(solver.solve(apply_L(s, T), all), T) < 1e-9);
    }
  }
  SECTION("delta = 0, w = 1e6: V' - T = -(L^T L + w^2 I)^-1 L^T L T, |.| <= ||L^T L|| / w^2 |T| <= 4e-12 * 35") {
    LaplacianSolver solver(s.neighbours, {.constraint_weight = 1e6});
    REQUIRE(max_dist(solver.solve(std::vector<Vec3>(n), all), T) < 1e-9);
  }
  SECTION("delta = 0, w = 1: the solution satisfies the normal equations (L^T L + I) V = T") {
    LaplacianSolver solver(s.neighbours);
    const auto X = solver.solve(std::vector<Vec3>(n), all);
    const auto LtLX = apply_Lt(s, apply_L(s, X));
    double worst = 0;
    for (std::size_t i = 0; i < n; ++i) worst = std::max(worst, norm(LtLX[i] + X[i] - T[i]));
    REQUIRE(worst < 1e-10);
    REQUIRE(max_dist(X, T) > 1.0);  // soft constraints: a real compromise, not the targets
  }
}

TEST_CASE("laplacian solve: translating the constraints translates the mesh", "[segment]") {
  for (int side : {6, 16}) {
    CAPTURE(side);
    const QuadSphere s = make_quad_sphere(side);
    const auto V0 = place_sphere(s, {10, -20, 30}, 30.0);
    const auto delta = laplacian_coordinates(s.neighbours, V0);
    const Vec3 t{4.5, -7.25, 12.0};
    std::vector<Constraint> C;
    for (std::int32_t v : random_subset(static_cast<std::int32_t>(V0.size()), 0.01, 3)) C.push_back({v, V0[v] + t});
    LaplacianSolver solver(s.neighbours);
    const auto X = solver.solve(delta, C);
    std::vector<Vec3> expected(V0.size());
    for (std::size_t i = 0; i < V0.size(); ++i) expected[i] = V0[i] + t;
    REQUIRE(max_dist(X, expected) < 1e-8);
  }
}

TEST_CASE("laplacian solve: constrained vertices miss their targets by at most ||L (V_c - V_0)|| / w", "[segment]") {
  // Derivation: V* minimises E(V) = ||L V - Delta||^2 + w^2 ||P V - V_p||^2. With Delta = L V_0 and V_c = V_0 with the
  // constrained vertices moved onto their targets, E(V_c) = ||L (V_c - V_0)||^2, so
  // w^2 ||P V* - V_p||^2 <= E(V*) <= E(V_c), i.e. ||P V* - V_p||_F <= ||L (V_c - V_0)||_F / w.
  const QuadSphere s = make_quad_sphere(12);
  const auto V0 = place_sphere(s, {0, 0, 0}, 25.0);
  const auto delta = laplacian_coordinates(s.neighbours, V0);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> push(0.0, 5.0);
  std::vector<Constraint> C;
  std::vector<Vec3> Vc = V0;
  for (std::int32_t v : random_subset(static_cast<std::int32_t>(V0.size()), 0.1, 5)) {
    const Vec3 target = V0[v] + push(rng) * s.unit_positions[v];
    C.push_back({v, target});
    Vc[v] = target;
  }
  std::vector<Vec3> LdV = apply_L(s, Vc);
  for (std::size_t i = 0; i < LdV.size(); ++i) LdV[i] = LdV[i] - delta[i];
  const double bound_w1 = std::sqrt(sq_norm(LdV));
  REQUIRE(bound_w1 > 1.0);  // the targets are genuinely inconsistent with delta
  double previous_miss = 1e300;
  for (double w : {0.5, 1.0, 10.0, 100.0}) {
    CAPTURE(w);
    LaplacianSolver solver(s.neighbours, {.constraint_weight = w});
    const auto X = solver.solve(delta, C);
    double miss2 = 0;
    for (const auto& c : C) miss2 += dot(X[c.vertex] - c.target_lps_mm, X[c.vertex] - c.target_lps_mm);
    const double miss = std::sqrt(miss2);
    REQUIRE(miss <= bound_w1 / w + 1e-9);
    REQUIRE(miss < previous_miss);
    previous_miss = miss;
    // And X is the least-squares optimum: no worse than V_c, and no worse than small perturbations of itself.
    const double e = energy(s, X, delta, C, w);
    REQUIRE(e <= energy(s, Vc, delta, C, w) + 1e-9);
    std::vector<Vec3> Y = X;
    Y[17] = Y[17] + Vec3{1e-3, 0, 0};
    REQUIRE(e <= energy(s, Y, delta, C, w));
  }
}

TEST_CASE("laplacian solve: singular systems are errors, not garbage", "[segment]") {
  const QuadSphere s = make_quad_sphere(8);
  const auto V0 = place_sphere(s, {0, 0, 0}, 10.0);
  const auto delta = laplacian_coordinates(s.neighbours, V0);
  LaplacianSolver solver(s.neighbours);
  CHECK_THROWS_AS(solver.solve(delta, {}), SolverError);
  try {
    solver.solve(delta, {});
  } catch (const SolverError& e) {
    CHECK(std::string(e.what()).find("384 vertices, 0 constraints") != std::string::npos);
    CHECK(e.exit_code() == static_cast<int>(ExitCode::SolverError));
  }
  // Two disjoint spheres, only one constrained: the other's block of L^T L is singular.
  std::vector<std::vector<std::int32_t>> two;
  const auto n = static_cast<std::int32_t>(s.neighbours.size());
  for (int copy = 0; copy < 2; ++copy)
    for (const auto& nb : s.neighbours)
      two.push_back({nb[0] + copy * n, nb[1] + copy * n, nb[2] + copy * n, nb[3] + copy * n});
  std::vector<Vec3> delta2 = delta;
  delta2.insert(delta2.end(), delta.begin(), delta.end());
  LaplacianSolver pair(two);
  CHECK_THROWS_AS(pair.solve(delta2, {{0, V0[0]}}), SolverError);
  CHECK_NOTHROW(pair.solve(delta2, {{0, V0[0]}, {n + 5, V0[5]}}));
  // The solver stays usable after an error.
  CHECK_NOTHROW(solver.solve(delta, {{3, V0[3]}}));
  // Bad input is InvalidInput, not SolverError.
  CHECK_THROWS_AS(solver.solve(delta, {{n, V0[0]}}), InvalidInput);
  CHECK_THROWS_AS(solver.solve(delta, {{-1, V0[0]}}), InvalidInput);
  CHECK_THROWS_AS(solver.solve(std::vector<Vec3>(3), {{0, V0[0]}}), InvalidInput);
  CHECK_THROWS_AS(solver.solve(delta, {{0, {NAN, 0, 0}}}), InvalidInput);
  CHECK_THROWS_AS(LaplacianSolver(s.neighbours, {.constraint_weight = 0.0}), InvalidInput);
  CHECK_THROWS_AS(LaplacianSolver(s.neighbours, {.constraint_weight = NAN}), InvalidInput);
}

TEST_CASE("laplacian solve: reusing the symbolic analysis matches fresh solvers", "[segment]") {
  const QuadSphere s = make_quad_sphere(14);
  const auto V0 = place_sphere(s, {5, 5, 5}, 20.0);
  const auto n = static_cast<std::int32_t>(V0.size());
  auto delta = laplacian_coordinates(s.neighbours, V0);
  for (std::int32_t v : random_subset(n, 0.05, 9)) delta[v] = {0, 0, 0};  // mesh-intersecting vertices
  auto make_constraints = [&](double fraction, unsigned seed, double push) {
    std::vector<Constraint> C;
    for (std::int32_t v : random_subset(n, fraction, seed)) C.push_back({v, V0[v] + push * s.unit_positions[v]});
    return C;
  };
  const auto C1 = make_constraints(0.3, 1, 2.0), C2 = make_constraints(0.05, 2, -1.0),
             C3 = make_constraints(0.6, 3, 4.0);
  LaplacianSolver reused(s.neighbours);
  const auto X1 = reused.solve(delta, C1);
  const auto X2 = reused.solve(delta, C2);
  const auto X3 = reused.solve(delta, C3);
  const auto X1again = reused.solve(delta, C1);
  CHECK(max_dist(X1, LaplacianSolver(s.neighbours).solve(delta, C1)) <= 1e-12);
  CHECK(max_dist(X2, LaplacianSolver(s.neighbours).solve(delta, C2)) <= 1e-12);
  CHECK(max_dist(X3, LaplacianSolver(s.neighbours).solve(delta, C3)) <= 1e-12);
  CHECK(max_dist(X1, X1again) == 0.0);
  CHECK(max_dist(X1, X2) > 0.1);
  LaplacianSolver full(s.neighbours, {.factorisation = Factorisation::compute_each_solve});
  CHECK(max_dist(X2, full.solve(delta, C2)) <= 1e-9);
  CHECK(max_dist(X3, full.solve(delta, C3)) <= 1e-9);
}

// ------------------------------------------------------------------------------------------ solver methods

namespace {

//! One deformation step's pair of systems on a smoothly perturbed, off-origin sphere of radius ~30 mm: `previous` and
//! `current` constraint sets with targets 1-2 mm out along the normal; current flips 10 % of the constrained/free
//! flags and moves the targets by up to ~0.6 mm. Patterns: "r30", "r70", "r95" (random fractions) and "cap" (no
//! constraint where z > 0.6, a contiguous 20 % cap, 70 % elsewhere).
struct SolverCase {
  std::vector<Vec3> positions, delta;
  std::vector<Constraint> previous, current;
};

std::vector<Constraint> pattern_constraints(const QuadSphere& s, const std::vector<Vec3>& V, const std::string& kind,
                                            unsigned flip_seed, double shift) {
  const double fraction = kind == "r30" ? 0.3 : kind == "r95" ? 0.95 : 0.7;
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u01(0, 1);
  std::vector<char> on(V.size());
  for (auto& c : on) c = u01(rng) < fraction;
  if (flip_seed != 0) {
    std::mt19937 flip(flip_seed);
    for (auto& c : on) c = u01(flip) < 0.1 ? !c : c;
  }
  std::mt19937 noise(flip_seed + 11);
  std::vector<Constraint> C;
  for (std::size_t i = 0; i < V.size(); ++i) {
    const Vec3& u = s.unit_positions[i];
    if (!on[i] || (kind == "cap" && u[2] > 0.6)) continue;
    C.push_back({static_cast<std::int32_t>(i), V[i] + (1.0 + 0.5 * std::sin(3 * u[0] + shift) + 0.5 * u01(noise)) * u});
  }
  return C;
}

SolverCase solver_case(const QuadSphere& s, const std::string& kind) {
  SolverCase c;
  for (const Vec3& u : s.unit_positions) c.positions.push_back(Vec3{-40, 120, 900} + (30 + 3 * u[0] * u[1]) * u);
  c.delta = laplacian_coordinates(s.neighbours, c.positions);
  c.previous = pattern_constraints(s, c.positions, kind, 0, 0.0);
  c.current = pattern_constraints(s, c.positions, kind, 7, 0.2);
  return c;
}

//! Hops (mesh edges) from the farthest vertex to its nearest constrained vertex.
int hops_to_constraints(const QuadSphere& s, const std::vector<Constraint>& C) {
  std::vector<int> hop(s.neighbours.size(), -1);
  std::vector<std::int32_t> queue;
  for (const Constraint& c : C)
    if (hop[c.vertex] < 0) {
      hop[c.vertex] = 0;
      queue.push_back(c.vertex);
    }
  int farthest = 0;
  for (std::size_t h = 0; h < queue.size(); ++h) {
    farthest = hop[queue[h]];
    for (std::int32_t j : s.neighbours[queue[h]])
      if (hop[j] < 0) {
        hop[j] = farthest + 1;
        queue.push_back(j);
      }
  }
  return farthest;
}

//! Max over the x, y, z columns of the 2-norm error (what cg_tolerance_mm is about), mm.
double column_error(const std::vector<Vec3>& X, const std::vector<Vec3>& ref) {
  double worst = 0;
  for (int k = 0; k < 3; ++k) {
    double e2 = 0;
    for (std::size_t i = 0; i < X.size(); ++i) e2 += (X[i][k] - ref[i][k]) * (X[i][k] - ref[i][k]);
    worst = std::max(worst, std::sqrt(e2));
  }
  return worst;
}

}  // namespace

TEST_CASE("laplacian solve: every method agrees with the direct solve within its tolerance", "[segment]") {
  for (int side : {6, 12, 24}) {
    const QuadSphere s = make_quad_sphere(side);
    for (std::string kind : {"r30", "r70", "r95", "cap"}) {
      for (double w : {0.5, 1.0, 10.0}) {
        CAPTURE(side, kind, w);
        const SolverCase c = solver_case(s, kind);
        LaplacianSolver direct(s.neighbours, {.constraint_weight = w, .method = LaplacianMethod::direct_ldlt});
        const auto previous = direct.solve(c.delta, c.previous);
        const auto reference = direct.solve(c.delta, c.current);
        CHECK(direct.last_report().method == LaplacianMethod::direct_ldlt);

        LaplacianSolver cholmod(s.neighbours, {.constraint_weight = w, .method = LaplacianMethod::direct_cholmod});
        // Both direct: equal up to rounding, ~eps * cond(A) * |x| (the cap with w = 0.5 at side 24: 1.1e-9 mm).
        CHECK(max_dist(cholmod.solve(c.delta, c.current), reference) <= 1e-8);
        CHECK(cholmod.last_report().method == LaplacianMethod::direct_cholmod);

        for (double tol : {1e-4, 1e-7}) {
          CAPTURE(tol);
          LaplacianSolver cg(s.neighbours, {.constraint_weight = w, .cg_tolerance_mm = tol});
          for (const auto* guess : {&previous, &c.positions}) {
            const auto X = cg.solve(c.delta, c.current, guess);
            const LaplacianSolveReport& r = cg.last_report();
            CHECK(r.method == LaplacianMethod::cg_warm);
            CHECK(r.warm_started);
            CHECK_FALSE(r.fell_back);
            CHECK(r.cg_error_estimate_mm <= tol);
            CHECK(column_error(X, reference) <= r.cg_error_estimate_mm);
            CHECK(max_dist(X, reference) <= std::sqrt(3.0) * tol);
            // The coarse space switches on only where some vertex is >= 4 hops (cg_deflation_hops) from every
            // constraint, and surely in the cap (radius ~53 degrees, 7 cells deep at side 12).
            if (hops_to_constraints(s, c.current) < 4) CHECK_FALSE(r.deflated);
            if (kind == "cap" && side >= 12) CHECK(r.deflated);
          }
        }
      }
    }
  }
}

TEST_CASE("laplacian solve: cg_warm without a guess is the direct solve; results depend on the arguments only",
          "[segment]") {
  const QuadSphere s = make_quad_sphere(24);
  for (std::string kind : {"r70", "cap"}) {
    CAPTURE(kind);
    const SolverCase c = solver_case(s, kind);
    LaplacianSolver direct(s.neighbours, {.method = LaplacianMethod::direct_ldlt});
    LaplacianSolver cg(s.neighbours);  // the default: cg_warm
    const auto reference = direct.solve(c.delta, c.current);
    const auto no_guess = cg.solve(c.delta, c.current);
    CHECK(cg.last_report().method == LaplacianMethod::direct_ldlt);
    CHECK_FALSE(cg.last_report().warm_started);
    CHECK(max_dist(no_guess, reference) == 0.0);
    // Bit-identical for equal arguments, whatever came before and in a fresh solver.
    const auto X1 = cg.solve(c.delta, c.current, &c.positions);
    cg.solve(c.delta, c.previous, &reference);
    const auto X2 = cg.solve(c.delta, c.current, &c.positions);
    const auto X3 = LaplacianSolver(s.neighbours).solve(c.delta, c.current, &c.positions);
    CHECK(max_dist(X1, X2) == 0.0);
    CHECK(max_dist(X1, X3) == 0.0);
    CHECK(max_dist(X1, reference) > 0.0);  // it really ran CG
  }
}

TEST_CASE("laplacian solve: solvers sharing one structure give the results of solvers of their own", "[segment]") {
  const QuadSphere s = make_quad_sphere(24);
  const std::shared_ptr<const LaplacianStructure> shared = laplacian_structure(s.neighbours);
  for (LaplacianMethod method : {LaplacianMethod::cg_warm, LaplacianMethod::direct_ldlt, LaplacianMethod::direct_cholmod}) {
    CAPTURE(static_cast<int>(method));
    LaplacianSolver a(shared, {.method = method}), b(shared, {.method = method});  // one structure, two solvers
    LaplacianSolver own(s.neighbours, {.method = method});
    for (std::string kind : {"r70", "cap"}) {
      CAPTURE(kind);
      const SolverCase c = solver_case(s, kind);
      const auto reference = own.solve(c.delta, c.current, &c.positions);
      const auto x = a.solve(c.delta, c.current, &c.positions);
      b.solve(c.delta, c.previous, &reference);  // the other solver's state does not leak into a's
      CHECK(max_dist(x, reference) == 0.0);
      CHECK(max_dist(a.solve(c.delta, c.current, &c.positions), reference) == 0.0);
    }
  }
  CHECK_THROWS_WITH(LaplacianSolver(std::shared_ptr<const LaplacianStructure>{}), Catch::Contains("no structure"));
  CHECK_THROWS_AS(laplacian_structure({}), InvalidInput);
}

TEST_CASE("laplacian solve: a warm start at the exact solution returns it at once", "[segment]") {
  for (int side : {8, 24}) {
    const QuadSphere s = make_quad_sphere(side);
    for (std::string kind : {"r30", "cap"}) {
      CAPTURE(side, kind);
      const SolverCase c = solver_case(s, kind);
      const auto exact =
          LaplacianSolver(s.neighbours, {.method = LaplacianMethod::direct_ldlt}).solve(c.delta, c.current);
      LaplacianSolver cg(s.neighbours, {.cg_tolerance_mm = 1e-6});
      const auto X = cg.solve(c.delta, c.current, &exact);
      CHECK(cg.last_report().method == LaplacianMethod::cg_warm);
      CHECK(cg.last_report().cg_iterations <= 1);
      CHECK(max_dist(X, exact) <= 1e-9);
    }
  }
}

TEST_CASE("laplacian solve: CG that does not converge falls back to the direct solve", "[segment]") {
  const QuadSphere s = make_quad_sphere(16);
  for (std::string kind : {"r70", "cap"}) {
    CAPTURE(kind);
    const SolverCase c = solver_case(s, kind);
    const auto reference =
        LaplacianSolver(s.neighbours, {.method = LaplacianMethod::direct_ldlt}).solve(c.delta, c.current);
    for (int cap : {0, 1, 3}) {
      CAPTURE(cap);
      LaplacianSolver cg(s.neighbours, {.cg_max_iterations = cap});
      const auto X = cg.solve(c.delta, c.current, &c.positions);
      const LaplacianSolveReport& r = cg.last_report();
      CHECK(r.fell_back);
      CHECK(r.warm_started);
      CHECK(r.method == LaplacianMethod::direct_ldlt);
      CHECK(r.cg_iterations == cap);
      CHECK(max_dist(X, reference) == 0.0);  // the same analysis and factorisation as direct_ldlt
    }
    // compute_each_solve applies to the fallback too.
    LaplacianSolver each(s.neighbours, {.factorisation = Factorisation::compute_each_solve, .cg_max_iterations = 0});
    CHECK(max_dist(each.solve(c.delta, c.current, &c.positions), reference) <= 1e-9);
  }
}

TEST_CASE("laplacian solve: bad warm starts and options are InvalidInput; singular stays SolverError", "[segment]") {
  const QuadSphere s = make_quad_sphere(8);
  const SolverCase c = solver_case(s, "r70");
  const auto n = c.positions.size();
  for (LaplacianMethod m : {LaplacianMethod::cg_warm, LaplacianMethod::direct_ldlt, LaplacianMethod::direct_cholmod}) {
    CAPTURE(static_cast<int>(m));
    LaplacianSolver solver(s.neighbours, {.method = m});
    const std::vector<Vec3> short_guess(n - 1), long_guess(n + 1);
    std::vector<Vec3> nan_guess = c.positions;
    nan_guess[5][1] = NAN;
    CHECK_THROWS_AS(solver.solve(c.delta, c.current, &short_guess), InvalidInput);
    CHECK_THROWS_AS(solver.solve(c.delta, c.current, &long_guess), InvalidInput);
    CHECK_THROWS_AS(solver.solve(c.delta, c.current, &nan_guess), InvalidInput);
    CHECK_THROWS_AS(solver.solve(c.delta, {}, &c.positions), SolverError);
    CHECK_NOTHROW(solver.solve(c.delta, c.current, &c.positions));
  }
  CHECK_THROWS_AS(LaplacianSolver(s.neighbours, {.cg_tolerance_mm = 0.0}), InvalidInput);
  CHECK_THROWS_AS(LaplacianSolver(s.neighbours, {.cg_tolerance_mm = NAN}), InvalidInput);
  CHECK_THROWS_AS(LaplacianSolver(s.neighbours, {.cg_max_iterations = -1}), InvalidInput);
  CHECK_THROWS_AS(LaplacianSolver(s.neighbours, {.cg_deflation_hops = -1}), InvalidInput);
  CHECK_THROWS_AS(LaplacianSolver(s.neighbours, {.method = static_cast<LaplacianMethod>(7)}), InvalidInput);
}

TEST_CASE("laplacian solve: CG with and without deflation on a disconnected mesh", "[segment]") {
  // Two spheres in one solver (two components, the second's targets 80 mm from the guess): the coarse space always
  // (cg_deflation_hops = 0), when some vertex is 6 hops deep (the cap is 7 hops deep at side 12) and never.
  const QuadSphere s = make_quad_sphere(12);
  const SolverCase c = solver_case(s, "cap");
  std::vector<std::vector<std::int32_t>> two;
  const auto n = static_cast<std::int32_t>(s.neighbours.size());
  for (int copy = 0; copy < 2; ++copy)
    for (const auto& nb : s.neighbours)
      two.push_back({nb[0] + copy * n, nb[1] + copy * n, nb[2] + copy * n, nb[3] + copy * n});
  std::vector<Vec3> delta = c.delta, guess = c.positions;
  delta.insert(delta.end(), c.delta.begin(), c.delta.end());
  guess.insert(guess.end(), c.positions.begin(), c.positions.end());
  std::vector<Constraint> C = c.current;
  for (const Constraint& k : c.previous) C.push_back({k.vertex + n, k.target_lps_mm + Vec3{0, 0, 80}});
  const auto reference = LaplacianSolver(two, {.method = LaplacianMethod::direct_ldlt}).solve(delta, C);
  for (int hops : {0, 6, 1 << 20}) {
    CAPTURE(hops);
    LaplacianSolver cg(two, {.cg_deflation_hops = hops});
    const auto X = cg.solve(delta, C, &guess);
    CHECK(cg.last_report().deflated == (hops <= 6));
    CHECK_FALSE(cg.last_report().fell_back);
    CHECK(column_error(X, reference) <= 1e-4);
  }
}

// ---------------------------------------------------------------------------------------------- measurements [.bench]

TEST_CASE("segment: edge-length ratio and Laplacian solve timings", "[segment_bench][.bench]") {
  using Clock = std::chrono::steady_clock;
  auto ms = [](Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); };
  for (int side : {16, 32, 64})
    std::cout << "quad sphere side " << side << ": edge length max/min = " << edge_length_ratio(make_quad_sphere(side))
              << "\n";
  for (int side : {32, 64}) {
    const QuadSphere s = make_quad_sphere(side);
    const auto V0 = place_sphere(s, {0, 0, 0}, 30.0);
    const auto n = static_cast<std::int32_t>(V0.size());
    const auto delta = laplacian_coordinates(s.neighbours, V0);
    const int repeats = 10;
    std::vector<std::vector<Constraint>> sets;
    for (int r = 0; r < repeats; ++r) {
      std::vector<Constraint> C;
      for (std::int32_t v : random_subset(n, 0.3, 100 + r)) C.push_back({v, V0[v] + 1.5 * s.unit_positions[v]});
      sets.push_back(std::move(C));
    }
    for (Factorisation f : {Factorisation::analyse_once, Factorisation::compute_each_solve}) {
      const auto t0 = Clock::now();
      LaplacianSolver solver(s.neighbours, {.factorisation = f, .method = LaplacianMethod::direct_ldlt});
      const auto t1 = Clock::now();
      for (const auto& C : sets) solver.solve(delta, C);
      const auto t2 = Clock::now();
      std::cout << "side " << side << " (" << n << " vertices, 30 % constrained) "
                << (f == Factorisation::analyse_once ? "analyse once + refactor" : "compute() every solve  ")
                << ": construct " << ms(t1 - t0) << " ms, solve " << ms(t2 - t1) / repeats << " ms/solve\n";
    }
    for (LaplacianMethod m : {LaplacianMethod::direct_cholmod, LaplacianMethod::cg_warm}) {
      const auto t0 = Clock::now();
      LaplacianSolver solver(s.neighbours, {.method = m});
      const auto t1 = Clock::now();
      std::vector<Vec3> X = V0;  // warm start: the previous solution, as in the deformation loop
      int iterations = 0;
      for (const auto& C : sets) {
        X = solver.solve(delta, C, &X);
        iterations += solver.last_report().cg_iterations;
      }
      const auto t2 = Clock::now();
      std::cout << "side " << side << " (" << n << " vertices, 30 % constrained) "
                << (m == LaplacianMethod::cg_warm ? "cg_warm (previous solution)" : "CHOLMOD supernodal refactor")
                << ": construct " << ms(t1 - t0) << " ms, solve " << ms(t2 - t1) / repeats << " ms/solve";
      if (m == LaplacianMethod::cg_warm) std::cout << ", " << iterations / repeats << " CG iterations/solve";
      std::cout << "\n";
    }
  }
}
