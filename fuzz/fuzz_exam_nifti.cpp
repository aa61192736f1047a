// libFuzzer target: NIfTI-1 exams (psm::read_image_file, stages/ingest/read_image_file.cpp, through ITK's NIfTI IO).
// Input: the file's bytes, written as exam.nii, or as exam.nii.gz when they start with the gzip magic (1f 8b). The
// header check refuses grids over the memory budget as a real run does (fuzz_support.h, exam_header_check).
// Covers: short and byte-swapped headers, hostile dim[]/pixdim[]/bitpix/datatype/vox_offset, truncated voxel data,
// broken gzip streams, 2-D and 4-D images, vector voxels, NaN spacings, qform/sform directions, NaN/inf voxels.
#include "fuzz/fuzz_support.h"
#include "stages/ingest/read_exam.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  psm::fuzz::clear_scratch();
  const auto file = psm::fuzz::nifti_input(psm::fuzz::scratch_dir(), psm::fuzz::as_text(data, size));
  psm::fuzz::run_accepting_psm_errors("fuzz_exam_nifti", [&] {
    (void)psm::read_image_file(file, psm::IngestOptions{}, psm::fuzz::exam_header_check);
  });
  return 0;
}
