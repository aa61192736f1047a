#pragma once
// The deformation loop of the segment stage (METHOD.md §3): one quad-sphere per seed inflates toward its organ's
// boundary. Every iteration, for each mesh (in parallel over meshes):
//   1. normals and correspondence search along them (search_all), up to the scheduled search length;
//   2. eq. 3.1 averaging (average_displacements);
//   3. eq. 3.2 flips and contour runs (detect_flips, resolve_flip_runs);
//   4. global self-intersection avoidance (find_self_intersections, mark_mesh_intersecting);
//   5. Laplacian least squares with the targets and static vertices as constraints (LaplacianSolver);
//   6. time step v <- (1 - alpha) v + alpha v'.
// then across meshes:
//   7. inter-mesh crossings (detect_intermesh_crossings): both vertices become static, restored, constrained for good;
//   8. psmesh addition: the intersection guard (revert_until_clean) reverts vertices of any triangle pair that still
//      intersects (inside a mesh or between meshes) to their previous positions, so the configuration after every
//      iteration is intersection-free by exact predicates whenever the initial one is.
// Converged when the convergence measure (IterationOptions::convergence: by default the largest relative change of
// an organ's enclosed volume in the iteration; or the mean or 99th-percentile vertex displacement) stays below its
// threshold for convergence_window iterations in a row. All results are bit-identical for any thread count.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "pipeline/progress.h"
#include "pipeline/volume.h"
#include "stages/segment/deform_options.h"
#include "stages/segment/displacement.h"
#include "stages/segment/features.h"
#include "stages/segment/intermesh.h"
#include "stages/segment/quad_sphere.h"

namespace psm {

//! One seed: the centre of one sphere, and the organ it belongs to (index into the organ list).
struct SphereSeed {
  std::int32_t organ = 0;
  Vec3 centre_lps_mm{0, 0, 0};
};

//! Per-label vertex counts.
struct LabelCounts {
  std::int64_t free = 0, solitary = 0, flipping = 0, mesh_intersecting = 0, fixed = 0;  // fixed = static
  void add(VertexLabel label);
};

//! One iteration, summed over meshes. Times are wall seconds of the parallel sections.
struct IterationRecord {
  int iteration = 0;
  double search_length_mm = 0.0;
  double mean_displacement_mm = 0.0;  //!< over all vertices of all meshes, after the guard
  double max_displacement_mm = 0.0;
  double p99_displacement_mm = 0.0;   //!< 99th percentile
  double volume_ml = 0.0;             //!< enclosed volume of all meshes after the iteration
  double volume_change_rel = 0.0;     //!< largest |dV| / V of an organ in the iteration (V after it)
  LabelCounts labels;
  std::int64_t border_hits = 0;     //!< rays that stopped at the volume border
  std::int64_t newly_static = 0;    //!< vertices made static by the inter-mesh test in this iteration
  std::int64_t guard_reverted = 0;  //!< vertices reverted by the intersection guard
  std::int64_t guard_static = 0;    //!< of those, vertices made static (IterationOptions::guard_static_after)
  std::int64_t guard_frozen = 0;    //!< of those, vertices frozen for a pair in their own mesh (guard_freeze_after)
  std::int64_t contact_moved = 0;   //!< static vertices moved by contact closing (IterationOptions::contact_closing)
  double contact_gap_mm = 0.0;      //!< mean distance of static vertices to the other meshes of their organ, before
  int guard_rounds = 0;
  double wall_s = 0.0, mesh_steps_s = 0.0, intermesh_s = 0.0, guard_s = 0.0;
  // Per-step CPU time summed over meshes (the mesh steps run in parallel, so these add up to more than mesh_steps_s).
  double search_cpu_s = 0.0, checks_cpu_s = 0.0, solve_cpu_s = 0.0;
};

//! One deformed mesh. Connectivity: DeformResult::sphere (triangles, neighbours).
struct DeformedMesh {
  std::int32_t organ = 0;
  std::int32_t seed_index = 0;  //!< index into the seeds given to deform()
  double initial_radius_mm = 0.0;
  std::vector<Vec3> positions_lps_mm;
  std::vector<VertexLabel> labels;  //!< of the last iteration (Static for static vertices)
};

struct DeformResult {
  QuadSphere sphere;
  std::vector<DeformedMesh> meshes;           //!< one per seed, in seed order
  std::vector<FeatureModel> feature_models;   //!< one per organ
  std::vector<IterationRecord> history;
  std::vector<ContactPair> organ_contacts;    //!< static pairs between meshes of different organs (all iterations)
  bool converged = false;
  int iterations = 0;
  ConvergenceMeasure convergence_measure = ConvergenceMeasure::Volume;
  double convergence_threshold = 0.0;  //!< the threshold used: relative (Volume) or mm (Mean, P99)
  double wall_s = 0.0;
};

//! Called after every iteration with the record and the meshes' current positions (e.g. --dump-iterations).
using IterationObserver = std::function<void(const IterationRecord&, const std::vector<DeformedMesh>&)>;

//! Automatic initial radius for a seed (see SphereOptions), mm. \throw psm::InvalidSeeds when the seed is outside
//! the volume.
double initial_radius_mm(const Volume& volume, const Vec3& seed_lps_mm, const SphereOptions& options);

//! Area-weighted vertex normals (unit length; a vertex whose triangles cancel gets the normal of its largest one).
std::vector<Vec3> vertex_normals(const QuadSphere& sphere, const std::vector<Vec3>& positions);

//! The value `measure` takes on `record`.
double convergence_value(const IterationRecord& record, ConvergenceMeasure measure);
const char* convergence_measure_name(ConvergenceMeasure measure);

//! Runs the deformation. organ_count = number of organs; every seed's organ must be in [0, organ_count).
//! \throw psm::InvalidSeeds (seed outside the volume, two seeds too close to place spheres), psm::InvalidInput,
//! psm::ConfigError (bad options), psm::SolverError, psm::Cancelled.
DeformResult deform(const Volume& volume, const std::vector<SphereSeed>& seeds, int organ_count,
                    const DeformOptions& options, const Progress& progress = {},
                    const IterationObserver& observer = {});

}  // namespace psm
