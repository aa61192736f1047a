// libFuzzer target: MetaImage exams (psm::read_image_file -> stages/ingest/read_metaimage.cpp, psmesh's own reader;
// ITK's MetaIO no longer reads: fuzzing kept finding crashes inside it).
// Input: a MetaImage file. With "ElementDataFile = LOCAL" (or no ElementDataFile line) it is written whole as
// exam.mha; otherwise the header up to the end of its ElementDataFile line is written as exam.mhd and the remaining
// bytes as exam.raw next to it (the seed inputs name "ElementDataFile = exam.raw"). The header check refuses grids
// over the memory budget. Covers: NDims/DimSize/ElementSpacing/ElementType/ElementNumberOfChannels, byte order,
// CompressedData/CompressedDataSize, TransformMatrix, HeaderSize, truncated data, detached and missing data files,
// LIST and pattern slice files.
#include "fuzz/fuzz_support.h"
#include "stages/ingest/read_exam.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  psm::fuzz::clear_scratch();
  const auto file = psm::fuzz::mha_input(psm::fuzz::scratch_dir(), psm::fuzz::as_text(data, size));
  psm::fuzz::run_accepting_psm_errors("fuzz_exam_mha", [&] {
    (void)psm::read_image_file(file, psm::IngestOptions{}, psm::fuzz::exam_header_check);
  });
  return 0;
}
