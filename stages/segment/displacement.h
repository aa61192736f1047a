#pragma once
// Displacement averaging and flip handling of one deformable quad-sphere (METHOD.md §3 steps 2-3). A MeshState holds
// the current positions v_i, the optional targets v'_i and a label per vertex. Invariant (checked on entry, violations
// throw psm::InvalidInput): Free, Flipping and Static vertices have a target; Solitary and MeshIntersecting have none.
// Every function is a pure function of its inputs (Jacobi style: reads the input state only), so results do not
// depend on vertex order or on threads.
#include <cstdint>
#include <optional>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/params.h"
#include "stages/segment/quad_sphere.h"

namespace psm {

enum class VertexLabel : std::uint8_t {
  Free,              //!< has a target from the correspondence search or the averaging
  Solitary,          //!< no target: follows its Laplacian coordinate
  Flipping,          //!< a flipping vertex kept as the constraint at the centre of its contour runs (has a target)
  MeshIntersecting,  //!< failed the self-intersection test: no target, its Laplacian coordinate is set to zero
  Static             //!< frozen by the inter-mesh test: target = restored position, never changes here
};

//! Per-vertex state of one mesh, all #V, LPS millimetres.
struct MeshState {
  std::vector<Vec3> positions;               //!< v_i
  std::vector<std::optional<Vec3>> targets;  //!< v'_i, empty when the vertex has no target
  std::vector<VertexLabel> labels;
};

//! A state whose labels follow the targets: Free where a target is set, Solitary where not (step 1's output).
//! \throw psm::InvalidInput when the sizes differ.
MeshState make_mesh_state(std::vector<Vec3> positions, std::vector<std::optional<Vec3>> targets);

//! Checks sizes (against `sphere` too), finiteness and the label/target invariant. \throw psm::InvalidInput.
void validate_mesh_state(const QuadSphere& sphere, const MeshState& state, const char* caller);

//! Eq. 3.1, one Jacobi sweep. With d_j = v'_j - v_j and N the number of neighbours j that have a target and are not
//! Static, every non-Static vertex i gets
//!   with a target:     v'_i <- v_i + (d_i + sum_j d_j) / (N + 1)        (N = 0 leaves v'_i unchanged)
//!   without a target:  v'_i <- v_i + (sum_j d_j) / N  if N >= 1, else it stays without a target.
//! The second line is the psmesh reading of "averaging gives former solitary vertices a target": the solitary vertex's
//! own (unknown) displacement is left out of the mean rather than counted as zero, which would halve a lone
//! neighbour's displacement. Non-Static vertices are relabelled Free (target) or Solitary (none); MeshIntersecting
//! and Flipping inputs are treated by whether they have a target. Static vertices neither contribute nor change.
MeshState average_displacements(const QuadSphere& sphere, const MeshState& state);

struct FlipOptions {
  //! tau of eq. 3.2: an edge whose direction cosine between before (v_i - v_j) and after (v'_i - v'_j) is <= tau
  //! flips. Dimensionless, in [-1, 1); thesis 0.4 (about 66 degrees of rotation).
  double tau = 0.4;

  std::vector<Param> params() {
    return {real("tau", tau, -1.0, 0.999999, "", "eq. 3.2: edge direction cosine at or below this flips")};
  }
};

//! Eq. 3.2 for one pair: dot((v_i - v_j)/|v_i - v_j|, (t_i - t_j)/|t_i - t_j|) <= tau. A zero-length (or non-finite)
//! edge before or after has no direction and counts as flipping.
bool is_flipping_pair(const Vec3& v_i, const Vec3& v_j, const Vec3& t_i, const Vec3& t_j, double tau);

//! Eq. 3.2 over all mesh edges whose two ends have targets (#V flags, 1 = flipping). Edges with one Static end are
//! tested, but only the non-Static end is flagged: a static vertex is a fixed constraint and never flips.
//! \throw psm::InvalidInput on a bad state or tau outside [-1, 1).
std::vector<std::uint8_t> detect_flips(const QuadSphere& sphere, const MeshState& state, const FlipOptions& options);

//! The 1-D run rule on one closed contour: `flipping` holds one flag per ring position, cyclic. Each maximal run of
//! consecutive flipping positions bounded by non-flipping ones (runs may wrap past the end) keeps only its centre:
//! the position (L - 1) / 2 (integer division) steps after the run's first position in ring order, i.e. the middle
//! one for odd L and the earlier of the two middle ones for even L. A ring that is flipping everywhere has no bound
//! and keeps nothing. Returns #positions flags, 1 = kept centre.
std::vector<std::uint8_t> ring_run_centres(const std::vector<std::uint8_t>& flipping);

struct FlipRunResult {
  MeshState state;                    //!< dropped vertices Solitary without target, kept ones labelled Flipping
  std::vector<std::int32_t> kept;     //!< flipping vertices kept as constraints, ascending
  std::vector<std::int32_t> dropped;  //!< flipping vertices that lost their target, ascending
};

//! Contour run handling (§3 step 3) for per-vertex `flipping` flags (#V, as from detect_flips). ring_run_centres runs
//! on each of the 3 * side rings; a vertex lies on two rings and stays a constraint only if it is a kept centre on
//! both (dropping wins). Flags are per vertex, so a vertex flipping only through its edges along one ring still
//! forms a run on the other (often of length 1, which keeps it, so the first ring decides); a k x k flipping patch
//! keeps just its centre vertex (k odd). Two swapped neighbours on ring r keep the earlier one in ring r's order.
//! Flags on vertices without a target or on Static ones are ignored (treated as not flipping).
//! \throw psm::InvalidInput on a bad state or flag count.
FlipRunResult resolve_flip_runs(const QuadSphere& sphere, const MeshState& state,
                                const std::vector<std::uint8_t>& flipping);

}  // namespace psm
