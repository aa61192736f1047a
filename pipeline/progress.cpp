#include "pipeline/progress.h"

#include <algorithm>

#include "pipeline/errors.h"

namespace psm {

Progress::Progress(Sink sink, const std::atomic<bool>* cancel_flag)
    : sink_(sink ? std::make_shared<const Sink>(std::move(sink)) : nullptr), cancel_(cancel_flag) {}

void Progress::report(double fraction) const {
  if (sink_) (*sink_)(lo_ + (hi_ - lo_) * std::clamp(fraction, 0.0, 1.0));
}

Progress Progress::sub(double begin, double end) const {
  Progress p = *this;
  begin = std::clamp(begin, 0.0, 1.0);
  end = std::clamp(end, begin, 1.0);
  p.lo_ = lo_ + (hi_ - lo_) * begin;
  p.hi_ = lo_ + (hi_ - lo_) * end;
  return p;
}

void Progress::check_cancel() const {
  if (cancelled()) throw Cancelled("cancelled by request (SIGINT/SIGTERM or API)");
}

}  // namespace psm
