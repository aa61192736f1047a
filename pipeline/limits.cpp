#include "pipeline/limits.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "pipeline/errors.h"

namespace psm {
namespace {

constexpr double kMiB = 1024.0 * 1024.0;
// Per-stage peaks in report.json of the five livers of ../shared/data (CT 122x101x112 at 3 mm; MR 256x256x31-37 at
// 1.25x1.25x7.7 mm resampled to 1.25 mm, 10.6-14.0 M work voxels): at most 36-67 MiB after ingest, 14-16 B per work
// voxel through preprocess and segment, and 110-215 B per work voxel in assemble (its mask-surface fallback on a
// half-voxel grid). The coefficients below take the largest seen plus about 40 %: an estimate should refuse what
// cannot fit, not what would.
constexpr double kBaseMiB = 80.0;                 // the process, its libraries and ITK's factories
constexpr double kPreprocessBytesPerWork = 24.0;  // resampled and smoothed copies of the work volume
constexpr double kSegmentBytesPerWork = 24.0;     // work volume, feature volumes, masks
constexpr double kAssembleBytesPerWork = 300.0;   // union masks on the half-voxel grid, distance maps, surfaces
// The same stage per voxel of its mask-fallback grid (the organ's box at half a work voxel, at most
// assemble.mask_max_mvoxels), whole-process peak over grid voxels: 29.7 B on MR05's liver (78.6 M grid voxels,
// 2224 MiB) and 34.6 B on the CT liver resampled to 0.8 mm (99.9 M, capped; 3295 MiB); plus 40 %, and the work volume
// and the segmentation kept beside it.
constexpr double kAssembleBytesPerMaskVoxel = 49.0;
constexpr double kAssembleKeptBytesPerWork = 16.0;
constexpr double kTetrahedralizeMiB = 200.0;      // TetGen's meshes of the surfaces (size-bounded, not voxel-bound;
                                                  // the whole run of a small phantom peaks at 111 MiB)

std::string mib(double v) {
  std::ostringstream s;
  if (v >= 10240.0)
    s.precision(1), s << std::fixed << v / 1024.0 << " GiB";
  else
    s << static_cast<long long>(std::llround(v)) << " MiB";
  return s.str();
}

//! "2000 MiB (--max-memory)" or "18.0 GiB (75 % of RAM; raise it with --max-memory)".
std::string budget_text(const LimitsOptions& limits, double budget_mb) {
  return mib(budget_mb) +
         (limits.max_memory_mb > 0.0 ? " (--max-memory)" : " (75 % of RAM; raise it with --max-memory)");
}

}  // namespace

double physical_memory_mb() {
  const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGESIZE);
  return pages > 0 && page > 0 ? static_cast<double>(pages) * static_cast<double>(page) / kMiB : 0.0;
}

double current_rss_mb() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (!f) return 0.0;
  long size = 0, resident = 0;
  const int n = std::fscanf(f, "%ld %ld", &size, &resident);
  std::fclose(f);
  return n == 2 ? static_cast<double>(resident) * static_cast<double>(::sysconf(_SC_PAGESIZE)) / kMiB : 0.0;
}

double memory_budget_mb(const LimitsOptions& limits) {
  return limits.max_memory_mb > 0.0 ? limits.max_memory_mb : 0.75 * physical_memory_mb();
}

double MemoryEstimate::peak_mb() const {
  return std::max({ingest_mb, preprocess_mb, segment_mb, assemble_mb, tetrahedralize_mb});
}

std::string MemoryEstimate::describe() const {
  return "ingest " + mib(ingest_mb) + ", preprocess " + mib(preprocess_mb) + ", segment " + mib(segment_mb) +
         ", assemble " + mib(assemble_mb) + ", tetrahedralize " + mib(tetrahedralize_mb);
}

std::int64_t work_voxels_estimate(const Grid& g, bool crop, const Vec3& lo_mm, const Vec3& hi_mm, double margin_mm,
                                  double spacing_mm) {
  const double s = spacing_mm > 0.0 ? spacing_mm : g.min_spacing_mm();
  double voxels = 1.0;
  const Vec3 a = g.lps_to_index(lo_mm), b = g.lps_to_index(hi_mm);
  for (int axis = 0; axis < 3; ++axis) {
    const double n = static_cast<double>(g.size[axis]);
    double lo = 0.0, hi = n;
    if (crop) {
      const double m = margin_mm / g.spacing_mm[axis];
      lo = std::clamp(std::floor(std::min(a[axis], b[axis]) - m), 0.0, n);
      hi = std::clamp(std::ceil(std::max(a[axis], b[axis]) + m) + 1.0, lo, n);
    }
    voxels *= std::max(1.0, std::ceil((hi - lo) * g.spacing_mm[axis] / (spacing_mm < 0.0 ? g.spacing_mm[axis] : s)));
  }
  return static_cast<std::int64_t>(std::min(voxels, 9.0e18));
}

MemoryEstimate estimate_run_memory(const Grid& exam_grid, int stored_bytes, std::int64_t work_voxels,
                                   std::int64_t mask_grid_max_voxels) {
  MemoryEstimate e;
  e.exam_voxels = exam_grid.voxel_count();
  e.work_voxels = work_voxels;
  e.mask_grid_max_voxels = mask_grid_max_voxels;
  const double exam = static_cast<double>(e.exam_voxels), work = static_cast<double>(work_voxels);
  const double exam_float_mb = 4.0 * exam / kMiB;  // the exam stays in memory for the whole run
  e.ingest_mb = kBaseMiB + (4.0 + std::max(stored_bytes, 1)) * exam / kMiB;
  e.preprocess_mb = kBaseMiB + exam_float_mb + kPreprocessBytesPerWork * work / kMiB;
  e.segment_mb = kBaseMiB + exam_float_mb + kSegmentBytesPerWork * work / kMiB;
  double assemble_bytes = kAssembleBytesPerWork * work;
  if (mask_grid_max_voxels > 0)
    assemble_bytes =
        std::min(assemble_bytes, kAssembleKeptBytesPerWork * work +
                                     kAssembleBytesPerMaskVoxel * static_cast<double>(mask_grid_max_voxels));
  e.assemble_mb = kBaseMiB + exam_float_mb + assemble_bytes / kMiB;
  e.tetrahedralize_mb = kBaseMiB + exam_float_mb + 4.0 * work / kMiB + kTetrahedralizeMiB;
  return e;
}

void check_memory_estimate(const MemoryEstimate& e, const LimitsOptions& limits, const std::string& exam) {
  const double budget = memory_budget_mb(limits);
  if (e.peak_mb() <= budget) return;
  throw ResourceLimitError(
      exam + " would need an estimated " + mib(e.peak_mb()) + " (" + e.describe() + "; " +
      std::to_string(e.exam_voxels) + " exam voxels, " + std::to_string(e.work_voxels) +
      " work voxels) but the memory budget is " + budget_text(limits, budget) +
      "; crop tighter (preprocess.crop.margin_mm) or resample coarser "
      "(preprocess.resample.target_spacing_mm)" +
      (e.assemble_mb < e.peak_mb() ? std::string()
       : e.mask_grid_max_voxels > 0
           ? std::string(", or cap the assemble stage's mask grid lower (assemble.mask_max_mvoxels)")
           : std::string(", or cap the assemble stage's mask grid (assemble.mask_max_mvoxels)")));
}

RunWatchdog::RunWatchdog(const LimitsOptions& limits, const std::atomic<bool>* caller_cancel,
                         std::function<void(const std::string&)> hard_stop)
    : limits_(limits),
      budget_mb_(memory_budget_mb(limits)),
      caller_cancel_(caller_cancel),
      hard_stop_(std::move(hard_stop)) {
  thread_ = std::thread([this] { loop(); });
}

RunWatchdog::~RunWatchdog() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    done_ = true;
  }
  wake_.notify_all();
  thread_.join();
}

void RunWatchdog::set_stage(const std::string& name) {
  std::lock_guard<std::mutex> lock(mutex_);
  stage_ = name;
}

void RunWatchdog::throw_reason() const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (reason_code_ == static_cast<int>(ExitCode::Timeout)) throw TimeoutError(reason_);
  if (reason_code_ == static_cast<int>(ExitCode::ResourceLimit)) throw ResourceLimitError(reason_);
}

void RunWatchdog::loop() {
  using clock = std::chrono::steady_clock;
  const auto start = clock::now();
  const double grace_s = std::max(5.0, 0.1 * limits_.timeout_s);
  std::unique_lock<std::mutex> lock(mutex_);
  bool hard_stopped = false;
  while (!done_) {
    wake_.wait_for(lock, std::chrono::milliseconds(50));
    if (done_) break;
    const double elapsed = std::chrono::duration<double>(clock::now() - start).count();
    const double rss = current_rss_mb();
    if (rss > peak_rss_.load()) peak_rss_.store(rss);
    if (reason_code_ == 0) {
      if (limits_.timeout_s > 0.0 && elapsed > limits_.timeout_s) {
        std::ostringstream s;
        s.precision(3);
        s << "the run took longer than its time limit of " << limits_.timeout_s << " s (--timeout)"
          << (stage_.empty() ? "" : " in the " + stage_ + " stage") << "; nothing was written";
        reason_ = s.str();
        reason_code_ = static_cast<int>(ExitCode::Timeout);
      } else if (rss > budget_mb_) {
        reason_ = "the run used " + mib(rss) + " of memory" + (stage_.empty() ? "" : " in the " + stage_ + " stage") +
                  ", over its budget of " + budget_text(limits_, budget_mb_) + "; nothing was written";
        reason_code_ = static_cast<int>(ExitCode::ResourceLimit);
      }
      if (reason_code_ != 0) stop_.store(true);
    }
    if (reason_code_ == 0 && caller_cancel_ != nullptr && caller_cancel_->load()) stop_.store(true);
    // A stage inside a long call without a cancel check (TetGen, an ITK filter) would run on: past the grace period
    // the caller's hard stop ends the process.
    if (reason_code_ == static_cast<int>(ExitCode::Timeout) && !hard_stopped && hard_stop_ &&
        elapsed > limits_.timeout_s + grace_s) {
      hard_stopped = true;
      const std::string why = reason_;
      lock.unlock();
      hard_stop_(why);
      lock.lock();
    }
  }
}

}  // namespace psm
