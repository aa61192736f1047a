#pragma once
// One whole run: configuration, input hashing, the stages (restoring unchanged ones from the last run in the output
// folder), report.json and the atomic swap of the output folder. Shared by the CLI, `psmesh batch` children and the
// C++ API (psmesh/psmesh.h).
#include <atomic>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/console.h"
#include "pipeline/pipeline_data.h"
#include "pipeline/runner.h"

namespace psm {

struct PipelineRequest {
  std::string last_stage;  //!< "ingest" ... "export"; empty = the last
  PipelineInputs inputs;   //!< exam_sha256 is filled by run_pipeline
  std::filesystem::path output_dir;
  Config config;                                      //!< the base configuration (defaults unless the caller set it)
  std::vector<std::filesystem::path> config_files;    //!< applied in order on top of `config`
  std::vector<std::string> overrides;                 //!< "group.key=value", applied after the config files
  bool force = false;                                 //!< run every stage, even when the last run's results are valid
  nlohmann::json command = nlohmann::json::object();  //!< how it was invoked, for report.json ("argv", ...)
  //! Called (from another thread) when a run past its limits.timeout_s has not stopped within the grace period, after
  //! the staging folder was removed, with the error text. The CLI ends the process there (exit code 16); empty = wait.
  std::function<void(const std::string& error)> hard_timeout;
};

struct PipelineOutcome {
  RunReport run;
  std::filesystem::path output_dir;
  bool up_to_date = false;  //!< nothing ran: every stage's key and every output file matched the last run
  int stages_restored = 0;  //!< stages whose results came from the last run
};

//! Runs the pipeline into `request.output_dir` (replaced atomically on success; untouched on failure and when up to
//! date). Memory and time are bounded by config.limits (pipeline/limits.h). \throw psm::Error subclasses
//! (ConfigError, InputNotFound, ..., Cancelled, ResourceLimitError, TimeoutError); the previous output is kept.
PipelineOutcome run_pipeline(const PipelineRequest& request, Console& console, const std::atomic<bool>* cancel);

}  // namespace psm
