#include "pipeline/stage.h"

namespace psm {

StageContext::StageContext(StageReport& report, Progress progress, std::filesystem::path output_dir,
                           std::function<void(const std::string&)> on_warning)
    : report_(report), progress_(std::move(progress)), output_dir_(std::move(output_dir)),
      on_warning_(std::move(on_warning)) {}

void StageContext::warn(const std::string& message) {
  report_.warnings.push_back(message);
  if (on_warning_) on_warning_(report_.name + ": " + message);
}

}  // namespace psm
