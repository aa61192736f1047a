#pragma once
// Uniform-weight Laplacian and the least-squares Laplacian deformation of METHOD.md §3 step 5 (Sorkine et al. 2004).
// delta_i = (1/|N_i|) sum_{j in N_i} v_j - v_i. The deformation minimises ||L V' - Delta||^2 + w^2 ||P V' - V_p||^2 per
// coordinate, i.e. solves the normal equations (L^T L + w^2 P^T P) V' = L^T Delta + w^2 P^T V_p.
//
// The pattern of A = L^T L + w^2 P^T P is that of L^T L (constraints only add to its diagonal). The direct methods run
// the symbolic analysis once and refactorise numerically per solve, x, y, z as one 3-column right-hand side; that is
// exact up to rounding but the numeric factorisation of the 2-ring pattern costs O(V^1.5). The default, cg_warm, runs
// conjugate gradients from the caller's guess (the current positions or the previous solution): A is applied as L^T
// (L X) + w^2 P^T P X, preconditioned by its diagonal (Jacobi). Where some vertex lies >= cg_deflation_hops from every
// constraint (a large solitary patch: its smooth modes have eigenvalues ~ diameter^-4, so plain iterations grow like
// diameter^2) the aggregates of 5 vertices without a constraint, smoothed twice by neighbour averaging, span a coarse
// space solved exactly each iteration (deflated CG, Saad et al. 2000). Each coordinate column stops when its error
// estimate ||D^-1/2 r|| / (theta sqrt(min D)) <= cg_tolerance_mm (D = diag A, theta = smallest Ritz value of CG's
// Lanczos matrix; deflated, times the norm of the oblique coarse projector, as the error is only A-orthogonal to the
// coarse space); not converged in cg_max_iterations, or any breakdown, falls back to the direct LDLT, so the result is
// never an unconverged iterate. Deterministic: sequential, fixed order, no state carried between solves.
//
// Measured, one run of bench/bench_laplacian (Release, shared 2-core machine at load ~5, CPU ms per solve), 30 mm
// sphere, warm start = the exact solution of the previous system (10 % of the constraint flags flipped, targets moved
// <= 0.6 mm); err = max |x - x_ldlt| over vertices (mm); patterns: 30/70/95 % of the vertices constrained at random,
// cap = a contiguous 20 % cap without constraints and 70 % elsewhere:
//                        r30                r70              r95              cap
//   side 32 (6144 vertices; construct: ldlt 26 ms, cholmod 7 ms, cg_warm 2 ms)
//   direct_ldlt          36.7               34.4             32.1             33.5
//   direct_cholmod       42.4               37.6             40.0             54.6        (err <= 1.1e-9)
//   cg_warm              7.0 (69 it)        3.5 (32 it)      2.4 (23 it)      12.6 (62 it, deflated)
//     err                5.7e-6             6.4e-6           1.4e-5           3.3e-7
//   plain Jacobi-CG      6.8                3.2              2.4              89 (973 it)
//   side 64 (24576 vertices; construct: ldlt 29 ms, cholmod 27 ms, cg_warm 10 ms)
//   direct_ldlt          381                378              390              424
//   direct_cholmod       405                351              356              524         (err <= 1.9e-8)
//   cg_warm              53 (72, deflated)  17.7 (40 it)     11.6 (24 it)     98 (77 it, deflated)
//     err                1.2e-6             1.0e-5           1.5e-5           5.5e-7
//   plain Jacobi-CG      36.5 (88 it)       17.7             18.5             1661 (3738 it)
// So cg_warm is 5-34x faster than the refactorisation (2.7x and 4.3x for the cap), and its error stays 7-300x below
// the 1e-4 mm default (the column 2-norm errors, which the estimate bounds, are 0.05-0.4 of it). Warm-started from the
// current positions instead it takes ~15 % more iterations. In the deformation loop itself (the phantom liver of
// tests/unit/test_segment_stage.cpp: 4 spheres of side 32, 150 iterations, warm start = current positions) the 600
// solves took 36 iterations on average (max 69; 144 deflated, patches up to 9 hops deep), 4.1 ms each, none fell
// back; without deflation 79 (max 278), 8.3 ms. The 4-hop threshold is set by that loop (6 left a 103-iteration
// solve, 0 deflated twice as often for the same total); on r30 at side 64 it costs more than it saves. CHOLMOD's
// supernodal LLT gains nothing here: this machine's BLAS is the reference one and the factors are small (nnz(L) ~
// 0.5 M at side 32); kept as an option.
#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/params.h"

namespace psm {

//! Uniform-weight Laplacian coordinates of every vertex, #V. \pre every vertex has >= 1 neighbour, indices in range.
//! \throw psm::InvalidInput on a size mismatch, an out-of-range or self neighbour, or a vertex without neighbours.
std::vector<Vec3> laplacian_coordinates(const std::vector<std::array<std::int32_t, 4>>& neighbours,
                                        const std::vector<Vec3>& positions);
std::vector<Vec3> laplacian_coordinates(const std::vector<std::vector<std::int32_t>>& neighbours,
                                        const std::vector<Vec3>& positions);

//! Tangential relaxation (psmesh addition, IterationOptions::tangential_relaxation): every vertex moves lambda times
//! the part of its Laplacian coordinate orthogonal to its normal, v_i + lambda (delta_i - (delta_i . n_i) n_i). That
//! spreads the vertices evenly over the surface and moves none of them along its normal. \pre normals of unit length.
//! \throw psm::InvalidInput as laplacian_coordinates, on #normals != #V or lambda outside [0, 1].
std::vector<Vec3> relax_tangentially(const std::vector<std::array<std::int32_t, 4>>& neighbours,
                                     const std::vector<Vec3>& positions, const std::vector<Vec3>& normals, double lambda);

//! How the direct methods factorise (both give the same result up to rounding).
enum class Factorisation {
  analyse_once,        //!< symbolic analysis once, numeric refactorisation per solve (default)
  compute_each_solve,  //!< full analyse + factorise per solve: for benchmarking and as a fallback
};

//! How LaplacianSolver::solve solves the normal equations.
enum class LaplacianMethod {
  direct_ldlt,     //!< Eigen SimplicialLDLT (AMD ordering); exact up to rounding
  direct_cholmod,  //!< CHOLMOD supernodal LLT (its default ordering, the system BLAS); exact up to rounding
  //! Default. With an initial guess: preconditioned conjugate gradients from it (see the top of this header), stopped
  //! when the estimated error of every coordinate is below cg_tolerance_mm; not converged within cg_max_iterations
  //! (or any breakdown) falls back to direct_ldlt. Without an initial guess: direct_ldlt.
  cg_warm,
};

struct LaplacianOptions {
  //! w, the weight of each positional constraint row against the Laplacian rows (dimensionless; both residuals are in
  //! mm). 1.0 is Sorkine's and the thesis's plain [L; P] system: constraints are soft and the constrained vertices
  //! miss their targets by at most ||L V_c - Delta|| / w for any V_c meeting them. Must be finite and > 0.
  double constraint_weight = 1.0;
  //! Direct solves only (direct_* and the direct solves of cg_warm). The symbolic analysis of cg_warm is done at its
  //! first direct solve rather than at construction.
  Factorisation factorisation = Factorisation::analyse_once;
  LaplacianMethod method = LaplacianMethod::cg_warm;
  //! cg_warm: stop when the estimated error ||x - x*||_2 of each coordinate column (x, y, z over all vertices; x* the
  //! exact solution), mm, is at most this; then every coordinate of every vertex is within it and every vertex within
  //! sqrt(3) times it. An estimate, not a proof: its Ritz value approaches the smallest eigenvalue from above (see the
  //! top of this header; measured, the true column errors are 0.05-0.4 of it). Must be finite and > 0.
  double cg_tolerance_mm = 1e-4;
  //! cg_warm: CG iterations at most before the direct fallback; >= 0 (0 = always fall back).
  int cg_max_iterations = 300;
  //! cg_warm: deflate (add the aggregation coarse space) when some vertex lies at least this many mesh edges (hops)
  //! from every constrained vertex; >= 0 (0 = always, a huge value = never).
  int cg_deflation_hops = 4;

  std::vector<Param> params() {
    return {real("constraint_weight", constraint_weight, 1e-3, 1e3, "",
                 "weight of each positional constraint row against the Laplacian rows (1 = the thesis)"),
            choice("method", method,
                   {{LaplacianMethod::cg_warm, "cg_warm"},
                    {LaplacianMethod::direct_ldlt, "direct_ldlt"},
                    {LaplacianMethod::direct_cholmod, "direct_cholmod"}},
                   "solver: warm-started conjugate gradients (direct LDLT fallback), or a direct factorisation"),
            real("cg_tolerance_mm", cg_tolerance_mm, 1e-9, 1.0, "mm", "cg_warm: estimated error per coordinate"),
            integer("cg_max_iterations", cg_max_iterations, 0, 100000, "", "cg_warm: iterations before the fallback"),
            integer("cg_deflation_hops", cg_deflation_hops, 0, 1000000, "edges",
                    "cg_warm: deflate when some vertex is this far from every constraint")};
  }
};

//! A positional constraint: vertex `vertex` should move to `target_lps_mm`.
struct Constraint {
  std::int32_t vertex = -1;
  Vec3 target_lps_mm{0, 0, 0};
};

//! What the last LaplacianSolver::solve did.
struct LaplacianSolveReport {
  //! The method that produced the result: cg_warm, or the direct method (also after a cg_warm fallback).
  LaplacianMethod method = LaplacianMethod::direct_ldlt;
  bool warm_started = false;          //!< CG ran from the initial guess (cg_warm with a guess)
  bool deflated = false;              //!< CG used the aggregation coarse space (see cg_deflation_hops)
  bool fell_back = false;             //!< CG did not converge (or broke down) and the direct solve gave the result
  int cg_iterations = 0;              //!< CG iterations, max over the three coordinates
  double cg_error_estimate_mm = 0.0;  //!< the stopping estimate at the end, max over the coordinates
};

//! Least-squares Laplacian deformation over a fixed connectivity. Construct once per mesh (builds L, L^T L and, for
//! the direct methods, the symbolic factorisation), then call solve() every iteration. One object per sphere;
//! solve() is not reentrant. No threads of its own (CHOLMOD may use OpenMP inside, deterministically).
//! The fixed part of a mesh's Laplacian system (L, L^T, L^T L and its pattern, connected components), built once
//! per connectivity and shared, read-only, by every LaplacianSolver of meshes with that connectivity (e.g. the
//! spheres of one deform() call). Opaque.
struct LaplacianStructure;

//! \throw psm::InvalidInput on bad neighbour lists (see laplacian_coordinates).
std::shared_ptr<const LaplacianStructure> laplacian_structure(
    const std::vector<std::array<std::int32_t, 4>>& neighbours);

class LaplacianSolver {
 public:
  //! \throw psm::InvalidInput on bad neighbour lists (see laplacian_coordinates) or options.
  explicit LaplacianSolver(const std::vector<std::array<std::int32_t, 4>>& neighbours,
                           const LaplacianOptions& options = {});
  explicit LaplacianSolver(const std::vector<std::vector<std::int32_t>>& neighbours,
                           const LaplacianOptions& options = {});
  //! On a shared structure (solving gives the same results as a solver built from the neighbour lists).
  //! \throw psm::InvalidInput on a null structure or bad options.
  explicit LaplacianSolver(std::shared_ptr<const LaplacianStructure> structure, const LaplacianOptions& options = {});
  ~LaplacianSolver();
  LaplacianSolver(LaplacianSolver&&) noexcept;
  LaplacianSolver& operator=(LaplacianSolver&&) noexcept;

  int vertex_count() const;

  //! New positions V' (LPS mm, #V) for the target Laplacian coordinates `delta` (#V; the caller sets delta = 0 for
  //! mesh-intersecting vertices) and the positional constraints (a vertex constrained twice gets both rows).
  //! `initial_guess` (#V, LPS mm, optional): where cg_warm starts, e.g. the current positions or the previous
  //! solution; the direct methods only validate it. The result is a function of the arguments alone (not of earlier
  //! calls) and bit-identical for equal arguments.
  //! \throw psm::InvalidInput on a size mismatch, a bad vertex index or non-finite input (initial guess included).
  //! \throw psm::SolverError when the system is singular (some connected component of the mesh has no constraint,
  //! e.g. no constraints at all: L^T L has rank N - #components) or the (direct) factorisation or solve fails.
  std::vector<Vec3> solve(const std::vector<Vec3>& delta, const std::vector<Constraint>& constraints,
                          const std::vector<Vec3>* initial_guess = nullptr);

  //! What the last successful solve() did (method, CG iterations, fallback).
  const LaplacianSolveReport& last_report() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace psm
