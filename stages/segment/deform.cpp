// The deformation loop; see deform.h for the steps. Per-mesh work runs in parallel over meshes (each mesh's data is
// touched by one worker only), the cross-mesh steps run after all meshes moved; nothing depends on the thread count.
#include "stages/segment/deform.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <iterator>
#include <optional>
#include <sstream>

#include "pipeline/errors.h"
#include "pipeline/parallel.h"
#include "stages/segment/contact_closing.h"
#include "stages/segment/correspondence.h"
#include "stages/segment/intersection_guard.h"
#include "stages/segment/rasterize.h"

namespace psm {
namespace {

using Clock = std::chrono::steady_clock;
double seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

std::string format_lps(const Vec3& p) {
  std::ostringstream s;
  s << "(" << p[0] << ", " << p[1] << ", " << p[2] << ") mm LPS";
  return s.str();
}

//! Median of `v` (modified: partially sorted).
double median_of(std::vector<double>& v) {
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

//! Distance from an LPS point to the boundary of the hull of voxel centres (<= 0 outside).
double distance_to_hull_mm(const Grid& g, const Vec3& lps) {
  const Vec3 ijk = g.lps_to_index(lps);
  double d = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    const double hi = static_cast<double>(g.size[a] - 1);
    d = std::min({d, ijk[a] * g.spacing_mm[a], (hi - ijk[a]) * g.spacing_mm[a]});
  }
  return d;
}

//! A vertex inside a feature (overshoot) marches back along -normal for the last non-feature point.
std::optional<Vec3> retreat_target(const FeatureModel& model, const Volume& volume, const Vec3& origin,
                                   const Vec3& normal, double max_mm, double step_mm, int bisections) {
  const Grid& g = volume.grid;
  const Vec3 o = g.lps_to_index(origin);
  const Vec3 d = g.lps_to_index(origin - normal) - o;  // index-space direction of -normal per mm
  double t_prev = 0.0;
  const auto n_steps = static_cast<long>(std::ceil(max_mm / step_mm - 1e-9));
  for (long s = 1; s <= n_steps; ++s) {
    const double t = std::min(max_mm, static_cast<double>(s) * step_mm);
    if (is_feature_index(model, volume, o + t * d)) {
      t_prev = t;
      continue;
    }
    double lo = t_prev, hi = t;  // lo: feature, hi: not a feature
    for (int b = 0; b < bisections; ++b) {
      const double mid = 0.5 * (lo + hi);
      (is_feature_index(model, volume, o + mid * d) ? lo : hi) = mid;
    }
    return origin - (0.5 * (lo + hi)) * normal;
  }
  return std::nullopt;
}

//! Mean distance of the vertices from their centroid.
double mean_radius_mm(const std::vector<Vec3>& positions) {
  Vec3 c{0, 0, 0};
  for (const Vec3& p : positions) c = c + p;
  c = (1.0 / static_cast<double>(positions.size())) * c;
  double radius = 0.0;
  for (const Vec3& p : positions) radius += norm(p - c);
  return radius / static_cast<double>(positions.size());
}

//! Mutable per-mesh state across iterations.
struct MeshRun {
  std::int32_t organ = 0;
  double radius_mm = 0.0;
  std::vector<Vec3> positions;
  std::vector<std::uint8_t> is_static;  //!< pinned at static_position: a static contact vertex, or frozen
  std::vector<std::uint8_t> frozen;     //!< of those, frozen for a pair within the mesh (reported mesh-intersecting)
  std::vector<Vec3> static_position;
  std::vector<VertexLabel> labels;
  std::vector<std::int32_t> guard_strikes;  //!< consecutive iterations the between-mesh guard set the vertex back
  std::vector<std::int32_t> self_strikes;   //!< consecutive iterations the guard set it back for a pair in the mesh
  std::optional<LaplacianSolver> solver;
  // outputs of the current iteration
  std::vector<Vec3> next;
  std::int64_t border_hits = 0;
  double search_s = 0.0, checks_s = 0.0, solve_s = 0.0;
};

//! Counts set-backs in a row: strikes[i] = its previous value + 1 for the vertices in `set_back`, 0 for all others.
//! Every vertex not yet pinned whose strikes reach `after` is pinned at its position before the iteration: as a
//! static contact vertex, or (frozen) as a mesh-intersecting one. Returns how many were pinned.
std::int64_t pin_repeated(MeshRun& run, std::vector<std::int32_t>& strikes, const std::vector<std::int32_t>& set_back,
                          int after, bool frozen) {
  std::vector<std::int32_t> previous(strikes.size(), 0);
  previous.swap(strikes);
  std::int64_t pinned = 0;
  for (const std::int32_t v : set_back) {
    const auto i = static_cast<std::size_t>(v);
    strikes[i] = previous[i] + 1;
    if (run.is_static[i] || strikes[i] < after) continue;
    run.is_static[i] = 1;
    run.frozen[i] = frozen ? 1 : 0;
    run.static_position[i] = run.positions[i];
    run.labels[i] = frozen ? VertexLabel::MeshIntersecting : VertexLabel::Static;
    ++pinned;
  }
  return pinned;
}

void validate_options(const DeformOptions& o) {
  const auto& it = o.iteration;
  if (!(it.alpha > 0.0 && it.alpha <= 1.0)) throw ConfigError("deform: alpha must be in (0, 1], got " +
                                                              std::to_string(it.alpha));
  if (it.max_iterations < 1) throw ConfigError("deform: max_iterations must be >= 1");
  if (it.convergence_window < 1) throw ConfigError("deform: convergence_window must be >= 1");
  if (!(it.convergence_volume_rel >= 0.0))
    throw ConfigError("deform: convergence_volume_rel must be >= 0, got " + std::to_string(it.convergence_volume_rel));
  if (it.guard_freeze_after < 0)
    throw ConfigError("deform: guard_freeze_after must be >= 0, got " + std::to_string(it.guard_freeze_after));
  if (!(it.laplacian_damping >= 0.0 && it.laplacian_damping <= 1.0))
    throw ConfigError("deform: laplacian_damping must be in [0, 1], got " + std::to_string(it.laplacian_damping));
  if (!(it.tangential_relaxation >= 0.0 && it.tangential_relaxation <= 1.0))
    throw ConfigError("deform: tangential_relaxation must be in [0, 1], got " +
                      std::to_string(it.tangential_relaxation));
  if (it.guard_static_after < 0)
    throw ConfigError("deform: guard_static_after must be >= 0, got " + std::to_string(it.guard_static_after));
  if (!(it.intermesh_tau >= -1.0 && it.intermesh_tau <= 0.0))
    throw ConfigError("deform: intermesh_tau must be in [-1, 0], got " + std::to_string(it.intermesh_tau));
  if (!(o.sphere.radius_min_mm > 0.0 && o.sphere.radius_min_mm <= o.sphere.radius_max_mm))
    throw ConfigError("deform: need 0 < radius_min_mm <= radius_max_mm, got " + std::to_string(o.sphere.radius_min_mm) +
                      " and " + std::to_string(o.sphere.radius_max_mm));
  if (o.sphere.radius_mm < 0.0) throw ConfigError("deform: radius_mm must be >= 0");
}

//! Radii: automatic or fixed, then shrunk so spheres do not overlap and stay inside the volume.
std::vector<double> initial_radii(const Volume& volume, const std::vector<SphereSeed>& seeds, const SphereOptions& o) {
  const Grid& g = volume.grid;
  const double h = g.min_spacing_mm();
  std::vector<double> r(seeds.size());
  for (std::size_t i = 0; i < seeds.size(); ++i) {
    r[i] = o.radius_mm > 0.0 ? o.radius_mm : initial_radius_mm(volume, seeds[i].centre_lps_mm, o);
    r[i] = std::min(r[i], distance_to_hull_mm(g, seeds[i].centre_lps_mm) - 0.5 * h);
  }
  for (std::size_t i = 0; i < seeds.size(); ++i)
    for (std::size_t j = i + 1; j < seeds.size(); ++j) {
      const double d = norm(seeds[i].centre_lps_mm - seeds[j].centre_lps_mm);
      if (d < 2.0 * h)
        throw InvalidSeeds("deform: seeds " + std::to_string(i) + " at " + format_lps(seeds[i].centre_lps_mm) +
                           " and " + std::to_string(j) + " at " + format_lps(seeds[j].centre_lps_mm) + " are " +
                           std::to_string(d) + " mm apart; spheres need at least 2 voxels (" +
                           std::to_string(2.0 * h) + " mm): drop one of them");
      // Overlapping initial spheres would intersect before the first iteration: keep a gap of 10 % of the distance.
      const double limit = 0.45 * d;
      r[i] = std::min(r[i], limit);
      r[j] = std::min(r[j], limit);
    }
  for (std::size_t i = 0; i < seeds.size(); ++i)
    if (!(r[i] >= 0.5 * h))
      throw InvalidSeeds("deform: seed " + std::to_string(i) + " at " + format_lps(seeds[i].centre_lps_mm) +
                         " is within half a voxel of the volume border; no sphere fits");
  return r;
}

struct MeshStepTimes {
  double search_s = 0, checks_s = 0, solve_s = 0;
};

//! Steps 1-6 for one mesh; writes run.next and run.labels.
void step_mesh(const QuadSphere& sphere, const Volume& volume, const FeatureModel& model, double search_mm,
               const DeformOptions& opt, int inner_threads, MeshRun& run) {
  const auto t0 = Clock::now();
  const std::size_t n = run.positions.size();
  const Grid& g = volume.grid;
  const std::vector<Vec3> normals = vertex_normals(sphere, run.positions);
  // Step limit max(max_step_voxels * h, max_step_rel * mean radius). A feature beyond it would be pulled in to it
  // anyway, and with inflate_solitary a ray without a feature aims at it too, so the rays stop there.
  const double limit = std::max(opt.iteration.max_step_voxels * g.min_spacing_mm(),
                                opt.iteration.max_step_rel * mean_radius_mm(run.positions));
  if (limit > 0.0 && opt.iteration.inflate_solitary) search_mm = std::min(search_mm, limit);

  // 1. correspondence search for the vertices that still search
  std::vector<Vec3> origins, dirs;
  std::vector<std::int32_t> ids;
  origins.reserve(n);
  dirs.reserve(n);
  ids.reserve(n);
  for (std::size_t i = 0; i < n; ++i)
    if (!run.is_static[i]) {
      origins.push_back(run.positions[i]);
      dirs.push_back(normals[i]);
      ids.push_back(static_cast<std::int32_t>(i));
    }
  CorrespondenceOptions search = opt.search;
  search.threads = inner_threads;
  const std::vector<RayHit> hits = search_all(model, volume, origins, dirs, search_mm, search);
  std::vector<std::optional<Vec3>> targets(n);
  const double step = search.step_mm > 0.0 ? search.step_mm : 0.5 * g.min_spacing_mm();
  const double retreat_mm = opt.iteration.retreat_voxels * g.min_spacing_mm();
  run.border_hits = 0;
  for (std::size_t k = 0; k < hits.size(); ++k) {
    const RayHit& hit = hits[k];
    if (!hit.has_target()) {
      if (opt.iteration.inflate_solitary) targets[static_cast<std::size_t>(ids[k])] = origins[k] + search_mm * dirs[k];
      continue;  // (the step limit below caps the distance)
    }
    if (hit.outcome == RayOutcome::Border) ++run.border_hits;
    Vec3 t = hit.target_lps;
    if (hit.origin_is_feature && retreat_mm > 0.0 && hit.outcome == RayOutcome::Feature)
      if (auto back = retreat_target(model, volume, origins[k], dirs[k], retreat_mm, step, search.bisection_steps))
        t = refine_edge(model, volume, *back, dirs[k], search);  // the same edge point as from inside
    targets[static_cast<std::size_t>(ids[k])] = t;
  }
  // Step limit: targets beyond the limit are pulled in to it.
  if (limit > 0.0)
    for (std::size_t i = 0; i < n; ++i)
      if (targets[i]) {
        const Vec3 d = *targets[i] - run.positions[i];
        const double l = norm(d);
        if (l > limit) targets[i] = run.positions[i] + (limit / l) * d;
      }
  MeshState state = make_mesh_state(run.positions, std::move(targets));
  for (std::size_t i = 0; i < n; ++i)
    if (run.is_static[i]) {
      state.labels[i] = VertexLabel::Static;
      state.targets[i] = run.static_position[i];
    }
  const auto t1 = Clock::now();

  // 2-4. averaging, flips along contours, global self-intersection avoidance
  state = average_displacements(sphere, state);
  state = resolve_flip_runs(sphere, state, detect_flips(sphere, state, opt.flip)).state;
  if (opt.self_intersection.enabled) {
    SelfIntersectionOptions si = opt.self_intersection;
    si.threads = inner_threads;
    state = mark_mesh_intersecting(state, find_self_intersections(sphere, state, si).vertices);
  }
  const auto t2 = Clock::now();

  // 5. Laplacian least squares; 6. time step
  std::vector<Vec3> delta = laplacian_coordinates(sphere.neighbours, run.positions);
  if (const double k = opt.iteration.laplacian_damping; k > 0.0)
    for (Vec3& d : delta) d = (1.0 - k) * d;
  zero_mesh_intersecting_deltas(state, delta);
  std::vector<Constraint> constraints;
  for (std::size_t i = 0; i < n; ++i)
    if (state.targets[i]) constraints.push_back({static_cast<std::int32_t>(i), *state.targets[i]});
  const double a = opt.iteration.alpha;
  run.next.resize(n);
  if (constraints.empty()) {
    run.next = run.positions;  // nothing pulls: every vertex solitary or intersecting; stay
  } else {
    const std::vector<Vec3> solved = run.solver->solve(delta, constraints, &run.positions);  // warm start
    for (std::size_t i = 0; i < n; ++i) run.next[i] = (1.0 - a) * run.positions[i] + a * solved[i];
  }
  // Tangential relaxation: spread the vertices evenly over the surface without moving it along its normals.
  if (const double lambda = opt.iteration.tangential_relaxation; lambda > 0.0)
    run.next = relax_tangentially(sphere.neighbours, run.next, vertex_normals(sphere, run.next), lambda);
  for (std::size_t i = 0; i < n; ++i)
    if (run.is_static[i]) run.next[i] = run.static_position[i];
  run.labels = state.labels;
  const auto t3 = Clock::now();
  run.search_s = seconds(t0, t1);
  run.checks_s = seconds(t1, t2);
  run.solve_s = seconds(t2, t3);
}

}  // namespace

void LabelCounts::add(VertexLabel label) {
  switch (label) {
    case VertexLabel::Free: ++free; break;
    case VertexLabel::Solitary: ++solitary; break;
    case VertexLabel::Flipping: ++flipping; break;
    case VertexLabel::MeshIntersecting: ++mesh_intersecting; break;
    case VertexLabel::Static: ++fixed; break;
  }
}

double initial_radius_mm(const Volume& volume, const Vec3& seed_lps_mm, const SphereOptions& o) {
  const Grid& g = volume.grid;
  if (!all_finite(seed_lps_mm) || !g.contains_index(g.lps_to_index(seed_lps_mm)))
    throw InvalidSeeds("initial_radius_mm: seed " + format_lps(seed_lps_mm) + " is outside the volume");
  const double h = g.min_spacing_mm();
  static const QuadSphere directions = make_quad_sphere(6);  // 216 directions
  auto shell = [&](double r) {
    std::vector<double> v;
    v.reserve(directions.unit_positions.size());
    for (const Vec3& u : directions.unit_positions) {
      const Vec3 ijk = g.lps_to_index(seed_lps_mm + r * u);
      if (!g.contains_index(ijk)) return std::vector<double>{};
      v.push_back(sample_trilinear(volume, ijk));
    }
    return v;
  };
  // Robust statistics of the seed's neighbourhood: a ball of radius_min_mm (at least 3 voxels, so that smoothed,
  // spatially correlated noise is sampled over more than one correlation length).
  std::vector<double> core;
  const double r0 = std::max(o.radius_min_mm, 3.0 * h);
  for (double r = 0.5 * h; r <= r0 + 1e-9; r += 0.5 * h) {
    auto s = shell(r);
    core.insert(core.end(), s.begin(), s.end());
  }
  core.push_back(sample_trilinear(volume, g.lps_to_index(seed_lps_mm)));
  const double med = median_of(core);
  std::vector<double> dev(core.size());
  for (std::size_t i = 0; i < core.size(); ++i) dev[i] = std::abs(core[i] - med);
  // A floor for (nearly) flat, noise-free neighbourhoods: 1e-3 of the core's intensity range, and a few float roundings
  // of its values. It scales and shifts with the intensities, so an exam stored as a * I + b gives the radii of I; a
  // floor of 1e-3 of |median| did not (MR03 stored as 1000 + 0.01 x I: every radius 14.5 mm instead of 3.25-5.75, Dice
  // 0.79 -> 0.24). The core only: a range over the outer shells would let bone or air 15 mm away outweigh the noise of
  // a smoothed CT.
  const auto [lo, hi] = std::minmax_element(core.begin(), core.end());
  const double noise_floor = std::max(
      1e-3 * (*hi - *lo), 8.0 * std::numeric_limits<float>::epsilon() * std::max(std::abs(*lo), std::abs(*hi)));
  const double sigma = std::max(1.4826 * median_of(dev), noise_floor);
  const double tol = o.homogeneity_sigmas * sigma;
  double best = o.radius_min_mm;
  for (double r = o.radius_min_mm; r <= o.radius_max_mm + 1e-9; r += h) {
    const auto s = shell(r);
    if (s.empty()) break;
    const auto near = std::count_if(s.begin(), s.end(), [&](double v) { return std::abs(v - med) <= tol; });
    if (static_cast<double>(near) < o.homogeneity_fraction * static_cast<double>(s.size())) break;
    best = r;
  }
  return best;
}

std::vector<Vec3> vertex_normals(const QuadSphere& sphere, const std::vector<Vec3>& positions) {
  const std::size_t n = positions.size();
  if (n != sphere.unit_positions.size())
    throw InvalidInput("vertex_normals: " + std::to_string(n) + " positions for a sphere of " +
                       std::to_string(sphere.unit_positions.size()) + " vertices");
  std::vector<Vec3> acc(n, Vec3{0, 0, 0}), largest(n, Vec3{0, 0, 0});
  std::vector<double> largest_area(n, 0.0);
  for (const auto& t : sphere.triangles) {
    const Vec3 c = cross(positions[t[1]] - positions[t[0]], positions[t[2]] - positions[t[0]]);
    const double area2 = norm(c);
    for (std::int32_t v : t) {
      acc[v] = acc[v] + c;
      if (area2 > largest_area[v]) {
        largest_area[v] = area2;
        largest[v] = c;
      }
    }
  }
  std::vector<Vec3> out(n);
  for (std::size_t i = 0; i < n; ++i) {
    double l = norm(acc[i]);
    if (l > 1e-12 * std::max(1.0, largest_area[i])) {
      out[i] = (1.0 / l) * acc[i];
    } else if (largest_area[i] > 0.0) {
      out[i] = (1.0 / largest_area[i]) * largest[i];
    } else {
      out[i] = sphere.unit_positions[i];  // fully degenerate neighbourhood: the template's direction
    }
  }
  return out;
}

double convergence_value(const IterationRecord& record, ConvergenceMeasure measure) {
  switch (measure) {
    case ConvergenceMeasure::Volume: return record.volume_change_rel;
    case ConvergenceMeasure::Mean: return record.mean_displacement_mm;
    case ConvergenceMeasure::P99: return record.p99_displacement_mm;
  }
  return record.volume_change_rel;
}

const char* convergence_measure_name(ConvergenceMeasure measure) {
  switch (measure) {
    case ConvergenceMeasure::Volume: return "volume";
    case ConvergenceMeasure::Mean: return "mean";
    case ConvergenceMeasure::P99: return "p99";
  }
  return "volume";
}

DeformResult deform(const Volume& volume, const std::vector<SphereSeed>& seeds, int organ_count,
                    const DeformOptions& options, const Progress& progress, const IterationObserver& observer) {
  const auto t_start = Clock::now();
  validate_options(options);
  if (volume.empty()) throw InvalidInput("deform: empty volume");
  if (seeds.empty()) throw InvalidSeeds("deform: no seeds");
  if (organ_count < 1) throw InvalidInput("deform: organ_count must be >= 1");
  const Grid& g = volume.grid;
  for (std::size_t i = 0; i < seeds.size(); ++i) {
    if (seeds[i].organ < 0 || seeds[i].organ >= organ_count)
      throw InvalidInput("deform: seed " + std::to_string(i) + " has organ " + std::to_string(seeds[i].organ) +
                         " outside [0, " + std::to_string(organ_count) + ")");
    if (!all_finite(seeds[i].centre_lps_mm) || !g.contains_index(g.lps_to_index(seeds[i].centre_lps_mm)))
      throw InvalidSeeds("deform: seed " + std::to_string(i) + " at " + format_lps(seeds[i].centre_lps_mm) +
                         " is outside the volume");
  }

  DeformResult result;
  result.sphere = make_quad_sphere(options.sphere.side);
  const QuadSphere& sphere = result.sphere;
  const std::vector<double> radii = initial_radii(volume, seeds, options.sphere);

  // Feature predicates, learnt per organ from its seed spheres.
  for (int o = 0; o < organ_count; ++o) {
    std::vector<Vec3> centres;
    double r = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < seeds.size(); ++i)
      if (seeds[i].organ == o) {
        centres.push_back(seeds[i].centre_lps_mm);
        r = std::min(r, radii[i]);
      }
    if (centres.empty()) throw InvalidSeeds("deform: organ " + std::to_string(o) + " has no seed");
    result.feature_models.push_back(fit_feature_model(volume, centres, r, options.features));
    if (options.search.step_edge_sigmas > 0.0)
      result.feature_models.back().step_noise = measure_step_noise(result.feature_models.back(), volume, options.search);
  }

  std::vector<MeshRun> runs(seeds.size());
  // One Laplacian structure (L, L^T L: the sphere's connectivity) shared by every mesh's solver.
  const std::shared_ptr<const LaplacianStructure> laplacian = laplacian_structure(sphere.neighbours);
  for (std::size_t m = 0; m < seeds.size(); ++m) {
    MeshRun& r = runs[m];
    r.organ = seeds[m].organ;
    r.radius_mm = radii[m];
    r.positions = place_sphere(sphere, seeds[m].centre_lps_mm, radii[m]);
    r.is_static.assign(r.positions.size(), 0);
    r.static_position.assign(r.positions.size(), Vec3{0, 0, 0});
    r.guard_strikes.assign(r.positions.size(), 0);
    r.frozen.assign(r.positions.size(), 0);
    r.self_strikes.assign(r.positions.size(), 0);
    r.labels.assign(r.positions.size(), VertexLabel::Free);
    r.solver.emplace(laplacian, options.laplacian);
  }

  const int threads = resolve_threads(options.iteration.threads, static_cast<std::int64_t>(runs.size()));
  const int all_threads = resolve_threads(options.iteration.threads, 1 << 30);
  const int inner_threads = std::max(1, all_threads / static_cast<int>(runs.size()));
  result.convergence_measure = options.iteration.convergence;
  switch (options.iteration.convergence) {
    case ConvergenceMeasure::Volume: result.convergence_threshold = options.iteration.convergence_volume_rel; break;
    case ConvergenceMeasure::Mean:
    case ConvergenceMeasure::P99:
      result.convergence_threshold =
          options.iteration.convergence_mm > 0.0
              ? options.iteration.convergence_mm
              : (options.iteration.convergence == ConvergenceMeasure::Mean ? 0.02 : 0.05) * g.min_spacing_mm();
      break;
  }
  auto organ_volumes = [&] {
    std::vector<double> v(static_cast<std::size_t>(organ_count), 0.0);
    for (const MeshRun& r : runs) v[static_cast<std::size_t>(r.organ)] += enclosed_volume_mm3(r.positions, sphere.triangles);
    return v;
  };
  std::vector<double> volumes = organ_volumes();
  InterMeshOptions inter{.tau = options.iteration.intermesh_tau, .epsilon_mm = 1e-6, .threads = all_threads};
  GuardOptions guard_options;
  guard_options.threads = all_threads;
  GuardWorkspace guard_workspace;

  auto snapshot = [&] {
    std::vector<DeformedMesh> meshes(runs.size());
    for (std::size_t m = 0; m < runs.size(); ++m) {
      meshes[m].organ = runs[m].organ;
      meshes[m].seed_index = static_cast<std::int32_t>(m);
      meshes[m].initial_radius_mm = runs[m].radius_mm;
      meshes[m].positions_lps_mm = runs[m].positions;
      meshes[m].labels = runs[m].labels;
      for (std::size_t i = 0; i < runs[m].labels.size(); ++i)
        if (runs[m].is_static[i])
          meshes[m].labels[i] = runs[m].frozen[i] ? VertexLabel::MeshIntersecting : VertexLabel::Static;
    }
    return meshes;
  };

  int still = 0;
  for (int k = 0; k < options.iteration.max_iterations; ++k) {
    progress.check_cancel();
    const auto t0 = Clock::now();
    IterationRecord rec;
    rec.iteration = k;
    rec.search_length_mm = search_length_mm(g, k, options.schedule);

    // 0. contact closing (psmesh addition): static vertices move toward the other meshes of their organ. Their
    // static positions are the proposals; the solve carries the neighbours along and the guard (step 8) checks them.
    if (runs.size() > 1 && options.iteration.contact_closing) {
      const IterationOptions& it = options.iteration;
      const double h = g.min_spacing_mm();
      double largest_radius = 0.0;
      for (const MeshRun& r : runs) largest_radius = std::max(largest_radius, mean_radius_mm(r.positions));
      const ContactClosingOptions cc{
          .gap_mm = it.contact_gap_voxels * h,
          .max_step_mm = it.contact_step_voxels * h,
          .reach_mm = std::max(it.contact_reach_voxels * h, it.contact_reach_rel * largest_radius),
          .threads = all_threads};
      std::vector<ClosingMesh> views(runs.size());
      std::vector<std::vector<std::uint8_t>> contact(runs.size());  // static, not frozen
      for (std::size_t m = 0; m < runs.size(); ++m) {
        contact[m] = runs[m].is_static;
        for (std::size_t i = 0; i < contact[m].size(); ++i)
          contact[m][i] = static_cast<std::uint8_t>(contact[m][i] && !runs[m].frozen[i]);
        views[m] = {.organ = runs[m].organ,
                    .triangles = sphere.triangles,
                    .positions_lps_mm = runs[m].positions,
                    .is_static = contact[m]};
      }
      const ContactClosingResult cr = close_contact_gaps(views, cc);
      for (std::size_t m = 0; m < runs.size(); ++m)
        for (const ClosingMove& mv : cr.moves[m])
          runs[m].static_position[static_cast<std::size_t>(mv.vertex)] = mv.position_lps_mm;
      rec.contact_moved = cr.moved;
      rec.contact_gap_mm = cr.mean_gap_mm;
    }

    // Steps 1-6, parallel over meshes (dynamic assignment; each mesh is computed by exactly one worker).
    std::atomic<std::size_t> next_mesh{0};
    std::atomic<bool> stop{false};
    run_workers(threads, stop, [&](int) {
      for (std::size_t m = next_mesh++; m < runs.size() && !stop; m = next_mesh++)
        step_mesh(sphere, volume, result.feature_models[static_cast<std::size_t>(runs[m].organ)],
                  rec.search_length_mm, options, inner_threads, runs[m]);
    });
    const auto t1 = Clock::now();

    // 7. inter-mesh crossings: both vertices become static, restored to their position before this iteration.
    if (runs.size() > 1) {
      std::vector<MeshMotion> motions(runs.size());
      for (std::size_t m = 0; m < runs.size(); ++m)
        motions[m] = {.organ = runs[m].organ,
                      .before_lps_mm = runs[m].positions,
                      .after_lps_mm = runs[m].next,
                      .first_constrained_lps_mm = {},
                      .is_static = runs[m].is_static};
      const InterMeshResult im = detect_intermesh_crossings(motions, inter);
      for (std::size_t m = 0; m < runs.size(); ++m)
        for (const StaticVertex& s : im.newly_static[m]) {
          const auto v = static_cast<std::size_t>(s.vertex);
          runs[m].is_static[v] = 1;
          runs[m].static_position[v] = s.position_lps_mm;
          runs[m].next[v] = s.position_lps_mm;
          runs[m].labels[v] = VertexLabel::Static;
        }
      rec.newly_static = im.newly_static_count;
      result.organ_contacts.insert(result.organ_contacts.end(), im.contacts.begin(), im.contacts.end());
    }
    const auto t2 = Clock::now();

    // 8. the guard: no triangle pair may intersect after the iteration. With guard_static_after, the guard's
    // contact reverts (a pair with another mesh's triangle) count the iterations in a row each vertex was set back
    // for a contact; at guard_static_after it becomes a static contact vertex (at its clean position).
    {
      std::vector<GuardMesh> before(runs.size());
      std::vector<std::vector<Vec3>> after(runs.size());
      for (std::size_t m = 0; m < runs.size(); ++m) {
        before[m] = {sphere.triangles, runs[m].positions};
        after[m] = std::move(runs[m].next);
      }
      const GuardResult gr = revert_until_clean(before, after, guard_options, &guard_workspace);
      rec.guard_reverted += gr.total_reverted;
      rec.guard_rounds = gr.rounds;
      if (runs.size() > 1 && options.iteration.guard_static_after > 0)
        for (std::size_t m = 0; m < runs.size(); ++m)
          rec.guard_static += pin_repeated(runs[m], runs[m].guard_strikes, gr.reverted_between[m],
                                           options.iteration.guard_static_after, false);
      // Frozen: set back for a pair within its own mesh (not for a contact) guard_freeze_after iterations in a row.
      if (options.iteration.guard_freeze_after > 0)
        for (std::size_t m = 0; m < runs.size(); ++m) {
          std::vector<std::int32_t> own;
          std::set_difference(gr.reverted[m].begin(), gr.reverted[m].end(), gr.reverted_between[m].begin(),
                              gr.reverted_between[m].end(), std::back_inserter(own));
          rec.guard_frozen +=
              pin_repeated(runs[m], runs[m].self_strikes, own, options.iteration.guard_freeze_after, true);
        }
      for (std::size_t m = 0; m < runs.size(); ++m) runs[m].next = std::move(after[m]);
    }
    const auto t3 = Clock::now();

    double sum = 0.0;
    std::int64_t count = 0;
    std::vector<double> moved;
    for (MeshRun& r : runs) {
      for (std::size_t i = 0; i < r.positions.size(); ++i) {
        const double d = norm(r.next[i] - r.positions[i]);
        sum += d;
        moved.push_back(d);
        rec.max_displacement_mm = std::max(rec.max_displacement_mm, d);
        rec.labels.add(r.is_static[i] ? (r.frozen[i] ? VertexLabel::MeshIntersecting : VertexLabel::Static)
                                      : r.labels[i]);
      }
      count += static_cast<std::int64_t>(r.positions.size());
      std::swap(r.positions, r.next);
      // A static vertex the guard set back returns to where it was: its static position follows.
      for (std::size_t i = 0; i < r.positions.size(); ++i)
        if (r.is_static[i]) r.static_position[i] = r.positions[i];
      rec.border_hits += r.border_hits;
      rec.search_cpu_s += r.search_s;
      rec.checks_cpu_s += r.checks_s;
      rec.solve_cpu_s += r.solve_s;
    }
    rec.mean_displacement_mm = sum / static_cast<double>(count);
    {
      const auto at = moved.begin() + static_cast<std::ptrdiff_t>((moved.size() - 1) * 99 / 100);
      std::nth_element(moved.begin(), at, moved.end());
      rec.p99_displacement_mm = *at;
    }
    {
      const std::vector<double> now = organ_volumes();
      for (std::size_t o = 0; o < now.size(); ++o) {
        rec.volume_ml += now[o] / 1000.0;
        if (now[o] > 0.0) rec.volume_change_rel = std::max(rec.volume_change_rel, std::abs(now[o] - volumes[o]) / now[o]);
      }
      volumes = now;
    }
    rec.mesh_steps_s = seconds(t0, t1);
    rec.intermesh_s = seconds(t1, t2);
    rec.guard_s = seconds(t2, t3);
    rec.wall_s = seconds(t0, Clock::now());
    result.history.push_back(rec);
    result.iterations = k + 1;
    if (observer) observer(rec, snapshot());
    progress.report(static_cast<double>(k + 1) / options.iteration.max_iterations);

    still = convergence_value(rec, result.convergence_measure) < result.convergence_threshold ? still + 1 : 0;
    if (still >= options.iteration.convergence_window) {
      result.converged = true;
      break;
    }
  }
  std::sort(result.organ_contacts.begin(), result.organ_contacts.end(), [](const ContactPair& a, const ContactPair& b) {
    return std::tie(a.mesh_a, a.vertex_a, a.mesh_b, a.vertex_b) < std::tie(b.mesh_a, b.vertex_a, b.mesh_b, b.vertex_b);
  });
  result.organ_contacts.erase(std::unique(result.organ_contacts.begin(), result.organ_contacts.end()),
                              result.organ_contacts.end());
  result.meshes = snapshot();
  result.wall_s = seconds(t_start, Clock::now());
  progress.report(1.0);
  return result;
}

}  // namespace psm
