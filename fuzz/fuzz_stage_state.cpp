// libFuzzer target: stage state files of incremental runs (psm::read_stage_state, pipeline/stage_state.cpp and
// pipeline/stage_state_codec.cpp). read_stage_state must never throw for a bad file: any exception is a finding here.
//
// Input (fuzz_inputs.h, stage_state_input): byte 0 picks the stage and the mode; the rest is the payload (framed
// mode: written with a valid header, zlib stream and CRCs, so the fuzzer works on the per-type decoders: counts,
// sizes, enum values, mesh indices, quad-sphere rings, inflation snapshots) or the whole file (raw mode: header CRC
// recomputed, so hostile header fields such as payload and compressed sizes, strings and version get past it).
// A file that loads is written back with write_stage_state and must load again (round trip).
#include "fuzz/fuzz_support.h"
#include "pipeline/stage_state.h"

namespace {

psm::StageStateLoad load(const std::string& stage, const std::filesystem::path& file, psm::PipelineData& data) {
  try {
    return psm::read_stage_state(data, stage, file, psm::fuzz::kStageStateKey);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fuzz_stage_state: FINDING: read_stage_state threw: %s\n", e.what());
    std::abort();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string stage = psm::fuzz::stage_state_input(psm::fuzz::scratch_dir(), psm::fuzz::as_text(data, size));
  if (stage.empty()) return 0;
  const auto file = psm::fuzz::scratch_dir() / "stage.state";
  psm::PipelineData loaded;
  const psm::StageStateLoad r = load(stage, file, loaded);
  if (r.loaded != r.why.empty()) {
    std::fprintf(stderr, "fuzz_stage_state: FINDING: loaded = %d but why = '%s'\n", r.loaded, r.why.c_str());
    std::abort();
  }
  if (psm::fuzz::verbose())
    std::fprintf(stderr, "fuzz_stage_state: %s: %s\n", stage.c_str(), r.loaded ? "loaded" : r.why.c_str());
  if (r.loaded) {
    const auto again = psm::fuzz::scratch_dir() / "again.state";
    psm::write_stage_state(loaded, stage, again, psm::fuzz::kStageStateKey);
    psm::PipelineData back;
    const psm::StageStateLoad r2 = load(stage, again, back);
    if (!r2.loaded) {
      std::fprintf(stderr, "fuzz_stage_state: FINDING: round trip of a loaded '%s' state fails: %s\n", stage.c_str(),
                   r2.why.c_str());
      std::abort();
    }
  }
  return 0;
}
