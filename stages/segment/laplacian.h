#pragma once
// Uniform-weight Laplacian and the least-squares Laplacian deformation of METHOD.md §3 step 5 (Sorkine et al. 2004).
// delta_i = (1/|N_i|) sum_{j in N_i} v_j - v_i. The deformation minimises ||L V' - Delta||^2 + w^2 ||P V' - V_p||^2 per
// coordinate, i.e. solves the normal equations (L^T L + w^2 P^T P) V' = L^T Delta + w^2 P^T V_p.
//
// Factorisation strategy (the psmesh decision of §3.5): the pattern of L^T L + w^2 P^T P is the pattern of L^T L
// (constraints only add to its diagonal, which L^T L always holds), so LaplacianSolver runs SimplicialLDLT's
// analyzePattern (AMD ordering + elimination tree) once at construction and each solve() only refactorises numerically
// and back-substitutes x, y, z as one 3-column right-hand side. Measured (Release, 30 % of vertices constrained,
// the [segment_bench] test in tests/unit/test_segment_sphere.cpp, on a shared 2-core machine under load, so +-40 %):
//   side 32 (6144 vertices):  refactor 53-92 ms/solve, compute() every time 61-98 ms/solve
//   side 64 (24576 vertices): refactor 560-1010 ms/solve, compute() every time 593-1080 ms/solve
// so the reuse saves only ~6-13 %: the numeric LDLT of the 2-ring pattern dominates. The analysis costs ~30 / ~150 ms
// once at construction.
#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "pipeline/geometry.h"

namespace psm {

//! Uniform-weight Laplacian coordinates of every vertex, #V. \pre every vertex has >= 1 neighbour, indices in range.
//! \throw psm::InvalidInput on a size mismatch, an out-of-range or self neighbour, or a vertex without neighbours.
std::vector<Vec3> laplacian_coordinates(const std::vector<std::array<std::int32_t, 4>>& neighbours,
                                        const std::vector<Vec3>& positions);
std::vector<Vec3> laplacian_coordinates(const std::vector<std::vector<std::int32_t>>& neighbours,
                                        const std::vector<Vec3>& positions);

//! How LaplacianSolver::solve factorises (both give the same result up to rounding).
enum class Factorisation {
  analyse_once,        //!< symbolic analysis at construction, numeric refactorisation per solve (default)
  compute_each_solve,  //!< full analyse + factorise per solve: for benchmarking and as a fallback
};

struct LaplacianOptions {
  //! w, the weight of each positional constraint row against the Laplacian rows (dimensionless; both residuals are in
  //! mm). 1.0 is Sorkine's and the thesis's plain [L; P] system: constraints are soft and the constrained vertices
  //! miss their targets by at most ||L V_c - Delta|| / w for any V_c meeting them. Must be finite and > 0.
  double constraint_weight = 1.0;
  Factorisation factorisation = Factorisation::analyse_once;
};

//! A positional constraint: vertex `vertex` should move to `target_lps_mm`.
struct Constraint {
  std::int32_t vertex = -1;
  Vec3 target_lps_mm{0, 0, 0};
};

//! Least-squares Laplacian deformation over a fixed connectivity. Construct once per mesh (builds L, L^T L and the
//! symbolic factorisation), then call solve() every iteration. One object per sphere; solve() is not reentrant.
class LaplacianSolver {
 public:
  //! \throw psm::InvalidInput on bad neighbour lists (see laplacian_coordinates) or options.
  explicit LaplacianSolver(const std::vector<std::array<std::int32_t, 4>>& neighbours,
                           const LaplacianOptions& options = {});
  explicit LaplacianSolver(const std::vector<std::vector<std::int32_t>>& neighbours,
                           const LaplacianOptions& options = {});
  ~LaplacianSolver();
  LaplacianSolver(LaplacianSolver&&) noexcept;
  LaplacianSolver& operator=(LaplacianSolver&&) noexcept;

  int vertex_count() const;

  //! New positions V' (LPS mm, #V) for the target Laplacian coordinates `delta` (#V; the caller sets delta = 0 for
  //! mesh-intersecting vertices) and the positional constraints (a vertex constrained twice gets both rows).
  //! \throw psm::InvalidInput on a size mismatch, a bad vertex index or non-finite input.
  //! \throw psm::SolverError when the system is singular (some connected component of the mesh has no constraint,
  //! e.g. no constraints at all: L^T L has rank N - #components) or Eigen's factorisation or solve fails.
  std::vector<Vec3> solve(const std::vector<Vec3>& delta, const std::vector<Constraint>& constraints);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace psm
