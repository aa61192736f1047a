#pragma once
// The run configuration: every stage's options struct, with one registry of parameters ("group.key") that drives
// config files, command-line overrides, validation, --help and report.json.
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/limits_options.h"
#include "pipeline/output_options.h"
#include "pipeline/params.h"
#include "stages/assemble/assemble_options.h"
#include "stages/export/export_options.h"
#include "stages/ingest/ingest_options.h"
#include "stages/preprocess/preprocess_options.h"
#include "stages/tetrahedralize/tetrahedralize_options.h"
#include "stages/segment/deform_options.h"

namespace psm {

struct Config {
  IngestOptions ingest;
  PreprocessOptions preprocess;
  SegmentOptions segment;
  AssembleOptions assemble;
  TetrahedralizeOptions tetrahedralize;
  ExportOptions export_;  //!< group "export" (a C++ keyword, hence the underscore)
  OutputOptions output;
  LimitsOptions limits;  //!< memory and wall-time limits of the run (never part of a stage's cache key)

  //! Parameter groups bound to this object's fields ("ingest", "preprocess.crop", ...). Rebuild after copying.
  std::vector<ParamGroup> groups();
};

//! The parameter "group.key". \throw ConfigError for an unknown key, with the closest known keys suggested.
Param find_param(Config& config, const std::string& full_key);

//! Applies a JSON document: nested objects ({"preprocess": {"smooth": {"iterations": 3}}}) and/or dotted keys
//! ({"preprocess.smooth.iterations": 3}). \throw ConfigError naming the unknown key or the bad value and range.
void apply_config_json(Config& config, const nlohmann::json& doc, const std::string& source);

//! Reads a JSON config file and applies it. \throw InputNotFound, ConfigError (not JSON, unknown key, bad value).
void load_config_file(Config& config, const std::filesystem::path& file);

//! Applies "group.key=value" from the command line. \throw ConfigError
void apply_override(Config& config, const std::string& assignment);

//! All parameters as nested JSON (for report.json and `psmesh params --json`).
nlohmann::json config_to_json(const Config& config);

}  // namespace psm
