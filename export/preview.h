#pragma once
// QA picture: axial, coronal and sagittal slices through a point, side by side, with the seeds marked — so a person
// can check at a glance that the region of interest, the intensities and the seeds are where they should be.
// Radiological display: axial seen from the feet (patient's right on the left, anterior up), coronal seen from the
// front (right on the left, superior up), sagittal seen from the patient's left (anterior on the left, superior up).
#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "export/png.h"
#include "pipeline/mesh.h"
#include "pipeline/seeds.h"
#include "pipeline/volume.h"

namespace psm {

//! Which panels render_preview draws (one panel alone is an image of that panel only).
enum class PreviewPanels { All, Axial, Coronal, Sagittal };

//! An axis-aligned box in LPS mm (lo <= hi per axis).
struct PreviewRegion {
  Vec3 lo_lps_mm{0, 0, 0};
  Vec3 hi_lps_mm{0, 0, 0};
};

struct PreviewOptions {
  double window_center = 40.0;  //!< intensity shown mid-grey; with auto_window false
  double window_width = 400.0;  //!< CT soft-tissue window by default
  bool auto_window = false;     //!< window from the 1st-99th percentile (MR)
  double pixel_mm = 0.0;        //!< 0 = the volume's smallest spacing
  PreviewPanels panels = PreviewPanels::All;
  //! Only this part of the volume (clipped to the volume's bounding box); unset = the whole volume.
  std::optional<PreviewRegion> region;
};

//! A mask drawn as a coloured outline (e.g. an organ's segmentation or its ground truth). The mask may sit on any grid
//! (nearest voxel at each pixel's LPS point; outside its grid = 0); the outline is where the mask changes between
//! neighbouring pixels.
struct MaskOverlay {
  const Mask* mask = nullptr;
  std::array<std::uint8_t, 3> rgb{0, 255, 0};
};

//! A triangle surface drawn as its cross-section with each panel's plane: one-pixel lines where its triangles cut the
//! plane (e.g. an organ's final surface, or a deformed mesh of the inflation). Open surfaces are fine.
struct MeshOverlay {
  const SurfaceMesh* mesh = nullptr;
  std::array<std::uint8_t, 3> rgb{0, 255, 0};
};

//! Renders the three panels through `centre_lps` (LPS mm). Seeds within 3 mm of a panel's plane are red crosses, the
//! others small orange marks at their projection; overlays are outlined on top in their colours.
RgbImage render_preview(const Volume& volume, const SeedSet& seeds, const Vec3& centre_lps, const PreviewOptions& options,
                        const std::vector<MaskOverlay>& overlays = {});

//! As above, with mesh cross-sections drawn after the mask outlines (in list order) and before the seeds.
RgbImage render_preview(const Volume& volume, const SeedSet& seeds, const Vec3& centre_lps,
                        const PreviewOptions& options, const std::vector<MaskOverlay>& overlays,
                        const std::vector<MeshOverlay>& meshes);

}  // namespace psm
