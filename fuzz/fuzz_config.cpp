// libFuzzer target: configuration files and overrides (pipeline/config.cpp, pipeline/params.cpp).
// Input: the bytes of a JSON config file, read with psm::load_config_file (comments allowed) into a fresh Config,
// then every line applied as a command-line override "group.key=value" (psm::apply_override) to another Config, and
// both written back with psm::config_to_json. Covers: invalid JSON, non-objects, unknown and near-miss keys, wrong
// types, out-of-range, non-finite and non-integer values, unknown choices, deep nesting, odd override syntax.
#include "fuzz/fuzz_support.h"
#include "pipeline/config.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const auto file = psm::fuzz::scratch_dir() / "config.json";
  const std::string_view bytes = psm::fuzz::as_text(data, size);
  psm::fuzz::write_bytes(file, bytes);
  psm::fuzz::run_accepting_psm_errors("fuzz_config", [&] {
    psm::Config config;
    psm::load_config_file(config, file);
    (void)psm::config_to_json(config);
  });
  psm::Config overridden;
  for (std::string_view line : psm::fuzz::split_parts(bytes, "\n", 64))
    psm::fuzz::run_accepting_psm_errors("fuzz_config", [&] { psm::apply_override(overridden, std::string(line)); });
  psm::fuzz::run_accepting_psm_errors("fuzz_config", [&] { (void)psm::config_to_json(overridden); });
  return 0;
}
