#include "pipeline/report.h"

#include <Eigen/Core>

#include <chrono>
#include <ctime>
#include <fstream>

#include "pipeline/errors.h"
#include "pipeline/sys_error.h"
#include "pipeline/sha256.h"
#include "psmesh/version.h"

namespace psm {

InputRecord describe_input(const std::string& role, const std::filesystem::path& path) {
  InputRecord r;
  r.role = role;
  r.path = std::filesystem::absolute(path).lexically_normal().string();
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    r.sha256 = sha256_tree(path);
    for (const auto& e : std::filesystem::recursive_directory_iterator(path))
      if (e.is_regular_file()) r.bytes += e.file_size();
  } else {
    r.sha256 = sha256_file(path);
    r.bytes = std::filesystem::file_size(path, ec);
  }
  return r;
}

nlohmann::json software_versions() {
  return {{"psmesh", PSMESH_VERSION},
          {"itk", PSMESH_ITK_VERSION},
          {"eigen", std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) + "." +
                        std::to_string(EIGEN_MINOR_VERSION)},
          {"nlohmann_json", std::to_string(NLOHMANN_JSON_VERSION_MAJOR) + "." +
                                std::to_string(NLOHMANN_JSON_VERSION_MINOR) + "." +
                                std::to_string(NLOHMANN_JSON_VERSION_PATCH)},
          {"compiler", __VERSION__}};
}

nlohmann::json make_report(const RunReport& run, const Config& config, const std::vector<InputRecord>& inputs,
                           const nlohmann::json& command) {
  nlohmann::json in = nlohmann::json::array();
  for (const auto& r : inputs) in.push_back({{"role", r.role}, {"path", r.path}, {"sha256", r.sha256}, {"bytes", r.bytes}});
  nlohmann::json stages = nlohmann::json::array();
  for (const auto& s : run.stages)
    stages.push_back({{"name", s.name},
                      {"status", s.status},
                      {"wall_s", s.wall_s},
                      {"cpu_s", s.cpu_s},
                      {"peak_rss_mb", s.peak_rss_mb},
                      {"metrics", s.metrics},
                      {"warnings", s.warnings},
                      {"outputs", s.outputs},
                      {"key", s.key},
                      {"restored", s.restored}});
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
  return {{"psmesh_report_version", 1},
          {"status", run.status},
          {"finished_utc", stamp},
          {"command", command},
          {"world_frame", "LPS, millimetres (ITK/DICOM patient coordinates)"},
          {"inputs", in},
          {"parameters", config_to_json(config)},
          {"software", software_versions()},
          {"wall_s", run.wall_s},
          {"peak_rss_mb", run.peak_rss_mb},
          {"stages", stages},
          {"warnings", run.warnings}};
}

void write_json(const nlohmann::json& doc, const std::filesystem::path& file) {
  errno = 0;
  std::ofstream out(file);
  if (!out) throw OutputError("cannot write " + file.string() + ": " + system_reason());
  out << doc.dump(2) << '\n';
  out.close();
  if (!out) throw OutputError("cannot write " + file.string() + ": " + system_reason());
}

}  // namespace psm
