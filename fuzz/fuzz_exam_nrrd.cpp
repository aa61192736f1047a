// libFuzzer target: NRRD exams (psm::read_image_file, stages/ingest/read_image_file.cpp, through ITK's NrrdIO).
// Input: an attached NRRD file (written as exam.nrrd), or, when its header (up to the first blank line) has a
// "data file:" field, a detached header written as exam.nhdr with the bytes after the blank line as exam.raw next to
// it (the seed inputs name "data file: exam.raw"). The header check refuses grids over the memory budget.
// Covers: magic and version lines, dimension/sizes/type/endian/encoding fields, raw/ascii/gzip encodings, truncated
// data, nan/zero/negative spacings and space directions, 4-D and vector images, detached data files.
#include "fuzz/fuzz_support.h"
#include "stages/ingest/read_exam.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  psm::fuzz::clear_scratch();
  const auto file = psm::fuzz::nrrd_input(psm::fuzz::scratch_dir(), psm::fuzz::as_text(data, size));
  psm::fuzz::run_accepting_psm_errors("fuzz_exam_nrrd", [&] {
    (void)psm::read_image_file(file, psm::IngestOptions{}, psm::fuzz::exam_header_check);
  });
  return 0;
}
