#pragma once
// Voxel topology for the mask fallback (mask_surface.h): the morphological closing with cavity fill that removes a
// union mask's thin tunnels and voids, and the genus screen that tells whether a closed mask still has handles.
#include <cstdint>
#include <vector>

#include "pipeline/volume.h"

namespace psm {

//! Working memory of close_and_fill, voxel_genus and thin_closing_fill, reused between calls on one grid (fresh
//! 8-byte-per-voxel grids per closing are paged in anew each time).
struct VoxelScratch {
  Mask outside;                             //!< the complement of the dilation
  Image<double> d_out;                      //!< its squared distance transform
  std::vector<std::uint8_t> reached, seen;  //!< flood-fill marks
};

//! One mask's dilations by several radii, from one squared distance transform, in a byte per voxel instead of the
//! transform's eight: level[v] is the index of the smallest radius whose dilation reaches v (squared distance <= r^2
//! in mm^2, the comparison close_and_fill makes with the transform itself), radii_mm.size() where none does.
struct DilationLevels {
  std::vector<double> radii_mm;     //!< ascending, distinct, > 0; empty when there were more than 254
  std::vector<std::uint8_t> level;  //!< per voxel of the mask's grid
  //! The index of exactly r_mm in radii_mm, -1 when it is not there.
  int index_of(double r_mm) const;
};

//! The levels of `m` for the radii > 0 among radii_mm (sorted and made distinct here; more than 254 give empty
//! levels, which close_and_fill then does without). `work` holds the distance transform (its storage reused).
DilationLevels dilation_levels(const Mask& m, std::vector<double> radii_mm, Image<double>& work);

//! Morphological closing of `m` by a ball of radius r_mm (exact distance transforms; the dilation from `levels`
//! when they hold r_mm, else from a transform of `m` computed here), then every background voxel that the grid
//! border cannot reach through 6-connected background is filled (cavities). Removes the thin tunnels and voids that
//! unstitched contact seams leave, which would otherwise become handles of the surface.
void close_and_fill(Mask& m, double r_mm, const DilationLevels* levels, VoxelScratch& scratch);

//! Homotopic thinning of a closed mask back toward the mask it was closed from: every voxel of `m` that is not in
//! `keep` and whose removal changes neither the components nor the handles nor the cavities (a simple point, 26-
//! connected foreground and 6-connected background, Bertrand and Malandain's test on the 3x3x3 neighbourhood) is
//! removed, from the background inward, until none is left (the grid's outer layer is left as it is).
//! What stays of the closing's fill are the sheets that span the tunnels it closed: a global closing also fills every
//! concavity narrower than its ball, which has no topological role. The sheets are then grown by `thicken` layers of
//! 26-neighbours that were in `m`, each added only when simple, so that they survive the blur. `m` keeps the genus,
//! the components and the cavities it had. `keep` (the unclosed mask with its cavities filled) must lie in `m`.
//! Returns the fill voxels left (after growing).
//! \throw psm::InvalidInput when the grids differ, `keep` is not inside `m`, or thicken < 0.
std::int64_t thin_closing_fill(Mask& m, const Mask& keep, int thicken, VoxelScratch& scratch);

//! Total genus of the foreground voxels from their Euler characteristic, genus = components - chi, for either digital
//! topology: 26 = the voxels as closed unit cubes (chi = V - E + F - C over the cells of the cube complex; an edge-
//! or corner-only contact connects), 6 = face adjacency only (chi = voxels - face-adjacent pairs + full 2x2 squares -
//! full 2x2x2 blocks). Cavities count as negative handles, so fill them first (close_and_fill does). Linear in the
//! grid size; a screen, not a mesh check: the blurred 0.5 level the surface mesher sees lies between the two.
//! \throw psm::InvalidInput for another connectivity.
std::int64_t voxel_genus(const Mask& mask, int connectivity = 26);

//! The same, with `seen` as the component count's working memory.
std::int64_t voxel_genus(const Mask& mask, int connectivity, std::vector<std::uint8_t>& seen);

}  // namespace psm
