#pragma once
// Synthetic volumes for segmentation convergence tests: analytic organ shapes (intensity 100) on background 0 with
// partial-volume edges and Gaussian noise, each with its ground-truth mask and seed points. A family of fixtures, one
// difficulty each (concavity, a faint boundary to a touching neighbour, a thin protrusion, the volume border, inner
// inhomogeneities), so a test can run one invariant over all of them.
//
// Every voxel's noise-free value is the mean intensity of supersampling^3 sub-samples of the analytic scene over the
// voxel's cube, so the 50 % level lies at the analytic surface; the truth mask holds the voxels whose truth-shape
// coverage is >= 1/2. Voxels whose centre is farther than half the voxel diagonal from every shape boundary (by a
// Lipschitz-1 distance bound) are not supersampled. Noise: std::mt19937 with Box-Muller normals (not
// std::normal_distribution, whose algorithm differs between standard libraries), one draw per voxel in voxel order, so
// a build is identical for the same options on any platform.
#include <cstdint>
#include <string>
#include <vector>

#include "pipeline/volume.h"

namespace psm::test {

struct SyntheticVolume {
  std::string name;
  Volume volume;                   //!< float intensities: organ ~100, background ~0, plus noise
  Mask truth;                      //!< 1 inside the organ to segment
  std::vector<Vec3> seeds_lps_mm;  //!< inside the truth, in organ parenchyma (noise-free value 100)
  double voxel_mm = 1.0;           //!< isotropic spacing
};

struct SyntheticOptions {
  double voxel_mm = 1.0;      //!< isotropic voxel size; the grid size follows from the shape's extent in mm
  double noise_sigma = 5.0;   //!< Gaussian noise standard deviation (intensity units); 0 = noise-free
  std::uint32_t seed = 2024;  //!< noise RNG seed
  int supersampling = 4;      //!< sub-samples per axis for the partial-volume effect, 1..8
};

//! Intensities and the dimensions (mm) of each fixture, for tests that compute analytic expectations.
namespace synthetic {
inline constexpr float organ = 100, background = 0, faint_boundary = 70, vessel = 160, cyst = 40;

// sphere: a ball of radius 20 mm; seed at the centre.
inline constexpr double sphere_radius_mm = 20;
// ellipsoid: semi-axes 28 / 18 / 12 mm, rotated, on a grid with an oblique (non-identity) direction.
inline constexpr double ellipsoid_axes_mm[3] = {28, 18, 12};
// c_shape: a tube of radius 8 mm around a 270 degree arc of radius 22 mm (axial plane), hemispherical ends;
// volume pi r^2 (R theta) + 4/3 pi r^3. Seeds on the arc at 3 angles.
inline constexpr double c_arc_radius_mm = 22, c_tube_radius_mm = 8, c_arc_degrees = 270;
// l_shape: the union of two rounded boxes (cores + ball of radius 4 mm): arm A with core 40 x 12 x 12 mm at
// [0, 40] x [0, 12] x [0, 12] (local frame), arm B with core 8 x 34 x 4 mm at [4, 12] x [6, 40] x [4, 8]; B's part
// below y = 16 (A's top) lies inside A. One seed per arm.
inline constexpr double l_round_mm = 4;
inline constexpr double l_arm_a_core_mm[2][3] = {{0, 0, 0}, {40, 12, 12}};
inline constexpr double l_arm_b_core_mm[2][3] = {{4, 6, 4}, {12, 40, 8}};
// touching_balls: two balls of radius 16 mm, centres 28 mm apart along L (x), overlapping in a lens; a 2 mm slab of
// intensity 70 centred on the mid-plane, inside the union, separates them. Truth: the first ball up to the mid-plane.
inline constexpr double touching_radius_mm = 16, touching_distance_mm = 28, touching_slab_mm = 2;
// protrusion: a ball of radius 18 mm with a flat-ended cylinder of radius 4 mm from its centre to 18 + 15 mm out.
inline constexpr double protrusion_ball_mm = 18, protrusion_radius_mm = 4, protrusion_length_mm = 15;
// border_cut: a ball of radius 24 mm whose centre is 8 mm inside the grid's low-i face (the outer face of the first
// voxel layer): the cap beyond it (height 16 mm, 26 % of the ball) is outside the volume.
inline constexpr double border_ball_mm = 24, border_centre_depth_mm = 8;
// vessels_cyst: a ball of radius 24 mm (100) crossed by a tube of radius 3 mm (160) and holding a ball of radius
// 5 mm (40); the truth is the whole ball.
inline constexpr double vc_ball_mm = 24, vc_vessel_radius_mm = 3, vc_cyst_radius_mm = 5;
}  // namespace synthetic

//! Names of all fixtures, in a fixed order: sphere, ellipsoid, c_shape, l_shape, touching_balls, protrusion,
//! border_cut, vessels_cyst.
std::vector<std::string> synthetic_volume_names();

//! Builds one fixture by name. \throw psm::InvalidInput for an unknown name or options out of range (voxel_mm not
//! in [0.25, 4], noise_sigma < 0 or not finite, supersampling outside 1..8).
SyntheticVolume make_synthetic_volume(const std::string& name, const SyntheticOptions& options = {});

//! All fixtures, in the order of synthetic_volume_names().
std::vector<SyntheticVolume> make_all_synthetic_volumes(const SyntheticOptions& options = {});

}  // namespace psm::test
