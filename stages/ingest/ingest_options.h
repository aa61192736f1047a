#pragma once
// Options of the ingest stage (exam + seeds). Units in the names; defaults documented in params().
#include <string>
#include <vector>

#include "pipeline/params.h"
#include "pipeline/volume.h"

namespace psm {

struct IngestOptions {
  //! DICOM SeriesInstanceUID to load when a folder holds several series; empty = the folder must hold exactly one.
  std::string series_uid;
  //! Modality override. Unknown = auto: DICOM's Modality tag, else CT when the intensities look like HU.
  Modality modality = Modality::Unknown;
  //! Largest relative deviation of a DICOM slice step from the median step before the series counts as uneven or
  //! missing slices.
  double slice_step_tolerance_rel = 0.05;
  //! Largest angle between the slice normal and the direction in which slice positions advance (gantry tilt).
  double max_gantry_tilt_deg = 0.5;
  //! Seeds closer than this to the volume's outer boundary are rejected.
  double seed_border_margin_mm = 2.0;
  //! CT only: a seed whose 3x3x3 neighbourhood mean is below this is "in air" and rejected.
  double ct_air_threshold_hu = -400.0;

  std::vector<Param> params() {
    return {
        text("series_uid", series_uid, "DICOM SeriesInstanceUID to load when the folder holds several series"),
        choice("modality", modality, {{Modality::Unknown, "auto"}, {Modality::CT, "CT"}, {Modality::MR, "MR"}},
               "exam modality; auto = DICOM tag, else CT when intensities look like HU"),
        real("slice_step_tolerance_rel", slice_step_tolerance_rel, 0.0, 0.5, "",
             "allowed relative deviation of DICOM slice steps from the median step"),
        real("max_gantry_tilt_deg", max_gantry_tilt_deg, 0.0, 45.0, "deg",
             "largest allowed angle between slice normal and slice stacking direction"),
        real("seed_border_margin_mm", seed_border_margin_mm, 0.0, 100.0, "mm",
             "seeds closer than this to the volume boundary are rejected"),
        real("ct_air_threshold_hu", ct_air_threshold_hu, -1100.0, 0.0, "HU",
             "CT: seeds whose neighbourhood mean is below this are rejected as 'in air'"),
    };
  }
};

}  // namespace psm
