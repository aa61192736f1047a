#pragma once
// Which intermediate files a run writes into the output folder (stage results that later stages do not need).
#include <vector>

#include "pipeline/params.h"

namespace psm {

struct OutputOptions {
  bool write_exam = false;         //!< exam.nii.gz: the exam as read (DICOM converted), LPS geometry
  bool write_work_volume = true;   //!< work_volume.nrrd: cropped, isotropic, smoothed volume the segmentation sees
  bool write_previews = true;      //!< preview_*.png: QA pictures (orthogonal slices, seeds marked)
  bool dump_iterations = false;    //!< segment/iterations/NNNN/*.ply: every mesh after every iteration

  std::vector<Param> params() {
    return {flag("write_exam", write_exam, "write exam.nii.gz (the exam as read; DICOM converted to NIfTI)"),
            flag("write_work_volume", write_work_volume,
                 "write work_volume.nrrd (cropped, isotropic, smoothed volume)"),
            flag("write_previews", write_previews, "write preview_*.png QA pictures (orthogonal slices, seeds)"),
            flag("dump_iterations", dump_iterations,
                 "write every mesh after every segment iteration (segment/iterations/NNNN/*.ply)")};
  }
};

}  // namespace psm
