#pragma once
// Process resource readings for stage reports.
namespace psm {

double peak_rss_mb();      //!< peak resident set size of this process so far (getrusage), MiB
double process_cpu_s();    //!< user + system CPU time of this process so far, seconds

//! Sets glibc malloc's mmap threshold to 32 MiB and its trim threshold to 64 MiB: the values glibc itself reaches
//! after the first large free (its dynamic threshold), set from the start. Without it a fresh process maps, faults in
//! and unmaps every buffer between 128 KiB and 32 MiB on each deformation iteration until then: the 4-sphere
//! bench_deform took 1.44 s cold against 1.15 s with this (one run, 2026-12-23). Called first by psmesh's main() and
//! by the benchmarks; a program linking psmesh's library may call it. No effect without glibc.
void tune_allocator();

}  // namespace psm
