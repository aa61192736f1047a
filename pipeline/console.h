#pragma once
// Terminal output of a run: a redrawn progress bar on a terminal, plain progress lines otherwise, nothing with
// --quiet. Thread-safe. Errors are printed by the CLI, not here.
#include <chrono>
#include <cstdio>
#include <mutex>
#include <string>

namespace psm {

enum class ProgressStyle { Auto, Bar, Lines, Quiet };

class Console {
 public:
  explicit Console(ProgressStyle style, std::FILE* stream = stderr);

  void stage_started(const std::string& name, int index, int count);
  void progress(double fraction);  //!< of the current stage; throttled
  void stage_finished(const std::string& name, double wall_s);
  void warning(const std::string& message);
  void info(const std::string& message);
  ProgressStyle style() const { return style_; }

 private:
  void draw_bar(double fraction);
  std::FILE* out_;
  ProgressStyle style_;
  std::mutex mutex_;
  std::string stage_;
  int index_ = 0, count_ = 0;
  int last_percent_ = -1;
  bool bar_open_ = false;
  std::chrono::steady_clock::time_point stage_start_, last_draw_;
};

}  // namespace psm
