// libFuzzer target: DICOM series (psm::read_dicom_series, stages/ingest/read_dicom.cpp, through GDCM's Scanner and
// ImageReader). Input (fuzz_inputs.h, dicom_input): one DICOM file, written as series/slice0.dcm; an input holding the
// separator "PSMESH-FUZZ-NEXT-FILE" is several files (up to 8, slice0.dcm ...), so that a series of two or more
// slices gets past the single-slice check and reaches the geometry checks and pixel decoding. The header check
// refuses grids over the memory budget. Covers: non-DICOM files, missing/garbled tags (IOP, IPP, Pixel Spacing, Rows,
// Columns, NumberOfFrames, rescale), mixed series/modalities/sizes, duplicate positions, tilt, uneven steps, pixel
// data of the wrong length, colour and unsupported pixel formats, compressed transfer syntaxes.
#include "fuzz/fuzz_support.h"
#include "stages/ingest/read_exam.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  psm::fuzz::clear_scratch();
  const auto folder = psm::fuzz::dicom_input(psm::fuzz::scratch_dir(), psm::fuzz::as_text(data, size));
  psm::fuzz::run_accepting_psm_errors("fuzz_exam_dicom", [&] {
    (void)psm::read_dicom_series(folder, psm::IngestOptions{}, psm::fuzz::exam_header_check);
  });
  return 0;
}
