#pragma once
// Resource limits: the memory a run will need, estimated from the exam's header before any voxel is read, and a
// watchdog that stops a run at its wall-time limit or when its resident memory passes the budget.
#include <atomic>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

#include "pipeline/geometry.h"
#include "pipeline/limits_options.h"

namespace psm {

double physical_memory_mb();  //!< installed RAM (sysconf), MiB
double current_rss_mb();      //!< resident set size of this process now (/proc/self/statm), MiB
//! The budget `limits` stands for: max_memory_mb, or 75 % of physical memory when it is 0.
double memory_budget_mb(const LimitsOptions& limits);

//! Estimated peak resident memory per stage, MiB. The coefficients are the largest bytes per voxel seen in the
//! per-stage peaks of report.json over the real CT and MR livers of ../shared/data, plus a margin
//! (pipeline/limits.cpp).
struct MemoryEstimate {
  std::int64_t exam_voxels = 0;
  std::int64_t work_voxels = 0;  //!< upper bound: the whole exam resampled to the work spacing (no crop)
  std::int64_t mask_grid_max_voxels = 0;  //!< the assemble stage's mask grid cap the estimate assumed (0 = none)
  double ingest_mb = 0, preprocess_mb = 0, segment_mb = 0, assemble_mb = 0, tetrahedralize_mb = 0;
  double peak_mb() const;
  std::string describe() const;  //!< "ingest 120, preprocess 400, ... MiB"
};

//! `stored_bytes` per voxel as stored in the file (2 for int16); `work_voxels` the voxels of the work volume (the
//! region of interest at the work spacing: work_voxels_estimate before preprocess, the real count after it);
//! `mask_grid_max_voxels` the cap of the assemble stage's mask-fallback grid (assemble.mask_max_mvoxels; 0 = none),
//! which bounds that stage's estimate whatever the work volume (without a cap it is counted per work voxel).
MemoryEstimate estimate_run_memory(const Grid& exam_grid, int stored_bytes, std::int64_t work_voxels,
                                   std::int64_t mask_grid_max_voxels);

//! The work volume's voxels before preprocess ran: the box `lo_mm`-`hi_mm` (LPS, the seeds' bounding box) grown by
//! `margin_mm` on each side, clipped to the exam, at the isotropic `spacing_mm` (0 = the exam's smallest spacing;
//! negative = the exam's own spacings, no resampling).
//! `crop` false: the whole exam.
std::int64_t work_voxels_estimate(const Grid& exam_grid, bool crop, const Vec3& lo_mm, const Vec3& hi_mm,
                                  double margin_mm, double spacing_mm);

//! \throw ResourceLimitError when the estimate exceeds the budget, naming both, the exam's size and the flag.
void check_memory_estimate(const MemoryEstimate& estimate, const LimitsOptions& limits, const std::string& exam);

//! Stops a run at its limits. The runner polls stop_flag() (it replaces the caller's cancel flag, which the watchdog
//! forwards); after a Cancelled, throw_reason() turns it into a TimeoutError or ResourceLimitError when a limit, not
//! the caller, stopped the run.
class RunWatchdog {
 public:
  //! `hard_stop` (may be empty) is called from the watchdog's thread when a timed-out run has not stopped within the
  //! grace period, with the error text; the CLI uses it to end the process.
  RunWatchdog(const LimitsOptions& limits, const std::atomic<bool>* caller_cancel,
              std::function<void(const std::string&)> hard_stop = {});
  ~RunWatchdog();
  RunWatchdog(const RunWatchdog&) = delete;
  RunWatchdog& operator=(const RunWatchdog&) = delete;

  const std::atomic<bool>* stop_flag() const { return &stop_; }
  //! Where the run is, for the error text ("segment").
  void set_stage(const std::string& name);
  //! \throw TimeoutError, ResourceLimitError when a limit stopped the run; returns otherwise.
  void throw_reason() const;
  double peak_rss_seen_mb() const { return peak_rss_.load(); }

 private:
  void loop();

  LimitsOptions limits_;
  double budget_mb_;
  const std::atomic<bool>* caller_cancel_;
  std::function<void(const std::string&)> hard_stop_;
  std::atomic<bool> stop_{false};
  std::atomic<double> peak_rss_{0.0};
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  bool done_ = false;
  std::string reason_;   //!< the error text once a limit stopped the run
  int reason_code_ = 0;  //!< ExitCode of reason_
  std::string stage_;
  std::thread thread_;
};

}  // namespace psm
