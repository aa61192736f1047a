#include "pipeline/cli/cli.h"

#include <CLI/CLI.hpp>
#include <iostream>

#include "pipeline/cli/batch.h"
#include "pipeline/cli/commands.h"
#include "pipeline/cli/slicer_module.h"
#include "pipeline/errors.h"
#include "pipeline/resources.h"
#include "pipeline/text.h"
#include "psmesh/version.h"
#include "stages/evaluate/evaluate_cases.h"
#include "stages/registry.h"

namespace psm::cli {
namespace {

const std::map<std::string, ProgressStyle> kProgressStyles{{"auto", ProgressStyle::Auto},
                                                           {"bar", ProgressStyle::Bar},
                                                           {"lines", ProgressStyle::Lines},
                                                           {"none", ProgressStyle::Quiet},
                                                           {"json", ProgressStyle::Json}};

//! Set when a command reports JSON events: main() then ends stdout with a "finished" or "failed" event.
bool g_json_events = false;
std::string g_output_dir;  //!< of the pipeline command, for the "finished" event

void json_final_event(int exit_code, const std::string& error) {
  if (!g_json_events) return;
  nlohmann::ordered_json e{{"event", exit_code == 0 ? "finished" : "failed"}, {"exit_code", exit_code}};
  if (!error.empty()) e["error"] = error;
  if (exit_code == 0 && !g_output_dir.empty()) e["output"] = g_output_dir;
  std::cout << e.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) << std::endl;
}

//! Options shared by run and the per-stage subcommands.
struct PipelineArgs {
  PipelineCommand command;
  std::string exam;
  std::vector<std::string> seed_files, config_files;
  std::string seed_frame = "LPS", organ, series, progress = "auto";
  bool quiet = false, json = false;
};

void add_pipeline_options(CLI::App& sub, PipelineArgs& a) {
  sub.add_option("exam", a.exam, "exam: NIfTI (.nii, .nii.gz), NRRD, MetaImage (.mha, .mhd) file or DICOM folder")
      ->required();
  sub.add_option("--seeds", a.seed_files,
                 "seed file(s): 3D Slicer Markups JSON (.mrk.json, LPS or RAS) or CSV (organ,x,y,z); one organ per "
                 "markups node, named by the node ('liver_seeds' -> liver)");
  sub.add_option("--seed", a.command.inputs.seed_args, "a seed point organ:x,y,z in mm (frame: --seed-frame)");
  sub.add_option("--seed-frame", a.seed_frame, "frame of --seed points and of CSV rows without a frame column")
      ->check(CLI::IsMember({"LPS", "RAS"}))
      ->capture_default_str();
  sub.add_option("--organ", a.organ, "organ name for all seeds (overrides the markups node names)");
  sub.add_option("--series", a.series, "DICOM SeriesInstanceUID when the folder holds several series");
  sub.add_option("-o,--output", a.command.output_dir, "output folder (replaced atomically on success)")->required();
  sub.add_option("--config", a.config_files, "JSON configuration file(s), applied in order before the overrides");
  sub.add_option("--set", a.command.overrides, "override a parameter: group.key=value (see psmesh params)");
  sub.add_option("--progress", a.progress,
                 "progress display: bar (terminal), lines, none, or json (one event object per line on stdout, for "
                 "build tools; see README)")
      ->check(CLI::IsMember({"auto", "bar", "lines", "none", "json"}))
      ->capture_default_str();
  sub.add_flag("--json", a.json, "same as --progress json");
  sub.add_flag("-q,--quiet", a.quiet, "no progress or informational output (errors still go to stderr)");
  sub.add_flag("--force", a.command.force,
               "run every stage again, even those whose inputs and parameters are unchanged since the last run into "
               "the output folder");
  sub.add_option_function<std::string>(
      "--max-memory", [&a](const std::string& v) { a.command.overrides.push_back("limits.max_memory_mb=" + v); },
      "memory budget in MiB: an exam estimated to need more is refused before its voxels are read, and a run "
      "using more is stopped (exit code 15); default 75 % of RAM (same as --limits.max_memory_mb)")
      ->type_name("MiB");
  sub.add_option_function<std::string>(
      "--timeout", [&a](const std::string& v) { a.command.overrides.push_back("limits.timeout_s=" + v); },
      "wall-time limit of the run in seconds: past it the run stops with exit code 16 and writes nothing (same as "
      "--limits.timeout_s)")
      ->type_name("S");
  sub.add_flag_callback(
      "--dump-iterations", [&a] { a.command.overrides.push_back("output.dump_iterations=true"); },
      "write every mesh after every segment iteration into segment/iterations/ (same as "
      "--output.dump_iterations true)");
  // Every parameter of every stage as --group.key VALUE, with its default, unit and range in the help text.
  Config defaults;
  for (auto& g : defaults.groups())
    for (auto& p : g.params) {
      const std::string key = g.name + "." + p.key;
      const auto v = p.get();
      const std::string def = v.is_string() ? v.get<std::string>() : v.dump();
      const std::string help = p.doc + " [default " + (def.empty() ? "\"\"" : def) +
                               (p.unit.empty() ? "" : " " + p.unit) + "; " + p.range_text() + "]";
      sub.add_option_function<std::string>(
             "--" + key, [&a, key](const std::string& value) { a.command.overrides.push_back(key + "=" + value); },
             help)
          ->group("Parameters (" + g.name + ": " + g.doc + ")")
          ->type_name(p.unit.empty() ? "VALUE" : p.unit);
    }
}

void finish_pipeline_args(PipelineArgs& a, const std::string& last_stage, int argc, char** argv) {
  auto& c = a.command;
  c.last_stage = last_stage;
  c.inputs.exam = a.exam;
  for (const auto& f : a.seed_files) c.inputs.seed_files.emplace_back(f);
  for (const auto& f : a.config_files) c.config_files.emplace_back(f);
  c.inputs.seed_arg_frame = a.seed_frame == "RAS" ? Frame::RAS : Frame::LPS;
  if (!a.organ.empty()) c.inputs.organ = a.organ;
  if (!a.series.empty()) c.overrides.insert(c.overrides.begin(), "ingest.series_uid=" + a.series);
  c.progress = a.json ? ProgressStyle::Json : a.quiet ? ProgressStyle::Quiet : kProgressStyles.at(a.progress);
  g_json_events = c.progress == ProgressStyle::Json;
  g_output_dir = c.output_dir.string();
  c.argv.assign(argv, argv + argc);
}

//! Runs CLI11 on `argv`, mapping parse results to exit codes; returns -1 when parsing succeeded.
int parse(CLI::App& app, int argc, char** argv) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "psmesh: usage error: " << e.what() << " (psmesh --help)\n";
    return static_cast<int>(ExitCode::Usage);
  }
  return -1;
}

//! Runs `body` (which returns the exit code of a run that threw nothing), printing a psm::Error (or any exception)
//! the one way every command does and returning its exit code.
template <class Body>
int guarded(Body&& body) {
  int code = 0;
  try {
    code = body();
  } catch (const Error& e) {
    std::cerr << "psmesh: error: " << e.what() << "\n";
    json_final_event(e.exit_code(), e.what());
    return e.exit_code();
  } catch (const std::bad_alloc&) {
    std::cerr << "psmesh: error: out of memory\n";
    json_final_event(static_cast<int>(ExitCode::Internal), "out of memory");
    return static_cast<int>(ExitCode::Internal);
  } catch (const std::exception& e) {
    std::cerr << "psmesh: internal error: " << e.what() << "\n";
    json_final_event(static_cast<int>(ExitCode::Internal), std::string("internal error: ") + e.what());
    return static_cast<int>(ExitCode::Internal);
  }
  json_final_event(code, code == 0 ? "" : exit_code_name(static_cast<ExitCode>(code)));
  return code;
}

//! 3D Slicer's calls: `psmesh --xml` (the module description) and `psmesh --slicer_exam F ...` (no subcommand).
int slicer_main(int argc, char** argv) {
  if (argc == 2 && std::string(argv[1]) == "--xml") {
    std::cout << slicer_module_xml();
    return 0;
  }
  CLI::App app{"psmesh as a 3D Slicer CLI module (psmesh --xml prints its description)"};
  SlicerArgs args;
  add_slicer_options(app, args);
  if (const int rc = parse(app, argc, argv); rc >= 0) return rc;
  args.argv.assign(argv, argv + argc);
  install_signal_handlers();
  return guarded([&] { return run_slicer_command(args); });
}

}  // namespace

int main(int argc, char** argv) {
  tune_allocator();
  if ((argc == 2 && std::string(argv[1]) == "--xml") || is_slicer_invocation(argc, argv))
    return slicer_main(argc, argv);
  CLI::App app{"psmesh " PSMESH_VERSION
               ": patient-specific organ meshes from CT/MR exams by inflating deformable spheres from seed points.\n"
               "World frame: LPS millimetres (DICOM patient coordinates). Exit codes: see README.md."};
  app.set_version_flag("--version", "psmesh " PSMESH_VERSION);
  app.require_subcommand(1);

  PipelineArgs run_args;
  auto* run = app.add_subcommand("run", "the whole pipeline: exam + seeds -> asset folder");
  add_pipeline_options(*run, run_args);

  std::vector<std::unique_ptr<PipelineArgs>> stage_args;
  std::vector<std::pair<CLI::App*, std::string>> stage_subs;
  for (const auto& stage : pipeline_stages()) {
    stage_args.push_back(std::make_unique<PipelineArgs>());
    auto* sub = app.add_subcommand(stage->name(), stage->summary() + " (runs the stages before it too)");
    add_pipeline_options(*sub, *stage_args.back());
    stage_subs.emplace_back(sub, stage->name());
  }

  PhantomOptions phantom;
  std::string phantom_out, phantom_progress = "auto";
  auto* ph = app.add_subcommand("phantom", "write the procedural CT phantom (exam, ground truth, seeds)");
  ph->add_option("-o,--output", phantom_out, "output folder")->required();
  ph->add_option("--size", phantom.size, "voxels i j k")->capture_default_str();
  ph->add_option("--spacing", phantom.spacing_mm, "voxel spacing i j k in mm")->capture_default_str();
  ph->add_option("--noise", phantom.noise_sigma_hu, "Gaussian noise sigma in HU")->capture_default_str();
  ph->add_option("--seed", phantom.seed, "noise random seed")->capture_default_str();
  ph->add_option("--progress", phantom_progress, "progress display")->check(CLI::IsMember({"auto", "lines", "none"}));

  std::string demo_out = "out/demo";
  auto* demo = app.add_subcommand("demo", "phantom into DIR/sample, then the whole pipeline into DIR/result");
  demo->add_option("-o,--output", demo_out, "output folder")->capture_default_str();

  std::string eval_test, eval_reference, eval_exam, eval_preview;
  EvaluateCasesOptions eval_cases;
  std::vector<std::string> eval_case_dirs, eval_config_files;
  std::string eval_methods, eval_organs, eval_progress = "auto";
  bool eval_no_plots = false;
  auto* evaluate = app.add_subcommand(
      "evaluate",
      "compare a mask with a reference mask: Dice, ASSD, SLIVER07 (JSON); or, with --cases, run psmesh, its ablations "
      "and the peer baselines on case folders and write results tables (CSV, Markdown) and plots");
  evaluate->add_option("test", eval_test, "segmentation mask (e.g. OUT/liver_mask.nii.gz)");
  evaluate->add_option("reference", eval_reference, "reference mask on the same grid");
  evaluate->add_option("--exam", eval_exam, "the exam, for --preview");
  evaluate->add_option("--preview", eval_preview, "write a PNG: test outlined green, reference red (needs --exam)");
  evaluate
      ->add_option("--cases", eval_case_dirs,
                   "case folders laid out as ../shared/data: image.nii.gz (or case.json's image, or "
                   "phantom.nii.gz), <organ>.nii.gz ground truth, <organ>_seeds.mrk.json")
      ->group("Case evaluation");
  evaluate
      ->add_option("-o,--output", eval_cases.output_dir,
                   "output folder of --cases (results.csv, results.md, "
                   "summary.csv, convergence.csv, plots/, runs/)")
      ->group("Case evaluation");
  evaluate
      ->add_option("--methods", eval_methods,
                   "comma-separated methods [default all: psmesh, psmesh_one_sphere, psmesh_no_guard, "
                   "psmesh_window, psmesh_percentile, psmesh_gradient, psmesh_gmm, region_growing, level_set, "
                   "graph_cut]")
      ->group("Case evaluation");
  evaluate
      ->add_option("--organs", eval_organs,
                   "comma-separated organs [default: every organ with ground truth and "
                   "seeds]")
      ->group("Case evaluation");
  evaluate->add_option("-j,--jobs", eval_cases.jobs, "jobs at once, each in its own process")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str()
      ->group("Case evaluation");
  evaluate->add_option("--config", eval_config_files, "JSON configuration file(s) for every method's pipeline")
      ->group("Case evaluation");
  evaluate->add_option("--set", eval_cases.overrides, "override a parameter group.key=value for every method")
      ->group("Case evaluation");
  evaluate
      ->add_option("--timeout", eval_cases.job_timeout_s,
                   "s; a job running longer is killed (a failed row); 0 = "
                   "none")
      ->check(CLI::Range(0.0, 1e7))
      ->capture_default_str()
      ->group("Case evaluation");
  evaluate->add_flag("--no-plots", eval_no_plots, "skip scripts/plot_evaluation.py (needs python3-matplotlib)")
      ->group("Case evaluation");
  evaluate->add_option("--progress", eval_progress, "one line per finished job: lines (auto), none, or json")
      ->check(CLI::IsMember({"auto", "lines", "none", "json"}))
      ->group("Case evaluation");

  BatchOptions batch;
  std::string batch_progress = "auto";
  auto* batch_cmd = app.add_subcommand(
      "batch",
      "many exams from a manifest (JSON, README), each as its own psmesh run, up to -j at once; continues "
      "past failures and writes batch_summary.csv/.md/.json; exit code 14 when any exam failed");
  batch_cmd->add_option("manifest", batch.manifest, "the manifest (psmesh_manifest_version 1)")->required();
  batch_cmd->add_option("-j,--jobs", batch.jobs, "exams running at once")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  batch_cmd->add_flag("--force", batch.force, "every exam runs every stage (psmesh run --force)");
  batch_cmd->add_option("--set", batch.extra_args, "an override group.key=value for every exam (after the manifest's)");
  batch_cmd->add_option("--progress", batch_progress, "the batch's own start/finish lines")
      ->check(CLI::IsMember({"auto", "lines", "none"}));

  bool params_json = false;
  auto* params = app.add_subcommand("params", "list every parameter with its default, unit and range");
  params->add_flag("--json", params_json, "as JSON");

  if (const int rc = parse(app, argc, argv); rc >= 0) return rc;

  install_signal_handlers();
  return guarded([&] {
    if (run->parsed()) {
      finish_pipeline_args(run_args, pipeline_stages().back()->name(), argc, argv);
      run_pipeline_command(run_args.command);
    } else if (ph->parsed()) {
      run_phantom_command(phantom, phantom_out, kProgressStyles.at(phantom_progress));
    } else if (demo->parsed()) {
      run_demo_command(demo_out, ProgressStyle::Auto);
    } else if (evaluate->parsed()) {
      if (!eval_case_dirs.empty()) {
        for (const auto& d : eval_case_dirs) eval_cases.cases.emplace_back(d);
        for (const auto& f : eval_config_files) eval_cases.config_files.emplace_back(f);
        if (!eval_methods.empty()) eval_cases.methods = split(eval_methods, ',');
        if (!eval_organs.empty()) eval_cases.organs = split(eval_organs, ',');
        eval_cases.plots = !eval_no_plots;
        eval_cases.progress = kProgressStyles.at(eval_progress);
        g_json_events = eval_cases.progress == ProgressStyle::Json;
        g_output_dir = eval_cases.output_dir.string();
        eval_cases.cancel = cancel_flag();
        const EvaluationResult r = run_evaluate_cases(eval_cases);
        if (eval_cases.progress != ProgressStyle::Quiet && eval_cases.progress != ProgressStyle::Json)
          std::cerr << "psmesh evaluate: " << r.rows.size() << " results, " << r.failed << " failed; wrote "
                    << r.results_markdown.string() << "\n";
        // Like psmesh batch: a failed job is a row of the tables, and the exit code tells a build script about it.
        return r.failed > 0 ? static_cast<int>(ExitCode::BatchIncomplete) : 0;
      }
      if (eval_test.empty() || eval_reference.empty())
        throw UsageError("evaluate: give TEST and REFERENCE masks, or --cases DIR... -o OUT (psmesh evaluate --help)");
      std::cout << run_evaluate_command(eval_test, eval_reference, eval_exam, eval_preview).dump(1) << "\n";
    } else if (batch_cmd->parsed()) {
      std::vector<std::string> sets;
      for (const auto& v : batch.extra_args) sets.insert(sets.end(), {"--set", v});
      batch.extra_args = sets;
      batch.progress = kProgressStyles.at(batch_progress);
      batch.psmesh_executable = std::filesystem::read_symlink("/proc/self/exe");
      return batch_exit_code(run_batch(batch));
    } else if (params->parsed()) {
      std::cout << describe_parameters(params_json);
    } else {
      for (std::size_t i = 0; i < stage_subs.size(); ++i)
        if (stage_subs[i].first->parsed()) {
          finish_pipeline_args(*stage_args[i], stage_subs[i].second, argc, argv);
          run_pipeline_command(stage_args[i]->command);
        }
    }
    return 0;
  });
}

}  // namespace psm::cli
