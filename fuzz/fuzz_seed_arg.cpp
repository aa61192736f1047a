// libFuzzer target: command-line seeds "organ:x,y,z" (psm::parse_seed_arg, stages/ingest/read_seeds.cpp), in both
// frames. Input: the string. Covers: missing or leading ':', wrong coordinate counts, non-numbers, NaN/inf, overflow.
#include "fuzz/fuzz_support.h"
#include "stages/ingest/read_seeds.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(psm::fuzz::as_text(data, size));
  for (psm::Frame frame : {psm::Frame::LPS, psm::Frame::RAS})
    psm::fuzz::run_accepting_psm_errors("fuzz_seed_arg", [&] { (void)psm::parse_seed_arg(text, frame); });
  return 0;
}
