// libFuzzer target: CSV seed files (psm::read_seed_csv, stages/ingest/read_seeds.cpp).
// Input: the file's bytes. Covers: missing or partial headers, '# frame:' comments with unknown frames, rows of the
// wrong width, non-numeric/NaN/overflowing coordinates, empty organ names, per-row frames, CR/LF and NUL bytes.
#include "fuzz/fuzz_support.h"
#include "stages/ingest/read_seeds.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const auto file = psm::fuzz::scratch_dir() / "seeds.csv";
  psm::fuzz::write_bytes(file, psm::fuzz::as_text(data, size));
  psm::fuzz::run_accepting_psm_errors("fuzz_seeds_csv", [&] { (void)psm::read_seed_csv(file); });
  return 0;
}
