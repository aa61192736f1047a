#pragma once
// Progress reporting with weighted sub-ranges and a cancel check (after ITK's ProgressReporter).
// Algorithms take a `const Progress&`, report fractions of their own work in [0, 1] and call check_cancel() at safe
// points; the runner maps those fractions into the whole run. A default-constructed Progress reports nowhere.
#include <atomic>
#include <functional>
#include <memory>

namespace psm {

class Progress {
 public:
  using Sink = std::function<void(double)>;  //!< receives the overall fraction; must be thread-safe

  Progress() = default;
  Progress(Sink sink, const std::atomic<bool>* cancel_flag);

  //! Reports `fraction` (clamped to [0,1]) of this range's work.
  void report(double fraction) const;
  //! The part [begin, end] (fractions of this range) as a range of its own.
  Progress sub(double begin, double end) const;
  bool cancelled() const { return cancel_ != nullptr && cancel_->load(std::memory_order_relaxed); }
  //! \throw psm::Cancelled when cancellation was requested.
  void check_cancel() const;

 private:
  std::shared_ptr<const Sink> sink_;
  const std::atomic<bool>* cancel_ = nullptr;
  double lo_ = 0.0, hi_ = 1.0;
};

}  // namespace psm
