#include "pipeline/console.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>

namespace psm {

Console::Console(ProgressStyle style, std::FILE* stream) : out_(stream), style_(style) {
  if (style_ == ProgressStyle::Auto) style_ = ::isatty(::fileno(stream)) ? ProgressStyle::Bar : ProgressStyle::Lines;
}

void Console::stage_started(const std::string& name, int index, int count) {
  std::lock_guard lock(mutex_);
  stage_ = name, index_ = index, count_ = count, last_percent_ = -1;
  stage_start_ = last_draw_ = std::chrono::steady_clock::now();
  if (style_ == ProgressStyle::Lines) std::fprintf(out_, "psmesh: [%d/%d] %s ...\n", index_, count_, name.c_str());
  if (style_ == ProgressStyle::Bar) draw_bar(0.0);
  std::fflush(out_);
}

void Console::draw_bar(double fraction) {
  constexpr int width = 30;
  const int filled = static_cast<int>(std::lround(fraction * width));
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - stage_start_).count();
  std::string bar(static_cast<std::size_t>(filled), '#');
  bar.resize(width, '.');
  std::fprintf(out_, "\r[%d/%d] %-12s [%s] %3d%% %6.1f s", index_, count_, stage_.c_str(), bar.c_str(),
               static_cast<int>(fraction * 100), secs);
  bar_open_ = true;
}

void Console::progress(double fraction) {
  if (style_ == ProgressStyle::Quiet) return;
  std::lock_guard lock(mutex_);
  fraction = std::clamp(fraction, 0.0, 1.0);
  const int percent = static_cast<int>(fraction * 100);
  if (style_ == ProgressStyle::Lines) {
    const int step = percent / 10 * 10;
    if (step > last_percent_ && step > 0 && step < 100) {
      std::fprintf(out_, "psmesh: %s %d%%\n", stage_.c_str(), step);
      std::fflush(out_);
      last_percent_ = step;
    }
    return;
  }
  const auto now = std::chrono::steady_clock::now();
  if (percent == last_percent_ || now - last_draw_ < std::chrono::milliseconds(100)) return;
  last_percent_ = percent, last_draw_ = now;
  draw_bar(fraction);
  std::fflush(out_);
}

void Console::stage_finished(const std::string& name, double wall_s) {
  std::lock_guard lock(mutex_);
  if (style_ == ProgressStyle::Bar) {
    draw_bar(1.0);
    std::fprintf(out_, "\n");
    bar_open_ = false;
  } else if (style_ == ProgressStyle::Lines) {
    std::fprintf(out_, "psmesh: [%d/%d] %s done in %.2f s\n", index_, count_, name.c_str(), wall_s);
  }
  std::fflush(out_);
}

void Console::warning(const std::string& message) {
  if (style_ == ProgressStyle::Quiet) return;
  std::lock_guard lock(mutex_);
  if (bar_open_) std::fprintf(out_, "\n"), bar_open_ = false;
  std::fprintf(out_, "psmesh: warning: %s\n", message.c_str());
  std::fflush(out_);
}

void Console::info(const std::string& message) {
  if (style_ == ProgressStyle::Quiet) return;
  std::lock_guard lock(mutex_);
  if (bar_open_) std::fprintf(out_, "\n"), bar_open_ = false;
  std::fprintf(out_, "psmesh: %s\n", message.c_str());
  std::fflush(out_);
}

}  // namespace psm
