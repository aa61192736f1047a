// Uniform Laplacian and the least-squares deformation solve. L is stored column-major (rows: vertices, L_ii = -1,
// L_ij = 1/|N_i|). The normal matrix A = L^T L + w^2 P^T P shares L^T L's sparsity pattern, so solve() copies the
// values of L^T L into A, adds w^2 on the constrained diagonal entries (their offsets are precomputed) and refactorises
// with the symbolic analysis done at construction.
#include "stages/segment/laplacian.h"

#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#include <cmath>
#include <optional>
#include <string>

#include "pipeline/errors.h"

namespace psm {
namespace {

using Adjacency = std::vector<std::vector<std::int32_t>>;
using SpMat = Eigen::SparseMatrix<double>;

Adjacency to_adjacency(const std::vector<std::array<std::int32_t, 4>>& neighbours) {
  Adjacency adj(neighbours.size());
  for (std::size_t i = 0; i < neighbours.size(); ++i) adj[i].assign(neighbours[i].begin(), neighbours[i].end());
  return adj;
}

void validate_adjacency(const Adjacency& adj, const char* where) {
  const auto n = static_cast<std::int64_t>(adj.size());
  if (n == 0) throw InvalidInput(std::string(where) + ": no vertices");
  for (std::int64_t i = 0; i < n; ++i) {
    if (adj[i].empty()) throw InvalidInput(std::string(where) + ": vertex " + std::to_string(i) + " has no neighbours");
    for (std::int32_t j : adj[i])
      if (j < 0 || j >= n || j == i)
        throw InvalidInput(std::string(where) + ": vertex " + std::to_string(i) + " has bad neighbour " +
                           std::to_string(j) + " (vertex count " + std::to_string(n) + ")");
  }
}

std::vector<Vec3> coordinates(const Adjacency& adj, const std::vector<Vec3>& positions) {
  validate_adjacency(adj, "laplacian_coordinates");
  if (positions.size() != adj.size())
    throw InvalidInput("laplacian_coordinates: " + std::to_string(positions.size()) + " positions for " +
                       std::to_string(adj.size()) + " vertices");
  std::vector<Vec3> delta(adj.size());
  for (std::size_t i = 0; i < adj.size(); ++i) {
    Vec3 sum{0, 0, 0};
    for (std::int32_t j : adj[i]) sum = sum + positions[j];
    delta[i] = (1.0 / static_cast<double>(adj[i].size())) * sum - positions[i];
  }
  return delta;
}

//! Connected component of each vertex (the graph made symmetric); returns the number of components.
int label_components(const Adjacency& adj, std::vector<int>& component) {
  const auto n = adj.size();
  Adjacency sym(n);
  for (std::size_t i = 0; i < n; ++i)
    for (std::int32_t j : adj[i]) {
      sym[i].push_back(j);
      sym[j].push_back(static_cast<std::int32_t>(i));
    }
  component.assign(n, -1);
  int count = 0;
  std::vector<std::int32_t> stack;
  for (std::size_t seed = 0; seed < n; ++seed) {
    if (component[seed] >= 0) continue;
    component[seed] = count;
    stack.assign(1, static_cast<std::int32_t>(seed));
    while (!stack.empty()) {
      const std::int32_t v = stack.back();
      stack.pop_back();
      for (std::int32_t j : sym[v])
        if (component[j] < 0) {
          component[j] = count;
          stack.push_back(j);
        }
    }
    ++count;
  }
  return count;
}

}  // namespace

std::vector<Vec3> laplacian_coordinates(const std::vector<std::array<std::int32_t, 4>>& neighbours,
                                        const std::vector<Vec3>& positions) {
  return coordinates(to_adjacency(neighbours), positions);
}

std::vector<Vec3> laplacian_coordinates(const std::vector<std::vector<std::int32_t>>& neighbours,
                                        const std::vector<Vec3>& positions) {
  return coordinates(neighbours, positions);
}

struct LaplacianSolver::Impl {
  int n = 0;
  LaplacianOptions options;
  std::vector<int> component;
  int component_count = 0;
  SpMat L, Lt, LtL, A;
  std::vector<Eigen::Index> diagonal_offset;  //!< per vertex: index of (i, i) in LtL's / A's value array
  Eigen::SimplicialLDLT<SpMat> ldlt;

  Impl(const Adjacency& adj, const LaplacianOptions& opts) : n(static_cast<int>(adj.size())), options(opts) {
    validate_adjacency(adj, "LaplacianSolver");
    if (!std::isfinite(options.constraint_weight) || options.constraint_weight <= 0)
      throw InvalidInput("LaplacianSolver: constraint_weight must be finite and > 0, got " +
                         std::to_string(options.constraint_weight));
    component_count = label_components(adj, component);
    std::vector<Eigen::Triplet<double>> triplets;
    for (int i = 0; i < n; ++i) {
      triplets.emplace_back(i, i, -1.0);
      const double w = 1.0 / static_cast<double>(adj[i].size());
      for (std::int32_t j : adj[i]) triplets.emplace_back(i, j, w);  // duplicates sum, as in the delta formula
    }
    L.resize(n, n);
    L.setFromTriplets(triplets.begin(), triplets.end());
    Lt = L.transpose();
    LtL = (Lt * L).pruned(0.0, 0.0);  // drop exact cancellations; the pattern is fixed from here on
    LtL.makeCompressed();
    diagonal_offset.assign(n, -1);
    for (int c = 0; c < n; ++c)
      for (Eigen::Index k = LtL.outerIndexPtr()[c]; k < LtL.outerIndexPtr()[c + 1]; ++k)
        if (LtL.innerIndexPtr()[k] == c) diagonal_offset[c] = k;
    for (int c = 0; c < n; ++c)  // (L^T L)_ii = sum_k L_ki^2 >= L_ii^2 = 1: always structurally present
      if (diagonal_offset[c] < 0)
        throw InternalError("LaplacianSolver: L^T L lacks diagonal entry " + std::to_string(c));
    A = LtL;
    if (options.factorisation == Factorisation::analyse_once) {
      ldlt.analyzePattern(A);
      if (ldlt.info() != Eigen::Success)
        throw SolverError("LaplacianSolver: symbolic analysis failed for " + std::to_string(n) + " vertices");
    }
  }
};

LaplacianSolver::LaplacianSolver(const std::vector<std::array<std::int32_t, 4>>& neighbours,
                                 const LaplacianOptions& options)
    : impl_(std::make_unique<Impl>(to_adjacency(neighbours), options)) {}
LaplacianSolver::LaplacianSolver(const std::vector<std::vector<std::int32_t>>& neighbours,
                                 const LaplacianOptions& options)
    : impl_(std::make_unique<Impl>(neighbours, options)) {}
LaplacianSolver::~LaplacianSolver() = default;
LaplacianSolver::LaplacianSolver(LaplacianSolver&&) noexcept = default;
LaplacianSolver& LaplacianSolver::operator=(LaplacianSolver&&) noexcept = default;

int LaplacianSolver::vertex_count() const { return impl_->n; }

std::vector<Vec3> LaplacianSolver::solve(const std::vector<Vec3>& delta, const std::vector<Constraint>& constraints) {
  Impl& s = *impl_;
  const std::string counts = std::to_string(s.n) + " vertices, " + std::to_string(constraints.size()) + " constraints";
  if (static_cast<int>(delta.size()) != s.n)
    throw InvalidInput("LaplacianSolver::solve: " + std::to_string(delta.size()) + " Laplacian coordinates for " +
                       std::to_string(s.n) + " vertices");
  for (int i = 0; i < s.n; ++i)
    if (!all_finite(delta[i]))
      throw InvalidInput("LaplacianSolver::solve: delta of vertex " + std::to_string(i) + " is not finite");
  std::vector<char> component_constrained(s.component_count, 0);
  for (const Constraint& c : constraints) {
    if (c.vertex < 0 || c.vertex >= s.n)
      throw InvalidInput("LaplacianSolver::solve: constraint on vertex " + std::to_string(c.vertex) +
                         " out of range (" + counts + ")");
    if (!all_finite(c.target_lps_mm))
      throw InvalidInput("LaplacianSolver::solve: target of vertex " + std::to_string(c.vertex) + " is not finite");
    component_constrained[s.component[c.vertex]] = 1;
  }
  // L^T L is singular on every connected component without a constraint (L 1 = 0 there); LDLT would not notice
  // reliably (the last pivot is rounding noise, not an exact zero), so reject it up front.
  for (int k = 0; k < s.component_count; ++k)
    if (!component_constrained[k])
      throw SolverError("LaplacianSolver::solve: singular system, connected component " + std::to_string(k) + " of " +
                        std::to_string(s.component_count) + " has no constraint (" + counts + ")");

  const double w2 = s.options.constraint_weight * s.options.constraint_weight;
  std::copy(s.LtL.valuePtr(), s.LtL.valuePtr() + s.LtL.nonZeros(), s.A.valuePtr());
  Eigen::MatrixX3d B(s.n, 3);
  {
    Eigen::MatrixX3d D(s.n, 3);
    for (int i = 0; i < s.n; ++i) D.row(i) << delta[i][0], delta[i][1], delta[i][2];
    B = s.Lt * D;
  }
  for (const Constraint& c : constraints) {
    s.A.valuePtr()[s.diagonal_offset[c.vertex]] += w2;
    for (int k = 0; k < 3; ++k) B(c.vertex, k) += w2 * c.target_lps_mm[k];
  }

  if (s.options.factorisation == Factorisation::analyse_once)
    s.ldlt.factorize(s.A);
  else
    s.ldlt.compute(s.A);
  if (s.ldlt.info() != Eigen::Success)
    throw SolverError("LaplacianSolver::solve: LDLT factorisation failed (" + counts + ")");
  // With every component constrained A is symmetric positive definite: a non-positive pivot means breakdown.
  const double d_min = s.ldlt.vectorD().minCoeff();
  if (!(d_min > 0))
    throw SolverError("LaplacianSolver::solve: non-positive LDLT pivot " + std::to_string(d_min) + " (" + counts + ")");
  const Eigen::MatrixX3d X = s.ldlt.solve(B);
  if (s.ldlt.info() != Eigen::Success)
    throw SolverError("LaplacianSolver::solve: LDLT back-substitution failed (" + counts + ")");
  if (!X.allFinite()) throw SolverError("LaplacianSolver::solve: non-finite solution (" + counts + ")");

  std::vector<Vec3> out(s.n);
  for (int i = 0; i < s.n; ++i) out[i] = {X(i, 0), X(i, 1), X(i, 2)};
  return out;
}

}  // namespace psm
