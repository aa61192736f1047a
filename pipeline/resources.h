#pragma once
// Process resource readings for stage reports.
namespace psm {

double peak_rss_mb();      //!< peak resident set size of this process so far (getrusage), MiB
double process_cpu_s();    //!< user + system CPU time of this process so far, seconds

}  // namespace psm
