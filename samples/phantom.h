#pragma once
// Procedural abdominal CT phantom (code, not data): the bundled sample for the demo and a fixture for tests.
// A liver-like organ with concavities and inner inhomogeneities (vessels, a cyst), a kidney and body-wall muscle of
// nearly the same intensity touching it, ribs, fat, air, anisotropic voxels and noise; plus ground truth and seeds.
//
// The anatomy is defined in millimetres for an adult (body 300 x 220 mm, liver about 1.4 L) centred in the field of
// view, and shrunk uniformly (never enlarged) when the field of view is too small to hold it: the default grid
// (173 x 144 x 160 mm) gets a 0.554 scale, a 512 x 512 x 200 grid at 0.7 x 0.7 x 1.5 mm gets the adult size.
// Spacing and origin are rounded to float32 so that the geometry is exactly what a NIfTI file can carry.
#include <cstdint>
#include <filesystem>
#include <string>

#include "pipeline/seeds.h"
#include "pipeline/volume.h"

namespace psm {

struct PhantomOptions {
  Index3 size{192, 160, 64};         //!< voxels
  Vec3 spacing_mm{0.9, 0.9, 2.5};    //!< anisotropic, like a clinical abdominal CT
  double noise_sigma_hu = 12.0;      //!< Gaussian noise
  std::uint64_t seed = 20261213;     //!< noise RNG seed; same options -> identical phantom
  int supersampling = 3;             //!< sub-samples per axis for partial-volume effects
};

//! Noise-free intensities (HU) of the phantom's tissues; a voxel holding one tissue only has exactly this value
//! before noise. Liver, kidney and muscle differ by a few HU on purpose.
namespace phantom_hu {
inline constexpr float air = -1000, lung = -850, fat = -100, skin = 30, muscle = 50, liver = 60, liver_vessel = 150,
                       liver_cyst = 8, kidney = 48, spleen = 55, bile = 20, stomach_wall = 40, stomach_fluid = 15,
                       heart = 40, aorta = 160, csf = 15, cortical_bone = 700, marrow = 250;
}  // namespace phantom_hu

struct Phantom {
  Exam exam;          //!< CT in HU (int16-range values stored as float), LPS, oblique-free axial grid
  Mask liver;         //!< ground truth: 1 inside the liver (partial volume >= 50 %), vessels and cyst included
  Mask kidney;        //!< ground truth of the touching (right) kidney
  SeedSet seeds;      //!< organs "liver" (deepest + spread_1..3) and "kidney_right" (deepest + spread_1)
  PhantomOptions options;     //!< what it was built from
  double anatomy_scale = 1;   //!< anatomy size relative to the adult design (<= 1)
};

//! Builds the phantom. Deterministic for given options (also across thread counts).
//! \throw InvalidInput on sizes < 16, non-positive spacing, negative noise or supersampling outside 1..8.
Phantom make_phantom(const PhantomOptions& options = {});

//! Euclidean distance (mm) from each voxel centre inside `mask` to the nearest voxel centre outside it (0 outside the
//! mask); everything beyond the grid counts as outside. The "depth" of seeds, as in ../shared/data/*/case.json.
Image<float> organ_depth_mm(const Mask& mask);

//! Writes phantom.nii.gz, liver.nii.gz, kidney_right.nii.gz, liver_seeds.mrk.json, kidney_right_seeds.mrk.json and
//! case.json (the layout of ../shared/data) into `folder`, creating it. \throw OutputError
void write_phantom(const Phantom& phantom, const std::filesystem::path& folder);

}  // namespace psm
