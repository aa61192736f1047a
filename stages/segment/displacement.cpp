// Displacement averaging (eq. 3.1), flip detection (eq. 3.2) and contour run handling; see displacement.h.
#include "stages/segment/displacement.h"

#include <cmath>
#include <string>

#include "pipeline/errors.h"

namespace psm {
namespace {

bool label_has_target(VertexLabel l) {
  return l == VertexLabel::Free || l == VertexLabel::Flipping || l == VertexLabel::Static;
}

}  // namespace

MeshState make_mesh_state(std::vector<Vec3> positions, std::vector<std::optional<Vec3>> targets) {
  if (positions.size() != targets.size())
    throw InvalidInput("make_mesh_state: " + std::to_string(positions.size()) + " positions but " +
                       std::to_string(targets.size()) + " targets");
  MeshState s;
  s.labels.resize(positions.size());
  for (std::size_t i = 0; i < targets.size(); ++i) s.labels[i] = targets[i] ? VertexLabel::Free : VertexLabel::Solitary;
  s.positions = std::move(positions);
  s.targets = std::move(targets);
  return s;
}

void validate_mesh_state(const QuadSphere& sphere, const MeshState& state, const char* caller) {
  const std::size_t n = sphere.unit_positions.size();
  if (state.positions.size() != n || state.targets.size() != n || state.labels.size() != n)
    throw InvalidInput(std::string(caller) + ": state has " + std::to_string(state.positions.size()) + " positions, " +
                       std::to_string(state.targets.size()) + " targets, " + std::to_string(state.labels.size()) +
                       " labels for a sphere of " + std::to_string(n) + " vertices");
  for (std::size_t i = 0; i < n; ++i) {
    if (!all_finite(state.positions[i]) || (state.targets[i] && !all_finite(*state.targets[i])))
      throw InvalidInput(std::string(caller) + ": vertex " + std::to_string(i) + " has a non-finite position/target");
    if (label_has_target(state.labels[i]) != state.targets[i].has_value())
      throw InvalidInput(std::string(caller) + ": vertex " + std::to_string(i) + " has label " +
                         std::to_string(static_cast<int>(state.labels[i])) +
                         (state.targets[i] ? " but a target" : " but no target"));
  }
}

MeshState average_displacements(const QuadSphere& sphere, const MeshState& state) {
  validate_mesh_state(sphere, state, "average_displacements");
  MeshState out = state;
  const std::size_t n = state.positions.size();
  for (std::size_t i = 0; i < n; ++i) {
    if (state.labels[i] == VertexLabel::Static) continue;
    Vec3 sum{0, 0, 0};
    int count = 0;
    for (std::int32_t j : sphere.neighbours[i]) {
      if (!state.targets[j] || state.labels[j] == VertexLabel::Static) continue;
      sum = sum + (*state.targets[j] - state.positions[j]);
      ++count;
    }
    const Vec3& v = state.positions[i];
    if (state.targets[i]) {
      sum = sum + (*state.targets[i] - v);
      out.targets[i] = v + (1.0 / (count + 1)) * sum;
    } else if (count > 0) {
      out.targets[i] = v + (1.0 / count) * sum;
    }
    out.labels[i] = out.targets[i] ? VertexLabel::Free : VertexLabel::Solitary;
  }
  return out;
}

bool is_flipping_pair(const Vec3& v_i, const Vec3& v_j, const Vec3& t_i, const Vec3& t_j, double tau) {
  const Vec3 a = v_i - v_j;
  const Vec3 b = t_i - t_j;
  const double la = norm(a), lb = norm(b);
  if (!(la > 0) || !(lb > 0) || !std::isfinite(la) || !std::isfinite(lb)) return true;
  const double c = dot(a, b) / (la * lb);
  return !(c > tau);  // NaN counts as flipping
}

std::vector<std::uint8_t> detect_flips(const QuadSphere& sphere, const MeshState& state, const FlipOptions& options) {
  validate_mesh_state(sphere, state, "detect_flips");
  if (!(options.tau >= -1.0 && options.tau < 1.0))
    throw InvalidInput("detect_flips: tau must be in [-1, 1), got " + std::to_string(options.tau));
  const std::size_t n = state.positions.size();
  std::vector<std::uint8_t> flipping(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    if (!state.targets[i]) continue;
    for (std::int32_t j : sphere.neighbours[i]) {
      if (static_cast<std::size_t>(j) <= i || !state.targets[j]) continue;  // each edge once
      if (!is_flipping_pair(state.positions[i], state.positions[j], *state.targets[i], *state.targets[j], options.tau))
        continue;
      if (state.labels[i] != VertexLabel::Static) flipping[i] = 1;
      if (state.labels[j] != VertexLabel::Static) flipping[j] = 1;
    }
  }
  return flipping;
}

std::vector<std::uint8_t> ring_run_centres(const std::vector<std::uint8_t>& flipping) {
  const std::size_t n = flipping.size();
  std::vector<std::uint8_t> kept(n, 0);
  std::size_t start = n;  // a non-flipping position: runs are walked from just after it
  for (std::size_t p = 0; p < n; ++p)
    if (!flipping[p]) {
      start = p;
      break;
    }
  if (start == n) return kept;  // empty ring, or flipping everywhere: no bounded run
  for (std::size_t step = 1; step <= n; ++step) {
    const std::size_t p = (start + step) % n;
    if (!flipping[p]) continue;
    if (flipping[(p + n - 1) % n]) continue;  // not the first position of its run
    std::size_t len = 0;
    while (flipping[(p + len) % n]) ++len;  // terminates: flipping[start] == 0
    kept[(p + (len - 1) / 2) % n] = 1;
  }
  return kept;
}

FlipRunResult resolve_flip_runs(const QuadSphere& sphere, const MeshState& state,
                                const std::vector<std::uint8_t>& flipping) {
  validate_mesh_state(sphere, state, "resolve_flip_runs");
  const std::size_t n = state.positions.size();
  if (flipping.size() != n)
    throw InvalidInput("resolve_flip_runs: " + std::to_string(flipping.size()) + " flags for " + std::to_string(n) +
                       " vertices");
  auto active = [&](std::int32_t v) {
    return flipping[v] && state.targets[v] && state.labels[v] != VertexLabel::Static;
  };
  std::vector<std::uint8_t> centre_on(n, 0);  // number of rings on which the vertex is a kept centre
  std::vector<std::uint8_t> ring_flags;
  for (const auto& ring : sphere.rings) {
    ring_flags.assign(ring.size(), 0);
    for (std::size_t p = 0; p < ring.size(); ++p) ring_flags[p] = active(ring[p]) ? 1 : 0;
    const std::vector<std::uint8_t> kept = ring_run_centres(ring_flags);
    for (std::size_t p = 0; p < ring.size(); ++p) centre_on[ring[p]] += kept[p];
  }
  FlipRunResult result{state, {}, {}};
  for (std::size_t v = 0; v < n; ++v) {
    if (!active(static_cast<std::int32_t>(v))) continue;
    if (centre_on[v] == 2) {
      result.state.labels[v] = VertexLabel::Flipping;
      result.kept.push_back(static_cast<std::int32_t>(v));
    } else {
      result.state.labels[v] = VertexLabel::Solitary;
      result.state.targets[v].reset();
      result.dropped.push_back(static_cast<std::int32_t>(v));
    }
  }
  return result;
}

}  // namespace psm
