// LaplacianSolver::solve per method on quad-spheres of side 32 (6144 vertices) and 64 (24576), radius ~30 mm, for
// four constraint patterns of the deformation loop: 30 %, 70 % and 95 % of the vertices constrained at random, and
// "cap": a contiguous 20 % cap without constraints (solitary vertices) and 70 % of the rest constrained. Each case is
// a pair of systems: the previous one, and the current one with 10 % of the constrained/free flags flipped (the cap
// stays free) and targets that moved by up to ~0.6 mm; the warm start is the previous system's exact solution
// ("prev") or the current positions ("positions", what the deformation driver has at hand). Counters: err_mm = max
// vertex distance to the direct_ldlt solution, col_err_mm = max 2-norm error of a coordinate column (what the CG
// tolerance is about), est_mm = CG's estimate of it, iters = CG iterations, deflated / fell_back = the solve report.
#include <benchmark/benchmark.h>

#include <cmath>
#include <map>
#include <memory>
#include <random>
#include <string>

#include "stages/segment/laplacian.h"
#include "stages/segment/quad_sphere.h"

namespace {

using namespace psm;

struct Case {
  std::vector<Vec3> positions, delta, previous_solution, reference;
  std::vector<Constraint> constraints;
};

struct Fixture {
  QuadSphere sphere;
  std::map<std::string, Case> cases;
};

std::vector<Constraint> make_constraints(const QuadSphere& s, const std::vector<Vec3>& V, const std::string& pattern,
                                         unsigned flip_seed, double shift) {
  const auto n = static_cast<std::int32_t>(V.size());
  const double fraction = pattern == "r30" ? 0.3 : pattern == "r95" ? 0.95 : 0.7;
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u01(0, 1);
  std::vector<char> on(static_cast<std::size_t>(n));
  for (auto& c : on) c = u01(rng) < fraction;
  if (flip_seed != 0) {
    std::mt19937 flip(flip_seed);
    for (auto& c : on) c = u01(flip) < 0.1 ? !c : c;
  }
  std::mt19937 noise(flip_seed + 11);
  std::vector<Constraint> C;
  for (std::int32_t i = 0; i < n; ++i) {
    const Vec3& u = s.unit_positions[i];
    if (!on[i] || (pattern == "cap" && u[2] > 0.6)) continue;  // z > 0.6: 20 % of the sphere's area
    const double push = 1.0 + 0.5 * std::sin(3 * u[0] + shift) + 0.5 * u01(noise);
    C.push_back({i, V[i] + push * u});
  }
  return C;
}

const Fixture& fixture(int side) {
  static std::map<int, std::unique_ptr<Fixture>> all;
  auto& f = all[side];
  if (f) return *f;
  f = std::make_unique<Fixture>();
  f->sphere = make_quad_sphere(side);
  const QuadSphere& s = f->sphere;
  std::vector<Vec3> V(s.unit_positions.size());
  for (std::size_t i = 0; i < V.size(); ++i) {  // a smoothly perturbed 30 mm sphere, off the origin
    const Vec3& u = s.unit_positions[i];
    V[i] = Vec3{-40, 120, 900} + (30 + 3 * u[0] * u[1] + 2 * u[2] * u[2]) * u;
  }
  LaplacianSolver direct(s.neighbours, {.method = LaplacianMethod::direct_ldlt});
  for (std::string pattern : {"r30", "r70", "r95", "cap"}) {
    Case c;
    c.positions = V;
    c.delta = laplacian_coordinates(s.neighbours, V);
    c.previous_solution = direct.solve(c.delta, make_constraints(s, V, pattern, 0, 0.0));
    c.constraints = make_constraints(s, V, pattern, 7, 0.2);
    c.reference = direct.solve(c.delta, c.constraints);
    f->cases[pattern] = std::move(c);
  }
  return *f;
}

double max_dist(const std::vector<Vec3>& a, const std::vector<Vec3>& b) {
  double d = 0;
  for (std::size_t i = 0; i < a.size(); ++i) d = std::max(d, norm(a[i] - b[i]));
  return d;
}

enum class Variant { ldlt, cholmod, cg_prev, cg_positions, cg_plain_prev };

void run(benchmark::State& state, int side, const std::string& pattern, Variant variant) {
  const Fixture& f = fixture(side);
  const Case& c = f.cases.at(pattern);
  LaplacianOptions o;
  o.method = variant == Variant::ldlt      ? LaplacianMethod::direct_ldlt
             : variant == Variant::cholmod ? LaplacianMethod::direct_cholmod
                                           : LaplacianMethod::cg_warm;
  if (variant == Variant::cg_plain_prev) {
    o.cg_deflation_hops = 1 << 30;  // never deflate: plain Jacobi-PCG
    o.cg_max_iterations = 20000;
  }
  const std::vector<Vec3>* guess = variant == Variant::cg_positions ? &c.positions
                                   : (variant == Variant::cg_prev || variant == Variant::cg_plain_prev)
                                       ? &c.previous_solution
                                       : nullptr;
  LaplacianSolver solver(f.sphere.neighbours, o);
  std::vector<Vec3> X = solver.solve(c.delta, c.constraints, guess);  // warm-up, and the accuracy counters
  const LaplacianSolveReport report = solver.last_report();
  for (auto _ : state) {
    X = solver.solve(c.delta, c.constraints, guess);
    benchmark::DoNotOptimize(X.data());
  }
  state.counters["err_mm"] = max_dist(X, c.reference);
  double column_error = 0;  // what cg_tolerance_mm bounds: the 2-norm error of each coordinate column
  for (int k = 0; k < 3; ++k) {
    double e2 = 0;
    for (std::size_t i = 0; i < X.size(); ++i) e2 += (X[i][k] - c.reference[i][k]) * (X[i][k] - c.reference[i][k]);
    column_error = std::max(column_error, std::sqrt(e2));
  }
  state.counters["col_err_mm"] = column_error;
  state.counters["est_mm"] = report.cg_error_estimate_mm;
  state.counters["iters"] = report.cg_iterations;
  state.counters["deflated"] = report.deflated;
  state.counters["fell_back"] = report.fell_back;
  state.counters["constrained"] = static_cast<double>(c.constraints.size()) / static_cast<double>(c.positions.size());
}

void construct(benchmark::State& state, int side, LaplacianMethod method) {
  const Fixture& f = fixture(side);
  for (auto _ : state) {
    LaplacianSolver solver(f.sphere.neighbours, {.method = method});
    benchmark::DoNotOptimize(&solver);
  }
}

const bool registered = [] {
  const std::pair<Variant, const char*> variants[] = {{Variant::ldlt, "direct_ldlt"},
                                                      {Variant::cholmod, "direct_cholmod"},
                                                      {Variant::cg_prev, "cg_warm/guess:prev"},
                                                      {Variant::cg_positions, "cg_warm/guess:positions"},
                                                      {Variant::cg_plain_prev, "cg_plain_jacobi/guess:prev"}};
  for (int side : {32, 64}) {
    for (auto [method, name] :
         {std::pair{LaplacianMethod::direct_ldlt, "direct_ldlt"},
          std::pair{LaplacianMethod::direct_cholmod, "direct_cholmod"}, std::pair{LaplacianMethod::cg_warm, "cg_warm"}})
      benchmark::RegisterBenchmark(("construct/side:" + std::to_string(side) + "/" + name).c_str(), construct, side,
                                   method)
          ->Unit(benchmark::kMillisecond);
    for (std::string pattern : {"r30", "r70", "r95", "cap"})
      for (auto [variant, name] : variants)
        benchmark::RegisterBenchmark(("solve/side:" + std::to_string(side) + "/" + pattern + "/" + name).c_str(), run,
                                     side, pattern, variant)
            ->Unit(benchmark::kMillisecond);
  }
  return true;
}();

}  // namespace

BENCHMARK_MAIN();
