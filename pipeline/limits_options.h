#pragma once
// Resource limits of one run (group "limits"; CLI --max-memory, --timeout). Not part of any stage's cache key:
// changing a limit never makes a finished result stale.
#include <vector>

#include "pipeline/params.h"

namespace psm {

struct LimitsOptions {
  //! Memory budget of the run, MiB. The ingest stage refuses an exam whose estimated peak (pipeline/limits.h) exceeds
  //! it before any voxel is read, and the run stops when its resident memory passes it. 0 = 75 % of physical memory.
  double max_memory_mb = 0.0;
  //! Wall-time limit of the whole run, seconds; 0 = none. Stages stop at their next check; a stage that does not
  //! reach one within the grace period (10 % of the limit, at least 5 s) ends the process (CLI only).
  double timeout_s = 0.0;

  std::vector<Param> params() {
    return {real("max_memory_mb", max_memory_mb, 0.0, 1e9, "MiB",
                 "memory budget: refuse exams estimated to need more, stop a run that uses more; 0 = 75 % of RAM"),
            real("timeout_s", timeout_s, 0.0, 1e7, "s", "wall-time limit of the whole run; 0 = none")};
  }
};

}  // namespace psm
