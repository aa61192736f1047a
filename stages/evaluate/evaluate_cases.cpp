#include "stages/evaluate/evaluate_cases.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include "export/atomic_file.h"
#include "pipeline/errors.h"
#include "pipeline/parallel.h"
#include "pipeline/text.h"
#include "stages/evaluate/metrics.h"
#include "stages/ingest/read_exam.h"

extern char** environ;

namespace psm {
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
namespace {

bool ends_with(const std::string& s, const std::string& tail) {
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

struct Job {
  const EvaluationCase* c = nullptr;
  const CaseOrgan* organ = nullptr;
  const EvaluationMethod* method = nullptr;
  fs::path organ_dir;  //!< OUT/runs/<case>/<organ>
  fs::path result_file() const { return organ_dir / (method->name + "_result.json"); }
  fs::path mask_file() const { return organ_dir / (method->name + "_mask.nii.gz"); }
  fs::path log_file() const { return organ_dir / (method->name + ".log"); }
};

double peak_rss_mb_self() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // KiB on Linux
}

std::string one_line(std::string s) {
  for (char& c : s)
    if (c == '\n' || c == '\r') c = ' ';
  return s;
}

nlohmann::json metrics_json(const SegmentationMetrics& m) {
  return {{"dice", m.dice},
          {"jaccard", m.jaccard},
          {"voe_percent", m.voe_percent},
          {"rvd_percent", m.rvd_percent},
          {"assd_mm", m.assd_mm},
          {"rmssd_mm", m.rmssd_mm},
          {"max_sd_mm", m.max_sd_mm},
          {"volume_test_ml", m.volume_test_ml},
          {"volume_reference_ml", m.volume_reference_ml},
          {"test_voxels", m.test_voxels},
          {"reference_voxels", m.reference_voxels}};
}

//! JSON numbers cannot be inf or NaN: such values travel as strings.
nlohmann::json num(double v) {
  if (std::isfinite(v)) return v;
  return std::isnan(v) ? "nan" : (v > 0 ? "inf" : "-inf");
}
double get_num(const nlohmann::json& j, const char* key) {
  if (!j.contains(key)) return std::nan("");
  const auto& v = j[key];
  if (v.is_number()) return v.get<double>();
  if (v.is_string()) return std::strtod(v.get<std::string>().c_str(), nullptr);
  return std::nan("");
}

//! The child's whole life: run the method, compare, write mask and result. Returns the exit code.
int run_job_in_child(const Job& job, const EvaluateCasesOptions& options) {
  const auto t0 = Clock::now();
  nlohmann::json r = {{"status", "failed"}};
  try {
    MethodJob mj;
    mj.case_name = job.c->name;
    mj.exam = job.c->exam;
    mj.organ = job.organ->organ;
    mj.seeds_file = job.organ->seeds_file;
    mj.run_dir = job.organ_dir / job.method->name;
    mj.config_files = options.config_files;
    mj.overrides = options.overrides;
    mj.cancel = options.cancel;
    const MethodOutput out = job.method->run(mj);
    r["peak_rss_mb"] = peak_rss_mb_self();  // the method's own peak, before the metrics' buffers
    r["wall_s"] = out.wall_s;
    r["modality"] = out.modality;
    write_mask(out.mask, job.mask_file());
    const Mask reference = read_mask(job.organ->reference_mask);
    const SegmentationMetrics m = compare_masks(out.mask, reference);
    nlohmann::json mj_metrics = metrics_json(m);
    for (auto& [k, v] : mj_metrics.items())
      if (v.is_number_float()) v = num(v.get<double>());
    r["metrics"] = mj_metrics;
    if (out.segment_mask) {
      const SegmentationMetrics s = compare_masks(*out.segment_mask, reference);
      r["segment_mask"] = {{"dice", num(s.dice)}, {"assd_mm", num(s.assd_mm)}};
    }
    r["iterations"] = out.iterations;
    nlohmann::json h = nlohmann::json::array();
    for (const auto& it : out.history)
      h.push_back({{"iteration", it.value("iteration", 0)},
                   {"mean_displacement_mm", it.value("mean_displacement_mm", 0.0)},
                   {"p99_displacement_mm", it.value("p99_displacement_mm", 0.0)},
                   {"max_displacement_mm", it.value("max_displacement_mm", 0.0)}});
    r["history"] = h;
    r["status"] = "ok";
  } catch (const std::exception& e) {
    r["error"] = one_line(e.what());
  } catch (...) {
    r["error"] = "unknown exception";
  }
  if (!r.contains("wall_s")) r["wall_s"] = std::chrono::duration<double>(Clock::now() - t0).count();
  if (!r.contains("peak_rss_mb")) r["peak_rss_mb"] = peak_rss_mb_self();
  try {
    write_file_atomically(r.dump(1) + "\n", job.result_file());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "evaluate: %s\n", e.what());
    return 2;
  }
  return 0;
}

//! The last non-empty line of a log file (for the error of a job that died), at most 200 characters.
std::string last_log_line(const fs::path& log) {
  std::ifstream in(log);
  std::string line, last;
  while (std::getline(in, line))
    if (!trim(line).empty()) last = trim(line);
  if (last.size() > 200) last = last.substr(0, 197) + "...";
  return last;
}

EvaluationRow row_of(const Job& job, const fs::path& output_dir, int wait_status, bool timed_out, double wall_s,
                     double child_rss_mb, const EvaluateCasesOptions& options,
                     std::vector<ConvergencePoint>& convergence) {
  EvaluationRow row;
  row.case_name = job.c->name;
  row.organ = job.organ->organ;
  row.method = job.method->name;
  row.wall_s = wall_s;
  row.peak_rss_mb = child_rss_mb;
  const std::string log_note = " (log: " + fs::relative(job.log_file(), output_dir).string() + ")";
  if (timed_out) {
    char t[96];
    std::snprintf(t, sizeof t, "timed out after %.0f s (job_timeout_s)", options.job_timeout_s);
    row.error = t;
    const std::string last = last_log_line(job.log_file());
    if (!last.empty()) row.error += "; last log line: " + last;
    row.error += log_note;
    return row;
  }
  if (WIFSIGNALED(wait_status)) {
    const int sig = WTERMSIG(wait_status);
    row.error = "killed by signal " + std::to_string(sig) + " (" + strsignal(sig) + ")";
    const std::string last = last_log_line(job.log_file());
    if (!last.empty()) row.error += ": " + last;
    row.error += log_note;
    return row;
  }
  std::ifstream in(job.result_file());
  const nlohmann::json r = in ? nlohmann::json::parse(in, nullptr, false) : nlohmann::json();
  if (!in || r.is_discarded() || !r.is_object()) {
    row.error = "the job exited with code " + std::to_string(WIFEXITED(wait_status) ? WEXITSTATUS(wait_status) : -1) +
                " without a result";
    const std::string last = last_log_line(job.log_file());
    if (!last.empty()) row.error += ": " + last;
    row.error += log_note;
    return row;
  }
  row.modality = r.value("modality", std::string("unknown"));
  row.wall_s = r.value("wall_s", wall_s);
  row.peak_rss_mb = r.value("peak_rss_mb", child_rss_mb);
  if (r.value("status", std::string()) != "ok") {
    row.error = r.value("error", std::string("failed without a message"));
    return row;
  }
  const nlohmann::json m = r.value("metrics", nlohmann::json::object());
  if (!m.is_object()) {
    row.error = "the job's result file has no metrics object" + log_note;
    return row;
  }
  SegmentationMetrics& s = row.metrics;
  s.dice = get_num(m, "dice"), s.jaccard = get_num(m, "jaccard"), s.voe_percent = get_num(m, "voe_percent");
  s.rvd_percent = get_num(m, "rvd_percent"), s.assd_mm = get_num(m, "assd_mm"), s.rmssd_mm = get_num(m, "rmssd_mm");
  s.max_sd_mm = get_num(m, "max_sd_mm"), s.volume_test_ml = get_num(m, "volume_test_ml");
  s.volume_reference_ml = get_num(m, "volume_reference_ml");
  s.test_voxels = m.value("test_voxels", std::int64_t{0}),
  s.reference_voxels = m.value("reference_voxels", std::int64_t{0});
  row.scores = sliver07_scores(s);
  if (r.contains("segment_mask")) {
    row.has_segment_mask = true;
    row.segment_mask_dice = get_num(r["segment_mask"], "dice");
    row.segment_mask_assd_mm = get_num(r["segment_mask"], "assd_mm");
  }
  row.iterations = r.value("iterations", 0);
  row.mask_file = fs::relative(job.mask_file(), output_dir).string();
  row.status = "ok";
  for (const auto& it : r.value("history", nlohmann::json::array()))
    convergence.push_back({row.case_name, row.organ, row.method, it.value("iteration", 0),
                           it.value("mean_displacement_mm", 0.0), it.value("p99_displacement_mm", 0.0),
                           it.value("max_displacement_mm", 0.0)});
  return row;
}

//! Threads of this process that may hold a lock at a fork: all but the worker pool's parked ones (pipeline/parallel.h).
int thread_count() {
  std::error_code ec;
  int n = 0;
  for (auto it = fs::directory_iterator("/proc/self/task", ec); !ec && it != fs::directory_iterator(); ++it) ++n;
  return n - idle_pool_threads();
}

void report_job(const EvaluateCasesOptions& options, std::size_t done, std::size_t total, const EvaluationRow& row) {
  if (options.progress == ProgressStyle::Quiet) return;
  if (options.progress == ProgressStyle::Json) {
    nlohmann::json e = {{"event", "job_finished"}, {"index", done},       {"count", total},
                        {"case", row.case_name},   {"organ", row.organ},  {"method", row.method},
                        {"status", row.status},    {"wall_s", row.wall_s}};
    if (row.status == "ok")
      e["dice"] = num(row.metrics.dice), e["assd_mm"] = num(row.metrics.assd_mm);
    else
      e["error"] = row.error;
    std::cout << e.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) << std::endl;
    return;
  }
  char head[64];
  std::snprintf(head, sizeof head, "[%zu/%zu] ", done, total);
  std::string text = head + row.case_name + " " + row.organ + " " + row.method + ": ";
  char tail[160];
  if (row.status == "ok")
    std::snprintf(tail, sizeof tail, "Dice %.3f, ASSD %.2f mm in %.1f s, %.0f MiB", row.metrics.dice,
                  row.metrics.assd_mm, row.wall_s, row.peak_rss_mb);
  else
    std::snprintf(tail, sizeof tail, "FAILED after %.1f s: ", row.wall_s);
  std::cerr << text << tail << (row.status == "ok" ? "" : row.error) << std::endl;
}

//! Runs the jobs, at most options.jobs children at once; rows in job order.
std::vector<EvaluationRow> run_jobs(const std::vector<Job>& jobs, const EvaluateCasesOptions& options,
                                    std::vector<ConvergencePoint>& convergence) {
  struct Running {
    std::size_t job;
    Clock::time_point start;
  };
  std::vector<EvaluationRow> rows(jobs.size());
  std::vector<std::vector<ConvergencePoint>> curves(jobs.size());
  std::map<pid_t, Running> running;
  std::size_t next = 0, done = 0;
  std::vector<char> finished(jobs.size(), 0);
  // results.csv is rewritten after every job, so an evaluation that is cancelled or killed leaves its rows so far.
  auto finish = [&](std::size_t j) {
    finished[j] = 1;
    report_job(options, ++done, jobs.size(), rows[j]);
    std::vector<EvaluationRow> so_far;
    for (std::size_t k = 0; k < jobs.size(); ++k)
      if (finished[k]) so_far.push_back(rows[k]);
    write_file_atomically(results_csv(so_far), options.output_dir / "results.csv");
  };
  bool warned_threads = false;
  auto kill_all = [&] {
    for (const auto& [pid, r] : running) kill(pid, SIGKILL);
    for (const auto& [pid, r] : running) waitpid(pid, nullptr, 0);
    running.clear();
  };
  // Whatever leaves this function (an exception included) takes its children with it.
  struct KillGuard {
    std::function<void()> f;
    ~KillGuard() { f(); }
  } guard{kill_all};
  // With SIGCHLD ignored (inheritable across exec) children are reaped by the kernel and wait4 could not see them.
  std::signal(SIGCHLD, SIG_DFL);
  const pid_t parent = getpid();
  while (done < jobs.size()) {
    if (options.cancel && options.cancel->load()) {
      kill_all();
      throw Cancelled("evaluate: cancelled after " + std::to_string(done) + " of " + std::to_string(jobs.size()) +
                      " jobs");
    }
    while (next < jobs.size() && static_cast<int>(running.size()) < options.jobs) {
      const Job& job = jobs[next];
      std::error_code ec;
      fs::create_directories(job.organ_dir, ec);
      if (ec) throw OutputError("evaluate: cannot create " + job.organ_dir.string() + ": " + ec.message());
      fs::remove(job.result_file(), ec);
      fs::remove(job.mask_file(), ec);
      if (!warned_threads && thread_count() > 1 && options.progress != ProgressStyle::Quiet) {
        std::cerr << "evaluate: warning: forking jobs from a process with " << thread_count()
                  << " threads; a job inheriting a held lock may hang"
                  << (options.job_timeout_s > 0 ? " (job_timeout_s ends it)" : " (set --timeout to end it)")
                  << std::endl;
        warned_threads = true;
      }
      std::cout.flush();
      std::cerr.flush();
      std::fflush(nullptr);
      const pid_t pid = fork();
      if (pid < 0) throw OutputError(std::string("evaluate: fork failed: ") + std::strerror(errno));
      if (pid == 0) {
        // A job never outlives the evaluation: killed with it (even by SIGKILL or the OOM killer).
        prctl(PR_SET_PDEATHSIG, SIGKILL);
        if (getppid() != parent) _exit(1);
        // A crash is the job's own: no inherited handler (a test harness', the CLI's) may catch it.
        for (int sig : {SIGSEGV, SIGABRT, SIGBUS, SIGFPE, SIGILL}) std::signal(sig, SIG_DFL);
        const int fd = open(job.log_file().c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
        if (fd >= 0) dup2(fd, 1), dup2(fd, 2);
        const int devnull = open("/dev/null", O_RDONLY);
        if (devnull >= 0) dup2(devnull, 0);
        int code = 3;
        try {
          code = run_job_in_child(job, options);
        } catch (...) {
        }
        std::cout.flush();
        std::cerr.flush();
        std::fflush(nullptr);
        _exit(code);
      }
      running[pid] = {next, Clock::now()};
      ++next;
    }
    int status = 0;
    rusage usage{};
    bool reaped = false;
    for (auto it = running.begin(); it != running.end();) {  // only our own children, never another caller's
      const pid_t pid = wait4(it->first, &status, WNOHANG, &usage);
      if (pid == 0 || (pid < 0 && errno == EINTR)) {
        ++it;
        continue;
      }
      if (pid < 0)
        throw InternalError("evaluate: wait4 on job " + std::to_string(it->first) + ": " + std::strerror(errno));
      const Running r = it->second;
      it = running.erase(it);
      const double wall = std::chrono::duration<double>(Clock::now() - r.start).count();
      rows[r.job] = row_of(jobs[r.job], options.output_dir, status, false, wall,
                           static_cast<double>(usage.ru_maxrss) / 1024.0, options, curves[r.job]);
      finish(r.job);
      reaped = true;
    }
    if (reaped) continue;
    if (options.job_timeout_s > 0)
      for (auto it = running.begin(); it != running.end();) {
        const double wall = std::chrono::duration<double>(Clock::now() - it->second.start).count();
        if (wall <= options.job_timeout_s) {
          ++it;
          continue;
        }
        kill(it->first, SIGKILL);
        while (wait4(it->first, &status, 0, &usage) < 0 && errno == EINTR) {
        }
        const std::size_t j = it->second.job;
        rows[j] = row_of(jobs[j], options.output_dir, status, true, wall, static_cast<double>(usage.ru_maxrss) / 1024.0,
                         options, curves[j]);
        finish(j);
        it = running.erase(it);
      }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  for (auto& c : curves) convergence.insert(convergence.end(), c.begin(), c.end());
  return rows;
}

fs::path find_plot_script(const EvaluateCasesOptions& options) {
  if (!options.plot_script.empty()) return options.plot_script;
  if (const char* env = std::getenv("PSMESH_PLOT_SCRIPT"); env && *env) return env;
  std::error_code ec;
  const fs::path exe_dir = fs::read_symlink("/proc/self/exe", ec).parent_path();
  std::vector<fs::path> tried;
  for (const fs::path& p : {exe_dir / "scripts", exe_dir.parent_path() / "scripts",
                            exe_dir.parent_path() / "share" / "psmesh" / "scripts"}) {
    tried.push_back(p / "plot_evaluation.py");
    if (fs::is_regular_file(tried.back(), ec)) return tried.back();
  }
  std::string list;
  for (const auto& t : tried) list += (list.empty() ? "" : ", ") + t.string();
  throw OutputError("evaluate: cannot find the plot script plot_evaluation.py (tried " + list +
                    "); set PSMESH_PLOT_SCRIPT or EvaluateCasesOptions::plot_script");
}

std::vector<fs::path> run_plots(const EvaluateCasesOptions& options) {
  const fs::path script = find_plot_script(options);
  const fs::path plots = options.output_dir / "plots";
  fs::create_directories(plots);
  const fs::path log = plots / "plot_evaluation.log";
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  const std::string py = options.python.string(), sc = script.string(), out = options.output_dir.string();
  std::vector<char*> argv = {const_cast<char*>(py.c_str()), const_cast<char*>(sc.c_str()),
                             const_cast<char*>(out.c_str()), nullptr};
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, py.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0)
    throw OutputError("evaluate: cannot run " + py + " for the plots (" + std::strerror(rc) +
                      "); install the Debian packages python3 and python3-matplotlib");
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (WIFSIGNALED(status))
    throw OutputError("evaluate: " + script.string() + " was killed by signal " + std::to_string(WTERMSIG(status)) +
                      " (log: " + log.string() + ")");
  const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (code == 3)
    throw OutputError("evaluate: the plots need matplotlib, which " + py +
                      " cannot import: install the Debian package python3-matplotlib (apt-get install "
                      "python3-matplotlib); the tables are written");
  if (code != 0)
    throw OutputError("evaluate: " + sc + " failed (exit " + std::to_string(code) + "): " + last_log_line(log) +
                      " (log: " + log.string() + ")");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(plots))
    if (e.path().extension() == ".png") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  return files;
}

}  // namespace

EvaluationCase discover_case(const fs::path& folder) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) throw InputNotFound("evaluate: case folder " + folder.string() + " not found");
  EvaluationCase c;
  c.folder = folder;
  c.name = fs::absolute(folder).lexically_normal().filename().string();
  if (c.name.empty()) c.name = fs::absolute(folder).lexically_normal().parent_path().filename().string();
  std::vector<fs::path> tried;
  if (fs::is_regular_file(folder / "case.json", ec)) {
    std::ifstream in(folder / "case.json");
    const nlohmann::json doc = nlohmann::json::parse(in, nullptr, false);
    if (doc.is_discarded()) throw IoError("evaluate: " + (folder / "case.json").string() + " is not JSON");
    if (doc.contains("image") && doc["image"].is_string()) tried.push_back(folder / doc["image"].get<std::string>());
  }
  tried.push_back(folder / "image.nii.gz");
  tried.push_back(folder / "phantom.nii.gz");
  for (const fs::path& t : tried)
    if (fs::exists(t, ec)) {
      c.exam = t;
      break;
    }
  if (c.exam.empty()) {
    std::string list;
    for (const auto& t : tried) list += (list.empty() ? "" : ", ") + t.filename().string();
    throw InputNotFound("evaluate: no exam in case folder " + folder.string() + " (looked for " + list + ")");
  }
  for (const auto& e : fs::directory_iterator(folder)) {
    const std::string name = e.path().filename().string();
    if (!ends_with(name, "_seeds.mrk.json")) continue;
    const std::string organ = name.substr(0, name.size() - std::string("_seeds.mrk.json").size());
    const fs::path reference = folder / (organ + ".nii.gz");
    if (organ.empty() || !fs::is_regular_file(reference, ec) || reference == c.exam) continue;
    c.organs.push_back({organ, reference, e.path()});
  }
  std::sort(c.organs.begin(), c.organs.end(), [](const CaseOrgan& a, const CaseOrgan& b) { return a.organ < b.organ; });
  if (c.organs.empty())
    throw InputNotFound("evaluate: case folder " + folder.string() +
                        " has no organ with both <organ>.nii.gz and <organ>_seeds.mrk.json");
  return c;
}

EvaluationResult run_evaluate_cases(const EvaluateCasesOptions& options) {
  if (options.cases.empty()) throw UsageError("evaluate: no case folder given (--cases DIR...)");
  if (options.jobs < 1) throw UsageError("evaluate: jobs must be >= 1, got " + std::to_string(options.jobs));
  if (options.output_dir.empty()) throw UsageError("evaluate: no output folder given (-o DIR)");
  if (options.job_timeout_s < 0 || !std::isfinite(options.job_timeout_s))
    throw UsageError("evaluate: job_timeout_s must be >= 0");
  std::vector<EvaluationMethod> available = evaluation_methods();
  available.insert(available.end(), options.extra_methods.begin(), options.extra_methods.end());
  // Empty = the built-in methods; names may also pick options.extra_methods.
  const std::vector<EvaluationMethod> methods =
      options.methods.empty() ? evaluation_methods() : select_methods(options.methods, available);

  std::vector<EvaluationCase> cases;
  std::set<std::string> names;
  for (const fs::path& folder : options.cases) {
    EvaluationCase c = discover_case(folder);
    const std::string base = c.name;
    for (int k = 2; !names.insert(c.name).second; ++k) c.name = base + "_" + std::to_string(k);
    cases.push_back(std::move(c));
  }
  std::set<std::string> wanted(options.organs.begin(), options.organs.end()), seen_organs;
  std::vector<Job> jobs;
  std::error_code ec;
  fs::create_directories(options.output_dir, ec);
  if (ec) throw OutputError("evaluate: cannot create " + options.output_dir.string() + ": " + ec.message());
  for (const EvaluationCase& c : cases)
    for (const CaseOrgan& o : c.organs) {
      if (!wanted.empty() && !wanted.count(o.organ)) continue;
      seen_organs.insert(o.organ);
      for (const EvaluationMethod& m : methods)
        jobs.push_back({&c, &o, &m, options.output_dir / "runs" / c.name / file_stem(o.organ)});
    }
  for (const std::string& w : wanted)
    if (!seen_organs.count(w)) throw UsageError("evaluate: no case has the organ \"" + w + "\"");

  EvaluationResult result;
  result.rows = run_jobs(jobs, options, result.convergence);
  // The modality belongs to the exam: rows of jobs that failed before the ingest stage told take their case's.
  std::map<std::string, std::string> case_modality;
  for (const EvaluationRow& r : result.rows)
    if (r.modality != "unknown") case_modality.emplace(r.case_name, r.modality);
  for (EvaluationRow& r : result.rows) {
    if (r.modality == "unknown" && case_modality.count(r.case_name)) r.modality = case_modality[r.case_name];
    result.failed += r.status == "ok" ? 0 : 1;
  }
  result.summary = summarize(result.rows);
  result.results_csv = options.output_dir / "results.csv";
  result.results_markdown = options.output_dir / "results.md";
  result.summary_csv = options.output_dir / "summary.csv";
  result.convergence_csv = options.output_dir / "convergence.csv";
  write_file_atomically(results_csv(result.rows), result.results_csv);
  write_file_atomically(results_markdown(result.rows, result.summary), result.results_markdown);
  write_file_atomically(summary_csv(result.summary), result.summary_csv);
  write_file_atomically(convergence_csv(result.convergence), result.convergence_csv);
  if (options.plots) result.plots = run_plots(options);
  return result;
}

}  // namespace psm
