#pragma once
// Options of the segment stage's deformation (METHOD.md §1, §3): one struct per concern, gathered in DeformOptions.
// Light header (no Eigen, no JSON): pipeline/config.h includes it.
#include <vector>

#include "pipeline/params.h"
#include "stages/segment/displacement.h"
#include "stages/segment/laplacian.h"
#include "stages/segment/segment_options.h"
#include "stages/segment/self_intersection.h"

namespace psm {

//! Initial spheres (METHOD.md §1).
struct SphereOptions {
  int side = 32;  //!< cells per cube face: V = 6 side^2 vertices per sphere (32: 6144)
  //! Initial radius; 0 = automatic: the largest radius in [radius_min_mm, radius_max_mm] whose shell stays in the
  //! seed's homogeneous region (see initial_radius_mm), then shrunk so that no two spheres overlap.
  double radius_mm = 0.0;
  double radius_min_mm = 2.0;
  double radius_max_mm = 15.0;
  //! Automatic radius: a shell is homogeneous while at least this fraction of its samples lie within
  //! homogeneity_sigmas robust standard deviations (1.4826 MAD) of the seed neighbourhood's median.
  double homogeneity_fraction = 0.8;
  double homogeneity_sigmas = 4.0;

  std::vector<Param> params() {
    return {integer("side", side, 2, 256, "", "quad-sphere cells per cube face (6 side^2 vertices)"),
            real("radius_mm", radius_mm, 0.0, 500.0, "mm", "initial sphere radius; 0 = automatic"),
            real("radius_min_mm", radius_min_mm, 0.1, 500.0, "mm", "smallest automatic radius"),
            real("radius_max_mm", radius_max_mm, 0.1, 500.0, "mm", "largest automatic radius"),
            real("homogeneity_fraction", homogeneity_fraction, 0.0, 1.0, "",
                 "automatic radius: share of shell samples near the seed's median"),
            real("homogeneity_sigmas", homogeneity_sigmas, 0.1, 100.0, "",
                 "automatic radius: robust standard deviations counted as near")};
  }
};

//! What the convergence test compares with its threshold after every iteration.
enum class ConvergenceMeasure {
  //! psmesh default: the largest relative change of an organ's enclosed volume in the iteration, |dV| / V (all
  //! meshes of the organ). Measured on the five real livers (README "Convergence"), accuracy peaks when the inflation
  //! has slowed to well under 1 % of the volume per iteration; after that the meshes only creep, a few hundredths of a
  //! millimetre per vertex and iteration, through boundaries too faint to stop them (Dice fell by 0.01-0.07 from
  //! there to iteration 150 on all five).
  Volume,
  Mean,  //!< the thesis: mean vertex displacement, mm
  P99,   //!< 99th percentile of the vertex displacements, mm
};

//! The iteration (METHOD.md §3 steps 5-7 and convergence).
struct IterationOptions {
  double alpha = 0.5;      //!< eq. 3.5 time step, (0, 1]
  int max_iterations = 150;
  //! Converged when the measure stays below its threshold for convergence_window consecutive iterations.
  ConvergenceMeasure convergence = ConvergenceMeasure::Volume;
  //! Threshold of Volume: relative volume change per iteration.
  double convergence_volume_rel = 0.005;
  //! Threshold of Mean and P99 (mm); 0 = 0.02 (Mean) or 0.05 (P99) of the smallest voxel spacing.
  double convergence_mm = 0.0;
  int convergence_window = 3;
  //! A vertex whose own position is already a feature point searches backwards along -normal, up to this many
  //! voxels, for the last non-feature point and takes it as its target (pulls overshoots back); 0 = off (thesis).
  double retreat_voxels = 1.5;
  //! psmesh addition: a target farther than max(max_step_voxels * voxel, max_step_rel * the mesh's mean radius) from
  //! its vertex is pulled in to that distance along the same direction. Small spheres then grow in steps they can
  //! take without folding (the thesis lets a 2 mm sphere aim 60 mm away at once, which fails most self-intersection
  //! tests of iteration 0). 0 and 0 = off.
  double max_step_voxels = 2.0;
  double max_step_rel = 0.1;
  //! psmesh addition: a vertex whose ray finds no feature within the search length lies at least that deep inside
  //! the organ, so it aims that far (capped by the step limit) along its normal instead of becoming solitary. Without
  //! it, vertices deeper than the shrinking search length stop moving and the mesh stalls short of the boundary.
  //! false = the thesis (solitary vertices follow their Laplacian coordinates).
  bool inflate_solitary = true;
  double intermesh_tau = 0.0;  //!< inter-mesh crossing threshold in [-1, 0]
  //! psmesh addition: a vertex the intersection guard sets back in this many consecutive iterations because its
  //! triangles would meet another mesh's (a contact the vertex-based inter-mesh test of step 7 misses, e.g. an edge
  //! crossing between vertices) becomes static there, as step 7's do. 0 = never: such vertices are set back and
  //! proposed again every iteration (on the phantom liver the guard then set back 3-7 thousand of 24576 vertices per
  //! iteration and the loop ran into max_iterations). 1 freezes contacts at once, which keeps meshes from sliding
  //! along each other into corners (Dice -0.01 to -0.015 on the L-shape and touching-balls fixtures).
  int guard_static_after = 3;
  //! psmesh addition: a vertex the guard sets back this many iterations in a row for a pair within its own mesh (two
  //! parts of one mesh pressing on each other) is frozen there: pinned like a static vertex, but labelled
  //! mesh-intersecting and kept by the assemble stage (it faces no other mesh). Without it, on three of the four MR
  //! livers the guard set back 65-67 % of all vertices in the last iteration (MR02 31 %, CT 11 %): they kept
  //! proposing the same crossing moves (the first round alone found ~22 000 intersecting pairs on MR03). With it that
  //! is 0-2 %; 25-55 % of the MR vertices (CT 8 %) end frozen, and the MR livers' mean segment Dice rose from 0.727 to
  //! 0.735. 0 = never.
  int guard_freeze_after = 3;
  //! psmesh addition: after the time step each free vertex moves this share of the tangential part of (mean of its 4
  //! neighbours - itself). The Laplacian prior keeps the current shape, spacing included, so without it the meshes
  //! bunch up where they press into corners (edges down to 0.2 mm) and stretch elsewhere (up to 17 mm on MR03). With
  //! guard_freeze_after 3, the segment Dice of the four MR livers averaged 0.749 / 0.759 / 0.767 / 0.757 at 0.3 / 0.5 /
  //! 0.75 / 1 (0.727 with neither, 0.736 freezing alone); CT and the phantom moved by at most 0.001. Off by default
  //! (0.75 recommended for MR) because the assemble stage's sphere fixtures then leave their bounds: at 0.75 the
  //! triple junction's facing arcs end 4.0-4.8 mm apart and it falls back to the union, and with the contact rims kept
  //! out of the relaxation it stitches but 1.54-1.60 mm (> 1 voxel) from its parts, 4 spheres +1.07 % in volume.
  double tangential_relaxation = 0.0;
  //! psmesh addition: the Laplacian rows of step 5 aim at (1 - laplacian_damping) times the current Laplacian
  //! coordinates instead of the coordinates themselves, so folds and wrinkles flatten a little every iteration (a
  //! membrane pull) rather than being preserved. 0 = the thesis. Segment Dice of the four MR livers (with
  //! constraint_weight 0.5, guard_freeze_after 3): 0.793 / 0.827 / 0.762 / 0.668 (mean 0.763) at 0, 0.769 at 0.1,
  //! 0.814 / 0.842 / 0.770 / 0.688 (0.779, ASSD better on all four) at 0.3, 0.773 / 0.780 / 0.778 at 0.5 / 0.75 / 1;
  //! CT 0.883-0.886, phantom 0.939-0.941 throughout.
  double laplacian_damping = 0.3;
  //! psmesh addition (stages/segment/contact_closing.h): static vertices freeze up to a step limit short of the mesh
  //! they met (a median 1.8-2.8 mm, up to 25 mm, on the real livers) and the assemble stage has to bridge that.
  //! Each iteration every static vertex moves toward the nearest point of the organ's other meshes by a quarter of the
  //! gap above contact_gap_voxels, at most contact_step_voxels, if that point lies within
  //! max(contact_reach_voxels * voxel, contact_reach_rel * the largest mean mesh radius); the guard checks the moves.
  //! Off by default: it closes the gaps (phantom median 0.73-0.97 -> 0.22-0.24 mm) but the assemble stage does not
  //! gain yet (the surfaces still part steeply past the contact, so the rims stay 4-7 mm apart) and on the sphere
  //! fixtures the triple junction then fails the stitch (4 self-intersecting face pairs) and 4 and 8 spheres exceed
  //! their volume bounds (1.02 %, 2.16 %).
  bool contact_closing = false;
  double contact_gap_voxels = 0.25;
  double contact_step_voxels = 1.0;
  double contact_reach_voxels = 4.0;
  double contact_reach_rel = 0.25;
  int threads = 0;             //!< 0 = all cores; results do not depend on it

  std::vector<Param> params() {
    return {real("alpha", alpha, 1e-3, 1.0, "", "time step: v <- (1 - alpha) v + alpha v'"),
            integer("max_iterations", max_iterations, 1, 100000, "", "iterations at most"),
            choice("convergence", convergence,
                   {{ConvergenceMeasure::Volume, "volume"},
                    {ConvergenceMeasure::Mean, "mean"},
                    {ConvergenceMeasure::P99, "p99"}},
                   "convergence measure: volume = largest relative change of an organ's volume per iteration, "
                   "mean = mean vertex displacement (the thesis), p99 = 99th-percentile vertex displacement"),
            real("convergence_volume_rel", convergence_volume_rel, 0.0, 1.0, "",
                 "volume measure: relative volume change per iteration below which an iteration counts as still"),
            real("convergence_mm", convergence_mm, 0.0, 100.0, "mm",
                 "mean / p99 measure: displacement below which an iteration counts as still; 0 = 0.02 / 0.05 voxel"),
            integer("convergence_window", convergence_window, 1, 1000, "", "still iterations in a row to stop"),
            real("retreat_voxels", retreat_voxels, 0.0, 100.0, "voxels",
                 "vertices inside a feature search backwards this far for the boundary; 0 = off"),
            real("max_step_voxels", max_step_voxels, 0.0, 1000.0, "voxels",
                 "targets are pulled in to at most this far (or max_step_rel of the mesh radius, the larger)"),
            real("max_step_rel", max_step_rel, 0.0, 100.0, "", "largest target distance relative to the mesh radius"),
            flag("inflate_solitary", inflate_solitary,
                 "vertices with no feature within the search length aim outward by the step limit"),
            real("intermesh_tau", intermesh_tau, -1.0, 0.0, "", "inter-mesh crossing threshold (direction cosine)"),
            integer("guard_static_after", guard_static_after, 0, 100000, "iterations",
                    "a vertex the guard sets back this many iterations in a row for touching another mesh becomes "
                    "static; 0 = never"),
            integer("guard_freeze_after", guard_freeze_after, 0, 100000, "iterations",
                    "a vertex the guard sets back this many iterations in a row for a pair within its own mesh is "
                    "frozen (mesh-intersecting); 0 = never"),
            real("tangential_relaxation", tangential_relaxation, 0.0, 1.0, "",
                 "share of the tangential offset to the neighbours' mean each free vertex moves per iteration"),
            real("laplacian_damping", laplacian_damping, 0.0, 1.0, "",
                 "share of the current Laplacian coordinates the deformation lets go of per iteration (0 = thesis)"),
            flag("contact_closing", contact_closing,
                 "static contact vertices move toward the other meshes of their organ until the gap is closed"),
            real("contact_gap_voxels", contact_gap_voxels, 0.0, 100.0, "voxels", "contact closing: gap left"),
            real("contact_step_voxels", contact_step_voxels, 1e-3, 100.0, "voxels",
                 "contact closing: largest move of a vertex per iteration"),
            real("contact_reach_voxels", contact_reach_voxels, 1e-3, 1000.0, "voxels",
                 "contact closing: static vertices farther from the other meshes stay (or contact_reach_rel)"),
            real("contact_reach_rel", contact_reach_rel, 0.0, 100.0, "",
                 "contact closing: reach relative to the largest mean mesh radius (or contact_reach_voxels)"),
            integer("threads", threads, 0, 1024, "", "worker threads; 0 = all cores")};
  }
};

//! Everything deform() needs besides the volume and the seeds. Defaults: the thesis (tau 0.4, alpha 0.5) with the
//! psmesh decisions documented on each field.
struct DeformOptions {
  SphereOptions sphere;
  FeatureOptions features;
  CorrespondenceOptions search;
  SearchScheduleOptions schedule;
  FlipOptions flip;
  SelfIntersectionOptions self_intersection{.marking = IntersectionMarking::BallOwner};
  //! psmesh decision: constraint_weight 0.5 rather than the thesis's 1 (LaplacianOptions' own default), so the
  //! Laplacian prior keeps more of the mesh's shape against the targets of one iteration. Segment Dice of the four MR
  //! livers (with guard_freeze_after 3): 0.755 / 0.813 / 0.706 / 0.665 at 1, 0.786 / 0.824 / 0.743 / 0.646 at 0.7,
  //! 0.793 / 0.827 / 0.762 / 0.668 at 0.5 (mean 0.735 -> 0.763), 0.25 worse (MR03 0.664, MR05 0.604); CT 0.884 ->
  //! 0.883, phantom 0.940 at each.
  LaplacianOptions laplacian{.constraint_weight = 0.5};
  IterationOptions iteration;
};

//! Which feature predicates the segment stage uses. Auto picks the modality's documented default (one for CT, one for
//! MR: see feature_options_for in segment_stage.h); Thesis is the min/max window alone and also turns off the two
//! search additions (search.skip_bright_mm = 0, search.persist_voxels = 0, search.edge_refine_voxels = 0, search.step_edge_sigmas = 0,
//! iteration.inflate_solitary = false, the contact closing, freezing, tangential relaxation and Laplacian damping, laplacian.constraint_weight = 1) and converges on the mean vertex displacement (iteration.convergence = mean) as
//! the thesis does; Custom uses segment.features.*
//! exactly as configured.
enum class FeatureProfile { Auto, Thesis, Custom };

//! The segment stage's configuration.
struct SegmentOptions {
  FeatureProfile profile = FeatureProfile::Auto;
  //! The organ mask fills gaps up to this many work-volume voxels wide between two meshes of the organ (organ_mask.h).
  double seam_gap_voxels = 3.0;
  DeformOptions deform;

  std::vector<Param> params() {
    return {choice("features_profile", profile,
                   {{FeatureProfile::Auto, "auto"}, {FeatureProfile::Thesis, "thesis"}, {FeatureProfile::Custom, "custom"}},
                   "feature predicates: auto = the modality's default, thesis = min/max window with no "
                   "bright-run skipping, solitary vertices left to the Laplacian and convergence on the mean displacement, "
                   "custom = segment.features.* as set"),
            real("seam_gap_voxels", seam_gap_voxels, 0.0, 20.0, "voxels",
                 "organ mask: fill gaps up to this wide between the organ's meshes; 0 = plain union")};
  }
};

}  // namespace psm
