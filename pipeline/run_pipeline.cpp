#include "pipeline/run_pipeline.h"

#include <sstream>

#include "export/qa_report.h"
#include "pipeline/errors.h"
#include "pipeline/limits.h"
#include "pipeline/report.h"
#include "pipeline/run_cache.h"
#include "pipeline/stage_state.h"
#include "pipeline/staged_output.h"
#include "stages/registry.h"

namespace psm {
namespace fs = std::filesystem;
namespace {

//! True when the last run's cache covers exactly these stages with these keys and every output file is intact.
bool up_to_date(const std::optional<RunCache>& cache, const std::vector<const Stage*>& stages,
                const std::vector<std::string>& keys) {
  if (!cache || cache->stages.size() != stages.size()) return false;
  for (std::size_t i = 0; i < stages.size(); ++i) {
    const CachedStage& c = cache->stages[i];
    if (c.name != stages[i]->name() || c.key != keys[i] || !outputs_intact(*cache, c)) return false;
  }
  return true;
}

}  // namespace

PipelineOutcome run_pipeline(const PipelineRequest& request, Console& console, const std::atomic<bool>* cancel) {
  PipelineData data;
  data.config = request.config;
  for (const auto& f : request.config_files) load_config_file(data.config, f);
  for (const auto& o : request.overrides) apply_override(data.config, o);
  data.inputs = request.inputs;

  const auto owned = stages_up_to(request.last_stage.empty() ? pipeline_stages().back()->name() : request.last_stage);
  std::vector<const Stage*> stages;
  std::vector<std::string> names;
  for (const auto& s : owned) stages.push_back(s.get()), names.push_back(s->name());

  // Inputs are hashed before the run: the keys of the incremental run and the export stage (glTF, asset.json) use
  // them. A missing or unreadable exam is left to the ingest stage, which names the problem with its own exit code.
  std::vector<InputRecord> inputs;
  bool hashed = true;
  try {
    inputs.push_back(describe_input("exam", data.inputs.exam));
    data.inputs.exam_sha256 = inputs.back().sha256;
    for (const auto& f : data.inputs.seed_files) inputs.push_back(describe_input("seeds", f));
  } catch (const std::exception&) {
    hashed = false;
  }
  const std::vector<std::string> keys =
      hashed ? stage_keys(data.config, data.inputs, inputs, names) : std::vector<std::string>(names.size());

  PipelineOutcome outcome;
  const std::optional<RunCache> cache = (hashed && !request.force) ? read_run_cache(request.output_dir) : std::nullopt;
  if (hashed && up_to_date(cache, stages, keys)) {
    outcome.up_to_date = true;
    outcome.output_dir = request.output_dir;
    outcome.run.status = "ok";
    outcome.stages_restored = static_cast<int>(stages.size());
    console.info(request.output_dir.string() +
                 " is up to date: exam, seeds, parameters and psmesh are unchanged and every output file is intact "
                 "(--force runs again)");
    return outcome;
  }

  StagedOutput out(request.output_dir);  // fails early when the folder is not writable
  const fs::path staging = out.staging_dir();
  std::function<void(const std::string&)> hard_stop;
  if (request.hard_timeout)
    hard_stop = [&staging, &request](const std::string& why) {
      std::error_code ec;
      fs::remove_all(staging, ec);
      request.hard_timeout(why);
    };
  RunWatchdog watchdog(data.config.limits, cancel, hard_stop);
  StageHooks hooks;
  hooks.restore = [&](std::size_t i, StageReport& sr) {
    watchdog.set_stage(names[i]);
    // Once preprocess ran, the work volume's real size replaces the estimate made from the exam's header.
    if (data.exam && data.work_volume && names[i] != "tetrahedralize" && names[i] != "export")
      check_memory_estimate(estimate_run_memory(data.exam->image.grid, 4, data.work_volume->grid.voxel_count(),
                                                mask_grid_max_voxels(data.config.assemble)),
                            data.config.limits, "the " + names[i] + " stage of " + data.inputs.exam.string());
    sr.key = keys[i];
    const StageCaching caching = stage_caching(names[i]);
    if (!cache || caching == StageCaching::RunAgain || i >= cache->stages.size()) return false;
    const CachedStage& c = cache->stages[i];
    if (c.name != names[i] || c.key != keys[i]) return false;
    if (!outputs_intact(*cache, c)) {
      console.info(names[i] + ": an output file of the last run changed or is missing; running it again");
      return false;
    }
    if (caching == StageCaching::StateAndFiles) {
      const StageStateLoad load = read_stage_state(data, names[i], stage_state_file(cache->folder, names[i]), keys[i]);
      if (!load.loaded) {
        console.info(names[i] + ": the saved result of the last run is unusable (" + load.why + "); running it again");
        return false;
      }
      std::error_code ec;
      fs::create_directories(stage_state_file(staging, names[i]).parent_path(), ec);
      fs::copy_file(stage_state_file(cache->folder, names[i]), stage_state_file(staging, names[i]),
                    fs::copy_options::overwrite_existing, ec);
      if (ec) throw OutputError("cannot copy the saved result of " + names[i] + " into " + staging.string());
    }
    copy_outputs(*cache, c, staging);
    sr.metrics = c.report.value("metrics", nlohmann::json::object());
    sr.warnings = c.report.value("warnings", std::vector<std::string>{});
    sr.outputs = c.report.value("outputs", std::vector<std::string>{});
    ++outcome.stages_restored;
    return true;
  };
  hooks.ran = [&](std::size_t i, const StageReport&) {
    if (!hashed || stage_caching(names[i]) != StageCaching::StateAndFiles) return;
    const fs::path file = stage_state_file(staging, names[i]);
    std::error_code ec;
    fs::create_directories(file.parent_path(), ec);
    if (ec) throw OutputError("cannot create " + file.parent_path().string() + ": " + ec.message());
    write_stage_state(data, names[i], file, keys[i]);
  };
  try {
    run_stages(stages, data, staging, console, watchdog.stop_flag(), outcome.run, hooks);
  } catch (const Cancelled&) {
    watchdog.throw_reason();  // a limit, not the caller, stopped the run
    throw;
  }

  if (!hashed) inputs.push_back(describe_input("exam", data.inputs.exam));  // throws the reason
  for (const auto& f : request.config_files) inputs.push_back(describe_input("config", f));
  // The page a person checks the result on (no clock time in it: same inputs, same bytes). A failure to draw it costs
  // the page, not the asset: it becomes a warning.
  try {
    write_qa_report(data, outcome.run, {}, staging / "qa_report.html");
  } catch (const std::exception& e) {
    outcome.run.warnings.push_back(std::string("qa report: not written: ") + e.what());
    console.warning(outcome.run.warnings.back());
  }
  write_run_cache(staging, outcome.run);
  write_json(make_report(outcome.run, data.config, inputs, request.command), staging / "report.json");
  out.commit();
  outcome.output_dir = out.final_dir();
  return outcome;
}

}  // namespace psm
