#pragma once
// QA picture: axial, coronal and sagittal slices through a point, side by side, with the seeds marked — so a person
// can check at a glance that the region of interest, the intensities and the seeds are where they should be.
// Radiological display: axial seen from the feet (patient's right on the left, anterior up), coronal seen from the
// front (right on the left, superior up), sagittal seen from the patient's left (anterior on the left, superior up).
#include <array>
#include <cstdint>
#include <filesystem>
#include <vector>

#include "export/png.h"
#include "pipeline/seeds.h"
#include "pipeline/volume.h"

namespace psm {

struct PreviewOptions {
  double window_center = 40.0;  //!< intensity shown mid-grey; with auto_window false
  double window_width = 400.0;  //!< CT soft-tissue window by default
  bool auto_window = false;     //!< window from the 1st-99th percentile (MR)
  double pixel_mm = 0.0;        //!< 0 = the volume's smallest spacing
};

//! A mask drawn as a coloured outline (e.g. an organ's segmentation or its ground truth). The mask may sit on any grid
//! (nearest voxel at each pixel's LPS point; outside its grid = 0); the outline is where the mask changes between
//! neighbouring pixels.
struct MaskOverlay {
  const Mask* mask = nullptr;
  std::array<std::uint8_t, 3> rgb{0, 255, 0};
};

//! Renders the three panels through `centre_lps` (LPS mm). Seeds within 3 mm of a panel's plane are red crosses, the
//! others small orange marks at their projection; overlays are outlined on top in their colours.
RgbImage render_preview(const Volume& volume, const SeedSet& seeds, const Vec3& centre_lps, const PreviewOptions& options,
                        const std::vector<MaskOverlay>& overlays = {});

}  // namespace psm
