#pragma once
// The pipeline's stages in order. `psmesh run` runs them all; each subcommand runs a prefix ending at its stage.
#include <memory>
#include <string>
#include <vector>

#include "pipeline/stage.h"

namespace psm {

std::vector<std::unique_ptr<Stage>> pipeline_stages();

//! The stages up to and including `last` ("ingest", "preprocess", ...). \throw UsageError for an unknown name.
std::vector<std::unique_ptr<Stage>> stages_up_to(const std::string& last);

}  // namespace psm
