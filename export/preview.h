#pragma once
// QA picture: axial, coronal and sagittal slices through a point, side by side, with the seeds marked — so a person
// can check at a glance that the region of interest, the intensities and the seeds are where they should be.
// Radiological display: axial seen from the feet (patient's right on the left, anterior up), coronal seen from the
// front (right on the left, superior up), sagittal seen from the patient's left (anterior on the left, superior up).
#include <filesystem>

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

//! Renders the three panels through `centre_lps` (LPS mm). Seeds within 3 mm of a panel's plane are red crosses, the
//! others small orange marks at their projection.
RgbImage render_preview(const Volume& volume, const SeedSet& seeds, const Vec3& centre_lps, const PreviewOptions& options);

}  // namespace psm
