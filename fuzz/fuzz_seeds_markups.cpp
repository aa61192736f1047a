// libFuzzer target: 3D Slicer Markups JSON seed files (psm::read_markups_json, stages/ingest/read_seeds.cpp).
// Input: the file's bytes. Covers: malformed JSON, non-object documents, missing/odd 'markups', wrong types of every
// field, unknown coordinate systems and units, non-3-element or non-numeric positions, NaN/huge numbers, empty names.
#include "fuzz/fuzz_support.h"
#include "stages/ingest/read_seeds.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const auto file = psm::fuzz::scratch_dir() / "seeds.mrk.json";
  psm::fuzz::write_bytes(file, psm::fuzz::as_text(data, size));
  psm::fuzz::run_accepting_psm_errors("fuzz_seeds_markups", [&] { (void)psm::read_markups_json(file); });
  return 0;
}
