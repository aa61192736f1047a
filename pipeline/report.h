#pragma once
// report.json: inputs with content hashes, all parameters, software versions, per-stage timings and metrics,
// warnings. Written by the CLI for every successful run, so every asset is traceable to its exam and settings.
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/config.h"
#include "pipeline/runner.h"

namespace psm {

struct InputRecord {
  std::string role;  //!< "exam", "seeds", "config"
  std::string path;
  std::string sha256;  //!< of the file, or of the folder's files (DICOM)
  std::uintmax_t bytes = 0;
};

//! Hashes a file or folder into an InputRecord. \throw IoError
InputRecord describe_input(const std::string& role, const std::filesystem::path& path);

//! Versions of psmesh and the libraries it was built with.
nlohmann::json software_versions();

nlohmann::json make_report(const RunReport& run, const Config& config, const std::vector<InputRecord>& inputs,
                           const nlohmann::json& command);

//! Writes JSON with 2-space indentation. \throw OutputError
void write_json(const nlohmann::json& doc, const std::filesystem::path& file);

}  // namespace psm
