#pragma once
// The one runner: runs stages in order, owns timing, progress, logging and the run report. Stages never time
// themselves.
#include <atomic>
#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/console.h"
#include "pipeline/stage.h"

namespace psm {

struct RunReport {
  std::vector<StageReport> stages;
  double wall_s = 0.0;
  double peak_rss_mb = 0.0;
  std::string status = "not run";  //!< "ok" or "failed"
  std::string error;               //!< what() of the failure
  std::vector<std::string> warnings;  //!< all stages' warnings, prefixed with the stage name
};

//! Runs `stages` on `data`, each writing into `output_dir`. Checks each stage's preconditions right before it runs.
//! On failure the stage's report is marked failed and the exception is rethrown after `report` is complete; stages
//! after it are reported "not run". `cancel` (may be null) is polled through each stage's Progress.
void run_stages(const std::vector<const Stage*>& stages, PipelineData& data, const std::filesystem::path& output_dir,
                Console& console, const std::atomic<bool>* cancel, RunReport& report);

}  // namespace psm
