#pragma once
// Shared helpers for the Catch2 suites: fresh temporary folders, running the psmesh CLI, real-data location, and the
// small geometry and file helpers several suites use (one definition each: the suites are compiled as unity batches).
#include <algorithm>
#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/geometry.h"
#include "pipeline/mesh.h"
#include "pipeline/volume.h"

namespace psm::test {

//! A fresh, empty folder for one test (under the build tree), removed and recreated on each call.
std::filesystem::path fresh_dir(const std::string& name);

struct CliResult {
  int exit_code = -1;
  std::string out;  //!< stdout
  std::string err;  //!< stderr
};

//! Runs the built psmesh executable with `args` (no shell interpretation), capturing stdout and stderr.
CliResult run_cli(const std::vector<std::string>& args);

//! Starts the built psmesh executable with `args` without waiting for it: stdout and stderr into the files, stdin
//! /dev/null. Returns its pid (for waitpid, kill).
int spawn_cli(const std::vector<std::string>& args, const std::filesystem::path& out_file,
              const std::filesystem::path& err_file);

//! ../shared/data ($PSMESH_DATA, else the configured PSMESH_DATA_DIR). Defined in tests/data/ only.
std::filesystem::path data_dir();

//! Runs `cmd` through /bin/sh (popen): (exit status, stdout); -1 when it could not run or was killed.
std::pair<int, std::string> run_shell(const std::string& cmd);

//! Whole file as bytes.
std::string read_file(const std::filesystem::path& file);

//! Writes `bytes` as a new file (binary; an existing one is removed first, not truncated in place: that makes ext4
//! flush it, 100x slower here). Throws when it cannot be written; returns `file`.
std::filesystem::path write_file(const std::filesystem::path& file, const std::string& bytes);

//! Every regular file under `dir` (relative path, '/'-separated) with its modification time.
std::map<std::string, std::filesystem::file_time_type> file_times(const std::filesystem::path& dir);

//! `p` in single quotes for /bin/sh (the tests' own folders hold no single quote).
std::string shell_quote(const std::filesystem::path& p);

//! Volume (mm^3) enclosed by a closed triangle mesh: positive when its faces are CCW seen from outside.
double signed_volume(const std::vector<Vec3>& vertices, const std::vector<std::array<std::int32_t, 3>>& triangles);

//! Number of non-zero voxels.
std::int64_t count_set(const Mask& mask);

//! The volume stored as scale * intensity + offset (in float, as an exam would hold it): psmesh must not depend on
//! the intensity units (MR has none).
Volume affine_intensities(const Volume& volume, double scale, double offset);

//! The same image stored in another axis order and direction: stored axis a is the original's axis perm[a], reversed
//! when reverse[a]. Spacing, direction columns and origin are rewritten so that every voxel keeps its LPS position
//! and value (an exam written in RAS, LAS or sagittal order instead of LPS).
template <class T>
Image<T> reorder_axes(const Image<T>& in, const std::array<int, 3>& perm, const std::array<bool, 3>& reverse) {
  if (!std::is_permutation(perm.begin(), perm.end(), std::array<int, 3>{0, 1, 2}.begin()))
    throw std::invalid_argument("reorder_axes: perm is not a permutation of 0, 1, 2");
  Grid g;
  Index3 first{0, 0, 0};  // the original index of the new voxel (0, 0, 0)
  for (int a = 0; a < 3; ++a) {
    const int p = perm[a];
    g.size[a] = in.grid.size[p];
    g.spacing_mm[a] = in.grid.spacing_mm[p];
    for (int r = 0; r < 3; ++r) g.direction[r][a] = (reverse[a] ? -1.0 : 1.0) * in.grid.direction[r][p];
    first[p] = reverse[a] ? in.grid.size[p] - 1 : 0;
  }
  g.origin_mm = in.grid.index_to_lps(
      {static_cast<double>(first[0]), static_cast<double>(first[1]), static_cast<double>(first[2])});
  Image<T> out(g);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const std::int64_t n[3] = {i, j, k};
        std::int64_t o[3];
        for (int a = 0; a < 3; ++a) o[perm[a]] = reverse[a] ? in.grid.size[perm[a]] - 1 - n[a] : n[a];
        out.voxels[out.linear(i, j, k)] = in.voxels[in.linear(o[0], o[1], o[2])];
      }
  return out;
}

//! Rotation by `angle_rad` about `axis` (normalised here), right-handed (Rodrigues).
Mat3 rotation(Vec3 axis, double angle_rad);

//! Axis-aligned box [lo, hi] with every face split into n x n quads (2 triangles each), CCW outward.
SurfaceMesh box(const Vec3& lo, const Vec3& hi, int n, const std::string& organ);

}  // namespace psm::test
