#include "pipeline/run_cache.h"

#include <dlfcn.h>

#include <fstream>

#include "pipeline/errors.h"
#include "pipeline/sha256.h"
#include "pipeline/sys_error.h"
#include "psmesh/git_describe.h"
#include "psmesh/version.h"

namespace psm {
namespace fs = std::filesystem;
namespace {

constexpr int kCacheFormat = 1;

//! The build in a key: the git describe, and where the tree had uncommitted changes ("-dirty", or no git at all) also
//! the SHA-256 of the file holding this code (the executable, or the C++ API's shared library): two builds of
//! different uncommitted trees share the describe. Hashed once per process (a 9 MB executable: tens of ms).
const std::string& build_identity() {
  static const std::string id = [] {
    const std::string describe = PSMESH_GIT_DESCRIBE;
    const bool dirty = describe == "unknown" || (describe.size() >= 6 && describe.ends_with("-dirty"));
    if (!dirty) return describe;
    std::filesystem::path file = "/proc/self/exe";
    Dl_info info{};
    if (dladdr(reinterpret_cast<const void*>(&build_identity), &info) != 0 && info.dli_fname != nullptr &&
        info.dli_fname[0] == '/')
      file = info.dli_fname;
    try {
      return describe + "+" + sha256_file(file);
    } catch (const std::exception&) {
      return describe + "+unhashed";  // no file to hash: the describe alone, as before
    }
  }();
  return id;
}

}  // namespace

std::vector<std::string> stage_keys(const Config& config, const PipelineInputs& pipeline_inputs,
                                    const std::vector<InputRecord>& inputs, const std::vector<std::string>& stages) {
  nlohmann::json in = nlohmann::json::array();
  for (const InputRecord& r : inputs) in.push_back({r.role, r.path, r.sha256});
  const nlohmann::json first = {{"psmesh", PSMESH_VERSION},
                                {"commit", build_identity()},
                                {"inputs", in},
                                {"seed_args", pipeline_inputs.seed_args},
                                {"seed_arg_frame", pipeline_inputs.seed_arg_frame == Frame::RAS ? "RAS" : "LPS"},
                                {"organ", pipeline_inputs.organ.value_or("")}};
  const nlohmann::json params = config_to_json(config);
  std::string key = sha256_hex(first.dump());
  std::vector<std::string> keys;
  for (const std::string& stage : stages) {
    const nlohmann::json own = {{"stage", stage},
                                {"parameters", params.contains(stage) ? params.at(stage) : nlohmann::json()},
                                {"output", params.contains("output") ? params.at("output") : nlohmann::json()}};
    key = sha256_hex(key + "\n" + own.dump());
    keys.push_back(key);
  }
  return keys;
}

StageCaching stage_caching(const std::string& stage) {
  if (stage == "segment" || stage == "assemble" || stage == "tetrahedralize") return StageCaching::StateAndFiles;
  if (stage == "export") return StageCaching::FilesOnly;
  return StageCaching::RunAgain;
}

fs::path stage_state_file(const fs::path& dir, const std::string& stage) {
  return dir / kRunCacheDir / "state" / (stage + ".bin");
}

std::optional<RunCache> read_run_cache(const fs::path& output_dir) {
  std::ifstream f(output_dir / kRunCacheDir / "run.json");
  if (!f) return std::nullopt;
  try {
    const nlohmann::json j = nlohmann::json::parse(f);
    if (j.at("format").get<int>() != kCacheFormat) return std::nullopt;
    RunCache c;
    c.folder = output_dir;
    for (const auto& s : j.at("stages")) {
      CachedStage cs;
      cs.name = s.at("name").get<std::string>();
      cs.key = s.at("key").get<std::string>();
      cs.report = s.at("report");
      for (const auto& file : s.at("files"))
        cs.files.emplace_back(file.at(0).get<std::string>(), file.at(1).get<std::string>());
      c.stages.push_back(std::move(cs));
    }
    return c;
  } catch (const std::exception&) {
    return std::nullopt;  // a damaged cache only costs a full run
  }
}

std::string output_hash(const fs::path& dir, const std::string& relative) {
  const fs::path p = dir / relative;
  std::error_code ec;
  try {
    if (fs::is_directory(p, ec)) return sha256_tree(p);
    if (fs::is_regular_file(p, ec)) return sha256_file(p);
  } catch (const std::exception&) {
  }
  return {};
}

void write_run_cache(const fs::path& staging, const RunReport& report) {
  nlohmann::json stages = nlohmann::json::array();
  for (const StageReport& s : report.stages) {
    if (s.status != "ok") throw PreconditionError("write_run_cache: stage " + s.name + " is " + s.status);
    nlohmann::json files = nlohmann::json::array();
    for (const std::string& o : s.outputs) {
      const std::string h = output_hash(staging, o);
      if (h.empty())
        throw OutputError("write_run_cache: " + s.name + " reported " + o + ", which is not in " + staging.string());
      files.push_back({o, h});
    }
    stages.push_back({{"name", s.name},
                      {"key", s.key},
                      {"files", files},
                      {"report", {{"metrics", s.metrics}, {"warnings", s.warnings}, {"outputs", s.outputs}}}});
  }
  const fs::path dir = staging / kRunCacheDir;
  std::error_code ec;
  fs::create_directories(dir, ec);
  errno = 0;
  std::ofstream f(dir / "run.json");
  f << nlohmann::json{{"format", kCacheFormat}, {"psmesh", PSMESH_VERSION}, {"stages", stages}}.dump(1) << "\n";
  f.close();
  if (!f) throw OutputError("cannot write " + (dir / "run.json").string() + ": " + system_reason());
}

bool outputs_intact(const RunCache& cache, const CachedStage& stage) {
  for (const auto& [path, hash] : stage.files)
    if (output_hash(cache.folder, path) != hash) return false;
  return true;
}

void copy_outputs(const RunCache& cache, const CachedStage& stage, const fs::path& staging) {
  for (const auto& [path, hash] : stage.files) {
    const fs::path from = cache.folder / path, to = staging / path;
    std::error_code ec;
    fs::create_directories(to.parent_path(), ec);
    if (fs::is_directory(from, ec))
      fs::copy(from, to, fs::copy_options::recursive | fs::copy_options::overwrite_existing, ec);
    else
      fs::copy_file(from, to, fs::copy_options::overwrite_existing, ec);
    if (ec) throw OutputError("cannot copy " + from.string() + " to " + to.string() + ": " + ec.message());
  }
}

}  // namespace psm
