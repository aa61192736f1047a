// libFuzzer target: batch manifests (psm::read_batch_manifest, pipeline/cli/batch_manifest.cpp) and the command lines
// made from them (psm::psmesh_run_arguments). Input: the manifest's bytes (the files it names are not opened).
// Covers: invalid JSON, versions, unknown keys at every level, wrong types, empty and malformed names, duplicate
// names and outputs, outputs nested in one another or holding inputs, bad "set" overrides and "seed" strings.
#include "fuzz/fuzz_support.h"
#include "pipeline/cli/batch_manifest.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const auto file = psm::fuzz::scratch_dir() / "manifest.json";
  psm::fuzz::write_bytes(file, psm::fuzz::as_text(data, size));
  psm::fuzz::run_accepting_psm_errors("fuzz_batch_manifest", [&] {
    const psm::BatchManifest manifest = psm::read_batch_manifest(file);
    for (const psm::BatchExam& exam : manifest.exams) (void)psm::psmesh_run_arguments(exam);
  });
  return 0;
}
