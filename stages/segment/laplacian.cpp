// Uniform Laplacian and the least-squares deformation solve. L is stored column-major (rows: vertices, L_ii = -1,
// L_ij = 1/|N_i|). The normal matrix A = L^T L + w^2 P^T P shares L^T L's sparsity pattern, so solve() copies the
// values of L^T L into A and adds w^2 on the constrained diagonal entries (their offsets are precomputed). The direct
// methods refactorise A with the symbolic analysis done once; cg_warm runs a (deflated) Jacobi-preconditioned CG from
// the caller's guess, applying A as L^T (L X) + diag(w^2 counts) X, with the direct solve as its fallback. Everything
// is sequential, in a fixed order.
#include "stages/segment/laplacian.h"

#include <Eigen/CholmodSupport>
#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <string>

#include "pipeline/errors.h"

namespace psm {
namespace {

using Adjacency = std::vector<std::vector<std::int32_t>>;
using SpMat = Eigen::SparseMatrix<double>;
//! #V x 3 coordinates, one vertex per row (x, y, z interleaved: the three CG systems share each matrix pass).
using Block = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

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

Adjacency symmetrised(const Adjacency& adj) {
  Adjacency sym(adj.size());
  for (std::size_t i = 0; i < adj.size(); ++i)
    for (std::int32_t j : adj[i]) {
      sym[i].push_back(j);
      sym[j].push_back(static_cast<std::int32_t>(i));
    }
  for (auto& s : sym) {
    std::sort(s.begin(), s.end());
    s.erase(std::unique(s.begin(), s.end()), s.end());
  }
  return sym;
}

//! Connected component of each vertex of the symmetric graph `sym`; returns the number of components.
int label_components(const Adjacency& sym, std::vector<int>& component) {
  const auto n = sym.size();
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

// ---------------------------------------------------------------------------------------------------- CG kernels

//! Y = M X + diag(weight) X row by row, M given by its rows as the columns of `rows` (a column-major matrix of M^T);
//! returns the per-column dot products of X and Y.
Eigen::Array3d multiply_rows(const SpMat& rows, const double* weight, const Block& X, const Block& V, Block& Y) {
  const auto* outer = rows.outerIndexPtr();
  const auto* inner = rows.innerIndexPtr();
  const double* value = rows.valuePtr();
  const double* v = V.data();
  const double* x = X.data();
  double* y = Y.data();
  double d0 = 0, d1 = 0, d2 = 0;
  for (Eigen::Index j = 0; j < rows.outerSize(); ++j) {
    const double w = weight ? weight[j] : 0.0;
    double a = w * x[3 * j], b = w * x[3 * j + 1], c = w * x[3 * j + 2];
    for (auto k = outer[j]; k < outer[j + 1]; ++k) {
      const double m = value[k];
      const double* vi = v + 3 * static_cast<Eigen::Index>(inner[k]);
      a += m * vi[0];
      b += m * vi[1];
      c += m * vi[2];
    }
    y[3 * j] = a;
    y[3 * j + 1] = b;
    y[3 * j + 2] = c;
    d0 += x[3 * j] * a;
    d1 += x[3 * j + 1] * b;
    d2 += x[3 * j + 2] * c;
  }
  return {d0, d1, d2};
}

//! The normal matrix without forming it, A = L^T L + diag(weight): two passes of 5 entries per row on a quad-sphere
//! (one pass of the 13 of the assembled L^T L measured ~25 % slower).
struct NormalOperator {
  const SpMat& L;   //!< column-major: its columns are the rows of L^T
  const SpMat& Lt;  //!< column-major: its columns are the rows of L
  const Eigen::VectorXd& weight;
  mutable Block T;

  //! Y = A X; returns the per-column dot products of X and Y.
  Eigen::Array3d apply(const Block& X, Block& Y) const {
    T.resize(X.rows(), 3);
    multiply_rows(Lt, nullptr, X, X, T);              // T = L X
    return multiply_rows(L, weight.data(), X, T, Y);  // Y = L^T T + diag(weight) X
  }
};

//! One pass of a CG step: X += alpha P, R -= alpha Q (per column), then Z = D^-1 R; returns the per-column r^T z.
Eigen::Array3d update(const Eigen::Array3d& alpha, const Block& P, const Block& Q,
                      const Eigen::VectorXd& inverse_diagonal, Block& X, Block& R, Block& Z) {
  double d[3] = {0, 0, 0};
  for (Eigen::Index i = 0; i < R.rows(); ++i) {
    const double s = inverse_diagonal[i];
    for (int k = 0; k < 3; ++k) {
      X(i, k) += alpha[k] * P(i, k);
      R(i, k) -= alpha[k] * Q(i, k);
      Z(i, k) = s * R(i, k);
      d[k] += R(i, k) * Z(i, k);
    }
  }
  return {d[0], d[1], d[2]};
}

//! The Lanczos matrix T that CG builds implicitly (Saad, Iterative Methods for Sparse Linear Systems, §6.7.3): from
//! CG's alpha_j, beta_j, T_jj = 1/alpha_j + beta_{j-1}/alpha_{j-1} and T_j,j+1 = sqrt(beta_j)/alpha_j. Its eigenvalues
//! (Ritz values) approach those of the preconditioned matrix; the smallest decreases monotonically towards its
//! smallest eigenvalue (the part of the spectrum the residual has seen).
struct Lanczos {
  std::vector<double> diagonal, off;
  double last_alpha = 0, last_beta = 0;
  double theta =
      std::numeric_limits<double>::infinity();  //!< smallest Ritz value at its last evaluation (rounded down)

  void step(double alpha) {
    if (!diagonal.empty()) off.push_back(std::sqrt(last_beta) / last_alpha);
    diagonal.push_back(1.0 / alpha + (diagonal.empty() ? 0.0 : last_beta / last_alpha));
    last_alpha = alpha;
  }
  //! Eigenvalues of T below x: the negative pivots of T - x I (Sturm count).
  std::size_t count_below(double x) const {
    std::size_t count = 0;
    double q = 1.0;
    for (std::size_t i = 0; i < diagonal.size(); ++i) {
      q = diagonal[i] - x - (i > 0 ? off[i - 1] * off[i - 1] / q : 0.0);
      if (q == 0.0) q = -std::numeric_limits<double>::min();
      if (q < 0.0) ++count;
    }
    return count;
  }
  //! The smallest Ritz value to 1 %, rounded down; 0 when T is not positive definite (rounding breakdown).
  double smallest() {
    if (count_below(0.0) > 0) return theta = 0.0;
    double hi = std::min(theta, *std::min_element(diagonal.begin(), diagonal.end())) * (1.0 + 1e-9);
    for (int k = 0; k < 64 && count_below(hi) == 0; ++k) hi *= 2.0;
    double lo = hi;
    for (int k = 0; k < 400 && lo > 0.0 && count_below(lo) > 0; ++k) lo *= 0.125;
    if (!(lo > 0.0)) return theta = 0.0;
    while (hi > 1.01 * lo) {
      const double mid = std::sqrt(lo * hi);
      (count_below(mid) > 0 ? hi : lo) = mid;
    }
    return theta = lo;
  }
};

// ------------------------------------------------------------------------------------------------------ deflation

constexpr int kAggregateRadius = 1;  //!< hops: aggregates are graph balls of this radius (5 vertices on a grid)

//! Greedy aggregation in vertex order: a vertex whose radius-kAggregateRadius ball is still unassigned roots a new
//! aggregate of that ball; the leftovers then join the smallest-numbered neighbouring aggregate, sweep by sweep.
std::vector<int> aggregate(const Adjacency& sym, int& count) {
  const auto n = sym.size();
  std::vector<int> agg(n, -1), hop(n, -1);
  std::vector<std::int32_t> ball;
  count = 0;
  for (std::size_t v = 0; v < n; ++v) {
    if (agg[v] >= 0) continue;
    ball.assign(1, static_cast<std::int32_t>(v));
    hop[v] = 0;
    bool free = true;
    for (std::size_t h = 0; h < ball.size(); ++h) {
      const std::int32_t u = ball[h];
      if (hop[u] == kAggregateRadius) continue;
      for (std::int32_t j : sym[u])
        if (hop[j] < 0) {
          hop[j] = hop[u] + 1;
          ball.push_back(j);
          free = free && agg[j] < 0;
        }
    }
    for (std::int32_t u : ball) hop[u] = -1;
    if (!free) continue;
    for (std::int32_t u : ball) agg[u] = count;
    ++count;
  }
  for (bool changed = true; changed;) {
    changed = false;
    std::vector<int> next = agg;
    for (std::size_t v = 0; v < n; ++v) {
      if (agg[v] >= 0) continue;
      for (std::int32_t j : sym[v])
        if (agg[j] >= 0 && (next[v] < 0 || agg[j] < next[v])) next[v] = agg[j];
      changed = changed || next[v] >= 0;
    }
    agg.swap(next);
  }
  return agg;  // every vertex assigned: each connected component holds at least one root
}

//! Hops from the farthest vertex to its nearest constrained vertex, counted up to `cap` (multi-source BFS).
int max_hops_to_constraint(const Adjacency& sym, const Eigen::VectorXd& weight, int cap) {
  std::vector<int> hop(sym.size(), -1);
  std::vector<std::int32_t> queue;
  for (std::size_t i = 0; i < sym.size(); ++i)
    if (weight[static_cast<Eigen::Index>(i)] > 0) {
      hop[i] = 0;
      queue.push_back(static_cast<std::int32_t>(i));
    }
  int farthest = 0;
  for (std::size_t h = 0; h < queue.size(); ++h) {
    const std::int32_t u = queue[h];
    farthest = hop[u];
    if (farthest >= cap) break;
    for (std::int32_t j : sym[u])
      if (hop[j] < 0) {
        hop[j] = hop[u] + 1;
        queue.push_back(j);
      }
  }
  return farthest;
}

}  // namespace

// Named, not anonymous: LaplacianSolver::Impl (external linkage) holds one.
namespace laplacian_detail {

//! Coarse space of the deflated CG (Saad, Yeung, Erhel & Guyomarc'h 2000): aggregate indicators smoothed by two
//! neighbour-averaging steps, (I + L)^2 Z_0, of the aggregates without any constrained vertex. The smooth modes of a
//! large unconstrained patch, whose eigenvalues fall like (patch diameter)^-4 and make plain Jacobi-CG crawl, are
//! solved exactly through E = Z^T A Z; elsewhere the constraints keep Jacobi-CG fast and Z has no column.
struct Deflation {
  std::vector<int> aggregate_of;  //!< #V
  SpMat basis;                    //!< #V x #aggregates, all smoothed aggregates
  SpMat Z, AZ;                    //!< the selected columns of basis, and A Z, for the current solve
  Eigen::SimplicialLDLT<SpMat> coarse;
  Eigen::MatrixX3d c;

  Deflation(const Adjacency& sym, const SpMat& L) {
    const auto n = static_cast<Eigen::Index>(sym.size());
    int count = 0;
    aggregate_of = aggregate(sym, count);
    std::vector<Eigen::Triplet<double>> t;
    for (Eigen::Index i = 0; i < n; ++i) t.emplace_back(i, aggregate_of[i], 1.0);
    SpMat Z0(n, count), I(n, n);
    Z0.setFromTriplets(t.begin(), t.end());
    I.setIdentity();
    const SpMat W = L + I;  // neighbour average
    basis = SpMat(W * SpMat(W * Z0)).pruned(0.0, 0.0);
    basis.makeCompressed();
  }

  //! Selects the unconstrained aggregates and factorises their E for the current A; false when there is none or E is
  //! numerically singular (solve without deflation then).
  bool prepare(const SpMat& A, const Eigen::VectorXd& weight) {
    std::vector<char> selected(static_cast<std::size_t>(basis.cols()), 1);
    for (Eigen::Index i = 0; i < weight.size(); ++i)
      if (weight[i] > 0) selected[static_cast<std::size_t>(aggregate_of[i])] = 0;
    std::vector<Eigen::Triplet<double>> t;
    int k = 0;
    for (Eigen::Index a = 0; a < basis.cols(); ++a) {
      if (!selected[static_cast<std::size_t>(a)]) continue;
      for (SpMat::InnerIterator it(basis, a); it; ++it) t.emplace_back(it.row(), k, it.value());
      ++k;
    }
    if (k == 0) return false;
    Z.resize(basis.rows(), k);
    Z.setFromTriplets(t.begin(), t.end());
    AZ = A * Z;
    const SpMat E = Z.transpose() * AZ;
    coarse.compute(E);
    if (coarse.info() != Eigen::Success) return false;
    const Eigen::VectorXd& d = coarse.vectorD();
    return d.minCoeff() > 1e-12 * d.maxCoeff();
  }
  //! ||Q^ A^||_2 of the A^-orthogonal projector Q^ A^ = D^1/2 Z E^-1 (AZ)^T D^-1/2 onto the coarse space, in the
  //! Jacobi-scaled variables (A^ = D^-1/2 A D^-1/2), by power iteration from the ones vector (a lower estimate).
  double projector_norm(const Eigen::VectorXd& diagonal) const {
    const Eigen::VectorXd sqrt_d = diagonal.cwiseSqrt(), inv_sqrt_d = sqrt_d.cwiseInverse();
    Eigen::VectorXd v = Eigen::VectorXd::Ones(diagonal.size()).normalized();
    double sigma2 = 1.0;
    for (int it = 0; it < 30; ++it) {
      const Eigen::VectorXd u = sqrt_d.cwiseProduct(Z * coarse.solve(AZ.transpose() * inv_sqrt_d.cwiseProduct(v)));
      const Eigen::VectorXd w = inv_sqrt_d.cwiseProduct(AZ * coarse.solve(Z.transpose() * sqrt_d.cwiseProduct(u)));
      const double next = w.norm();
      if (!(next > 0) || !std::isfinite(next)) return std::numeric_limits<double>::infinity();
      v = w / next;
      const bool settled = std::abs(next - sigma2) <= 1e-3 * next;
      sigma2 = next;
      if (settled) break;
    }
    return std::max(1.0, std::sqrt(sigma2));
  }
  //! Y += sign Z E^-1 M^T X, with M = Z or AZ.
  void correct(const SpMat& M, const Block& X, Block& Y, double sign) {
    c.noalias() = M.transpose() * X;
    c = coarse.solve(c);
    Y.noalias() += sign * (Z * c);
  }
};

}  // namespace laplacian_detail
using laplacian_detail::Deflation;

namespace {

// ---------------------------------------------------------------------------------------------------------- CG

struct CgResult {
  bool converged = false;
  int iterations = 0;
  double estimate_mm = 0.0;
};

//! Jacobi-preconditioned CG on A X = B from X (3 columns, each stopped on its own when its error estimate is at most
//! `tolerance_mm`), deflated when `deflation` is given. X holds the last iterate; converged is false after
//! `max_iterations`, on a breakdown (p^T A p <= 0, non-finite values) or a non-positive-definite Lanczos matrix.
CgResult conjugate_gradients(const NormalOperator& A, const Eigen::VectorXd& diagonal, const Block& B, Block& X,
                             Deflation* deflation, double tolerance_mm, int max_iterations) {
  const Eigen::Index n = B.rows();
  // Deflated, the error is A-orthogonal to the coarse space; its part in the coarse space's orthogonal complement is
  // what the Ritz bound sees, and the whole is at most ||Q^ A^|| times that (e = (I - Q^ A^) e_perp, and an oblique
  // projector's complement has the projector's norm).
  const double scale = std::sqrt(diagonal.minCoeff()) / (deflation ? deflation->projector_norm(diagonal) : 1.0);
  Block R(n, 3), Zr(n, 3), P = Block::Zero(n, 3), Q(n, 3);
  A.apply(X, Q);
  R = B - Q;
  if (deflation) {  // start A-orthogonal to the coarse space: x += Z E^-1 Z^T r
    deflation->correct(deflation->Z, R, X, 1.0);
    A.apply(X, Q);
    R = B - Q;
  }
  const Eigen::VectorXd inverse_diagonal = diagonal.cwiseInverse();
  Eigen::Array3d rz = update(Eigen::Array3d::Zero(), P, Q, inverse_diagonal, X, R, Zr);
  P = Zr;
  if (deflation) deflation->correct(deflation->AZ, Zr, P, -1.0);
  std::array<Lanczos, 3> lanczos;
  std::array<bool, 3> active{};
  Eigen::Array3d estimate = Eigen::Array3d::Zero();
  CgResult result;
  for (int k = 0; k < 3; ++k) active[k] = rz[k] > 0.0;  // r = 0 exactly: that column is solved
  for (int it = 0; it < max_iterations && (active[0] || active[1] || active[2]); ++it) {
    const Eigen::Array3d pq = A.apply(P, Q);
    Eigen::Array3d alpha = Eigen::Array3d::Zero(), beta = Eigen::Array3d::Zero();
    for (int k = 0; k < 3; ++k)
      if (active[k]) {
        if (!(pq[k] > 0.0) || !std::isfinite(pq[k])) return result;
        alpha[k] = rz[k] / pq[k];
      }
    const Eigen::Array3d rz_next = update(alpha, P, Q, inverse_diagonal, X, R, Zr);
    result.iterations = it + 1;
    for (int k = 0; k < 3; ++k) {
      if (!active[k]) continue;
      if (!std::isfinite(rz_next[k])) return result;
      beta[k] = rz_next[k] / rz[k];
      rz[k] = rz_next[k];
      Lanczos& lz = lanczos[k];
      lz.step(alpha[k]);
      lz.last_beta = beta[k];
      // Error in the D-norm <= ||D^-1/2 r|| / lambda_min(D^-1/2 A D^-1/2), lambda_min estimated by the smallest Ritz
      // value; the 2-norm is at most the D-norm / sqrt(min D). The Ritz value only decreases, so the last one gives a
      // lower estimate: test with it first and evaluate the current one only when that passes.
      estimate[k] = std::sqrt(rz[k]) / (lz.theta * scale);
      if (estimate[k] <= tolerance_mm) {
        if (!(lz.smallest() > 0.0) && rz[k] > 0.0) return result;  // T not positive definite: rounding breakdown
        estimate[k] = std::sqrt(rz[k]) / (lz.theta * scale);
      }
      if (rz[k] == 0.0 || estimate[k] <= tolerance_mm) active[k] = false;
    }
    if (!(active[0] || active[1] || active[2])) break;
    P = Zr + P * beta.matrix().asDiagonal();
    if (deflation) deflation->correct(deflation->AZ, Zr, P, -1.0);
  }
  result.estimate_mm = estimate.maxCoeff();
  result.converged = !(active[0] || active[1] || active[2]) && X.allFinite();
  return result;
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

std::vector<Vec3> relax_tangentially(const std::vector<std::array<std::int32_t, 4>>& neighbours,
                                     const std::vector<Vec3>& positions, const std::vector<Vec3>& normals, double lambda) {
  if (normals.size() != positions.size())
    throw InvalidInput("relax_tangentially: " + std::to_string(normals.size()) + " normals for " +
                       std::to_string(positions.size()) + " vertices");
  if (!(lambda >= 0.0 && lambda <= 1.0))
    throw InvalidInput("relax_tangentially: lambda must be in [0, 1], got " + std::to_string(lambda));
  const std::vector<Vec3> delta = laplacian_coordinates(neighbours, positions);
  std::vector<Vec3> out(positions.size());
  for (std::size_t i = 0; i < positions.size(); ++i)
    out[i] = positions[i] + lambda * (delta[i] - dot(delta[i], normals[i]) * normals[i]);
  return out;
}

struct LaplacianStructure {
  int n = 0;
  Adjacency sym;  //!< symmetric neighbour lists, for components and hop distances
  std::vector<int> component;
  int component_count = 0;
  SpMat L, Lt, LtL;
  std::vector<Eigen::Index> diagonal_offset;  //!< per vertex: index of (i, i) in LtL's / A's value array

  explicit LaplacianStructure(const Adjacency& adj) : n(static_cast<int>(adj.size())) {
    validate_adjacency(adj, "LaplacianSolver");
    sym = symmetrised(adj);
    component_count = label_components(sym, component);
    std::vector<Eigen::Triplet<double>> triplets;
    for (int i = 0; i < n; ++i) {
      triplets.emplace_back(i, i, -1.0);
      const double w = 1.0 / static_cast<double>(adj[i].size());
      for (std::int32_t j : adj[i]) triplets.emplace_back(i, j, w);  // duplicates sum, as in the delta formula
    }
    L.resize(n, n);
    L.setFromTriplets(triplets.begin(), triplets.end());
    Lt = L.transpose();
    // Exact cancellations dropped, in place: the pattern is fixed from here on. (Assigning the pruned() view instead
    // inserts entry by entry with reallocations, a third of the construction's time for a side-32 sphere.)
    LtL = Lt * L;
    LtL.prune(0.0, 0.0);
    LtL.makeCompressed();
    diagonal_offset.assign(n, -1);
    for (int c = 0; c < n; ++c)
      for (Eigen::Index k = LtL.outerIndexPtr()[c]; k < LtL.outerIndexPtr()[c + 1]; ++k)
        if (LtL.innerIndexPtr()[k] == c) diagonal_offset[c] = k;
    for (int c = 0; c < n; ++c)  // (L^T L)_ii = sum_k L_ki^2 >= L_ii^2 = 1: always structurally present
      if (diagonal_offset[c] < 0)
        throw InternalError("LaplacianSolver: L^T L lacks diagonal entry " + std::to_string(c));
  }
};

std::shared_ptr<const LaplacianStructure> laplacian_structure(
    const std::vector<std::array<std::int32_t, 4>>& neighbours) {
  return std::make_shared<const LaplacianStructure>(to_adjacency(neighbours));
}

struct LaplacianSolver::Impl {
  std::shared_ptr<const LaplacianStructure> st;
  int n = 0;
  LaplacianOptions options;
  const Adjacency& sym;
  const std::vector<int>& component;
  int component_count = 0;
  const SpMat &L, &Lt, &LtL;
  const std::vector<Eigen::Index>& diagonal_offset;
  SpMat A;  //!< L^T L + the constraint weights: this solver's own
  Eigen::SimplicialLDLT<SpMat> ldlt;
  bool ldlt_analysed = false;
  std::unique_ptr<Eigen::CholmodSupernodalLLT<SpMat>> cholmod;
  bool cholmod_analysed = false;
  std::unique_ptr<Deflation> deflation;  //!< built at the first solve that needs it
  LaplacianSolveReport report;

  Impl(std::shared_ptr<const LaplacianStructure> structure, const LaplacianOptions& opts)
      : st(std::move(structure)),
        n(st->n),
        options(opts),
        sym(st->sym),
        component(st->component),
        component_count(st->component_count),
        L(st->L),
        Lt(st->Lt),
        LtL(st->LtL),
        diagonal_offset(st->diagonal_offset) {
    auto require = [](bool ok, const char* what, double value) {
      if (!ok) throw InvalidInput(std::string("LaplacianSolver: ") + what + ", got " + std::to_string(value));
    };
    const LaplacianOptions& o = options;
    require(std::isfinite(o.constraint_weight) && o.constraint_weight > 0, "constraint_weight must be finite and > 0",
            o.constraint_weight);
    require(std::isfinite(o.cg_tolerance_mm) && o.cg_tolerance_mm > 0, "cg_tolerance_mm must be finite and > 0",
            o.cg_tolerance_mm);
    require(o.cg_max_iterations >= 0, "cg_max_iterations must be >= 0", o.cg_max_iterations);
    require(o.cg_deflation_hops >= 0, "cg_deflation_hops must be >= 0", o.cg_deflation_hops);
    require(o.method == LaplacianMethod::direct_ldlt || o.method == LaplacianMethod::direct_cholmod ||
                o.method == LaplacianMethod::cg_warm,
            "unknown method", static_cast<int>(o.method));
    A = LtL;
    if (o.method == LaplacianMethod::direct_cholmod) {
      cholmod = std::make_unique<Eigen::CholmodSupernodalLLT<SpMat>>();
      cholmod->cholmod().print = 1;  // errors only: failures are reported as SolverError
    }
    if (o.factorisation == Factorisation::analyse_once) {  // cg_warm analyses at its first direct solve, if any
      if (o.method == LaplacianMethod::direct_ldlt) analyse(ldlt, ldlt_analysed, "LDLT");
      if (o.method == LaplacianMethod::direct_cholmod) analyse(*cholmod, cholmod_analysed, "CHOLMOD");
    }
  }

  template <class Solver>
  void analyse(Solver& solver, bool& analysed, const char* name) {
    solver.analyzePattern(A);
    if (solver.info() != Eigen::Success)
      throw SolverError(std::string("LaplacianSolver: ") + name + " symbolic analysis failed for " + std::to_string(n) +
                        " vertices");
    analysed = true;
  }

  //! Factorises A (numerically only, after the one symbolic analysis, unless compute_each_solve) and solves A X = B.
  template <class Solver>
  Eigen::MatrixX3d solve_direct(Solver& solver, bool& analysed, const char* name, const Eigen::MatrixX3d& B,
                                const std::string& counts) {
    const std::string where = std::string("LaplacianSolver::solve: ") + name;
    if (options.factorisation == Factorisation::compute_each_solve) {
      solver.compute(A);
    } else {
      if (!analysed) analyse(solver, analysed, name);
      solver.factorize(A);
    }
    if (solver.info() != Eigen::Success)  // CHOLMOD: not positive definite
      throw SolverError(where + " factorisation failed (" + counts + ")");
    if constexpr (requires { solver.vectorD(); }) {
      // With every component constrained A is symmetric positive definite: a non-positive pivot means breakdown.
      const double d_min = solver.vectorD().minCoeff();
      if (!(d_min > 0)) throw SolverError(where + " non-positive pivot " + std::to_string(d_min) + " (" + counts + ")");
    }
    Eigen::MatrixX3d X = solver.solve(B);
    if (solver.info() != Eigen::Success) throw SolverError(where + " back-substitution failed (" + counts + ")");
    if (!X.allFinite()) throw SolverError("LaplacianSolver::solve: non-finite solution (" + counts + ")");
    return X;
  }

  //! Deflated CG when some vertex lies cg_deflation_hops or more hops from every constraint, plain otherwise.
  Deflation* deflation_for(const Eigen::VectorXd& weight) {
    const int hops = options.cg_deflation_hops;
    if (hops > 0 && max_hops_to_constraint(sym, weight, hops) < hops) return nullptr;
    if (!deflation) deflation = std::make_unique<Deflation>(sym, L);
    return deflation->prepare(A, weight) ? deflation.get() : nullptr;
  }
};

LaplacianSolver::LaplacianSolver(const std::vector<std::array<std::int32_t, 4>>& neighbours,
                                 const LaplacianOptions& options)
    : impl_(std::make_unique<Impl>(laplacian_structure(neighbours), options)) {}
LaplacianSolver::LaplacianSolver(const std::vector<std::vector<std::int32_t>>& neighbours,
                                 const LaplacianOptions& options)
    : impl_(std::make_unique<Impl>(std::make_shared<const LaplacianStructure>(neighbours), options)) {}
LaplacianSolver::LaplacianSolver(std::shared_ptr<const LaplacianStructure> structure, const LaplacianOptions& options)
    : impl_(structure ? std::make_unique<Impl>(std::move(structure), options)
                      : throw InvalidInput("LaplacianSolver: no structure")) {}
LaplacianSolver::~LaplacianSolver() = default;
LaplacianSolver::LaplacianSolver(LaplacianSolver&&) noexcept = default;
LaplacianSolver& LaplacianSolver::operator=(LaplacianSolver&&) noexcept = default;

int LaplacianSolver::vertex_count() const { return impl_->n; }

const LaplacianSolveReport& LaplacianSolver::last_report() const { return impl_->report; }

std::vector<Vec3> LaplacianSolver::solve(const std::vector<Vec3>& delta, const std::vector<Constraint>& constraints,
                                         const std::vector<Vec3>* initial_guess) {
  Impl& s = *impl_;
  const std::string counts = std::to_string(s.n) + " vertices, " + std::to_string(constraints.size()) + " constraints";
  if (static_cast<int>(delta.size()) != s.n)
    throw InvalidInput("LaplacianSolver::solve: " + std::to_string(delta.size()) + " Laplacian coordinates for " +
                       std::to_string(s.n) + " vertices");
  for (int i = 0; i < s.n; ++i)
    if (!all_finite(delta[i]))
      throw InvalidInput("LaplacianSolver::solve: delta of vertex " + std::to_string(i) + " is not finite");
  if (initial_guess) {
    if (static_cast<int>(initial_guess->size()) != s.n)
      throw InvalidInput("LaplacianSolver::solve: initial guess of " + std::to_string(initial_guess->size()) +
                         " positions for " + std::to_string(s.n) + " vertices");
    for (int i = 0; i < s.n; ++i)
      if (!all_finite((*initial_guess)[i]))
        throw InvalidInput("LaplacianSolver::solve: initial guess of vertex " + std::to_string(i) + " is not finite");
  }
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
  Eigen::VectorXd weight = Eigen::VectorXd::Zero(s.n);  // w^2 times the number of constraints on each vertex
  for (const Constraint& c : constraints) {
    s.A.valuePtr()[s.diagonal_offset[c.vertex]] += w2;
    weight[c.vertex] += w2;
    for (int k = 0; k < 3; ++k) B(c.vertex, k) += w2 * c.target_lps_mm[k];
  }

  LaplacianSolveReport report;
  std::vector<Vec3> out(s.n);
  if (s.options.method == LaplacianMethod::cg_warm && initial_guess) {
    report.method = LaplacianMethod::cg_warm;
    report.warm_started = true;
    Block X(s.n, 3);
    for (int i = 0; i < s.n; ++i) X.row(i) << (*initial_guess)[i][0], (*initial_guess)[i][1], (*initial_guess)[i][2];
    Deflation* deflation = s.deflation_for(weight);
    report.deflated = deflation != nullptr;
    const NormalOperator op{s.L, s.Lt, weight, {}};
    const CgResult cg = conjugate_gradients(op, s.A.diagonal(), Block(B), X, deflation, s.options.cg_tolerance_mm,
                                            s.options.cg_max_iterations);
    report.cg_iterations = cg.iterations;
    report.cg_error_estimate_mm = cg.estimate_mm;
    if (cg.converged) {
      for (int i = 0; i < s.n; ++i) out[i] = {X(i, 0), X(i, 1), X(i, 2)};
      s.report = report;
      return out;
    }
    report.fell_back = true;
  }
  report.method = s.options.method == LaplacianMethod::direct_cholmod ? LaplacianMethod::direct_cholmod
                                                                      : LaplacianMethod::direct_ldlt;
  const Eigen::MatrixX3d X = report.method == LaplacianMethod::direct_cholmod
                                 ? s.solve_direct(*s.cholmod, s.cholmod_analysed, "CHOLMOD", B, counts)
                                 : s.solve_direct(s.ldlt, s.ldlt_analysed, "LDLT", B, counts);
  for (int i = 0; i < s.n; ++i) out[i] = {X(i, 0), X(i, 1), X(i, 2)};
  s.report = report;
  return out;
}

}  // namespace psm
