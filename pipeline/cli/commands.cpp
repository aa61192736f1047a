#include "pipeline/cli/commands.h"

#include <unistd.h>

#include <csignal>
#include <sstream>

#include "pipeline/errors.h"
#include "pipeline/report.h"
#include "pipeline/run_pipeline.h"
#include "pipeline/runner.h"
#include "pipeline/staged_output.h"
#include "export/preview.h"
#include "stages/evaluate/metrics.h"
#include "stages/ingest/read_exam.h"
#include "stages/registry.h"

namespace psm::cli {
namespace {

std::atomic<bool> g_cancel{false};

extern "C" void on_signal(int sig) {
  g_cancel.store(true);
  std::signal(sig, SIG_DFL);  // a second signal ends the process at once
}

std::string default_text(const Param& p) {
  const auto v = p.get();
  return v.is_string() ? v.get<std::string>() : v.dump();
}

}  // namespace

const std::atomic<bool>* cancel_flag() { return &g_cancel; }

void install_signal_handlers() {
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
}

PipelineOutcome run_pipeline_command(const PipelineCommand& command, Console& console) {
  PipelineRequest request;
  request.last_stage = command.last_stage;
  request.inputs = command.inputs;
  request.output_dir = command.output_dir;
  request.config_files = command.config_files;
  request.overrides = command.overrides;
  request.force = command.force;
  request.command = {{"argv", command.argv},
                     {"seed_args", command.inputs.seed_args},
                     {"seed_arg_frame", command.inputs.seed_arg_frame == Frame::RAS ? "RAS" : "LPS"}};
  // A stage stuck in one long call past --timeout: the staging folder is gone already; end the process with the
  // documented code. Other threads are still running: write(2) and _exit, no stdio or destructors.
  request.hard_timeout = [](const std::string& why) {
    const std::string line = "psmesh: error: " + why + " (the stage did not stop in time; the process was ended)\n";
    [[maybe_unused]] const auto n = ::write(2, line.data(), line.size());
    ::_exit(static_cast<int>(ExitCode::Timeout));
  };
  PipelineOutcome outcome = run_pipeline(request, console, cancel_flag());
  if (!outcome.up_to_date) {
    std::ostringstream s;
    s.precision(2);
    s << std::fixed << "wrote " << outcome.output_dir.string() << " in " << outcome.run.wall_s << " s (peak memory "
      << outcome.run.peak_rss_mb << " MiB";
    if (outcome.stages_restored > 0) s << "; " << outcome.stages_restored << " stages restored from the last run";
    s << ")";
    console.info(s.str());
  }
  return outcome;
}

void run_pipeline_command(const PipelineCommand& command) {
  Console console(command.progress, command.progress == ProgressStyle::Json ? stdout : stderr);
  run_pipeline_command(command, console);
}

void run_phantom_command(const PhantomOptions& options, const std::filesystem::path& output_dir,
                         ProgressStyle progress) {
  Console console(progress);
  StagedOutput out(output_dir);
  console.info("building the phantom ...");
  const Phantom phantom = make_phantom(options);
  write_phantom(phantom, out.staging_dir());
  RunReport run;
  run.status = "ok";
  nlohmann::json cmd = {{"argv", {"psmesh", "phantom"}},
                        {"phantom", {{"size", options.size},
                                     {"spacing_mm", options.spacing_mm},
                                     {"noise_sigma_hu", options.noise_sigma_hu},
                                     {"seed", options.seed},
                                     {"supersampling", options.supersampling}}}};
  write_json(make_report(run, Config{}, {}, cmd), out.staging_dir() / "report.json");
  out.commit();
  console.info("wrote the phantom sample to " + out.final_dir().string());
}

void run_demo_command(const std::filesystem::path& output_dir, ProgressStyle progress) {
  const auto sample = output_dir / "sample";
  run_phantom_command(PhantomOptions{}, sample, progress);
  PipelineCommand c;
  c.last_stage = pipeline_stages().back()->name();
  c.inputs.exam = sample / "phantom.nii.gz";
  c.inputs.seed_files = {sample / "liver_seeds.mrk.json"};
  c.output_dir = output_dir / "result";
  c.progress = progress;
  c.argv = {"psmesh", "demo", output_dir.string()};
  run_pipeline_command(c);
}

std::string describe_parameters(bool as_json) {
  Config config;
  if (as_json) {
    nlohmann::json out = nlohmann::json::array();
    for (auto& g : config.groups())
      for (auto& p : g.params)
        out.push_back({{"key", g.name + "." + p.key},
                       {"default", p.get()},
                       {"unit", p.unit},
                       {"allowed", p.range_text()},
                       {"doc", p.doc}});
    return out.dump(2) + "\n";
  }
  std::ostringstream s;
  for (auto& g : config.groups()) {
    s << g.name << ": " << g.doc << "\n";
    for (auto& p : g.params)
      s << "  " << g.name << "." << p.key << " = " << default_text(p) << (p.unit.empty() ? "" : " " + p.unit)
        << "  (" << p.range_text() << ")\n      " << p.doc << "\n";
  }
  return s.str();
}

nlohmann::json run_evaluate_command(const std::filesystem::path& test_mask, const std::filesystem::path& reference_mask,
                                    const std::filesystem::path& exam, const std::filesystem::path& preview_png) {
  const Mask test = read_mask(test_mask);
  const Mask reference = read_mask(reference_mask);
  const SegmentationMetrics m = compare_masks(test, reference);
  if (!exam.empty() && !preview_png.empty()) {
    const Exam e = read_exam(exam, IngestOptions{});
    Vec3 c{0, 0, 0};
    std::int64_t n = 0;
    for (std::int64_t k = 0; k < reference.grid.size[2]; ++k)
      for (std::int64_t j = 0; j < reference.grid.size[1]; ++j)
        for (std::int64_t i = 0; i < reference.grid.size[0]; ++i)
          if ((reference.at(i, j, k) != 0) != (test.at(i, j, k) != 0)) c = c + Vec3{double(i), double(j), double(k)}, ++n;
    const Vec3 centre = reference.grid.index_to_lps(n ? (1.0 / double(n)) * c : 0.5 * Vec3{double(reference.grid.size[0]),
                                                    double(reference.grid.size[1]), double(reference.grid.size[2])});
    PreviewOptions view;
    view.auto_window = e.info.modality != Modality::CT;
    write_png(render_preview(e.image, {}, centre, view, {{&test, {0, 255, 0}}, {&reference, {255, 0, 0}}}), preview_png);
  }
  const Sliver07Scores s = sliver07_scores(m);
  return {{"test", test_mask.string()},
          {"reference", reference_mask.string()},
          {"dice", m.dice},
          {"jaccard", m.jaccard},
          {"voe_percent", m.voe_percent},
          {"rvd_percent", m.rvd_percent},
          {"assd_mm", m.assd_mm},
          {"rmssd_mm", m.rmssd_mm},
          {"max_sd_mm", m.max_sd_mm},
          {"volume_test_ml", m.volume_test_ml},
          {"volume_reference_ml", m.volume_reference_ml},
          {"sliver07_scores", {{"voe", s.voe}, {"rvd", s.rvd}, {"assd", s.assd}, {"rmssd", s.rmssd},
                               {"max_sd", s.max_sd}, {"total", s.total}}}};
}

}  // namespace psm::cli
