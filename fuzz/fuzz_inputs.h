#pragma once
// How one fuzz input becomes the files psmesh reads, shared by the libFuzzer targets (fuzz/fuzz_*.cpp) and the Catch2
// test that replays fuzz/regressions/ with the normal build (tests/unit/test_fuzz_regressions.cpp). Header-only, no
// libFuzzer: every function writes into a folder the caller gives (empty, or holding only earlier inputs' files).
#include <zlib.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <vector>

#include "pipeline/errors.h"
#include "pipeline/geometry.h"
#include "pipeline/limits.h"
#include "pipeline/stage_state.h"
#include "pipeline/stage_state_codec.h"
#include "stages/assemble/assemble_options.h"

namespace psm::fuzz {

//! Writes `bytes` to `file` (truncating); aborts when it cannot (the scratch folder, not psmesh, is broken).
inline void write_bytes(const std::filesystem::path& file, std::string_view bytes) {
  std::ofstream out(file, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) {
    std::fprintf(stderr, "fuzz input: cannot write %s\n", file.c_str());
    std::abort();
  }
}

//! Splits `bytes` at each `separator`, into at most `max_parts` parts (the last keeps the rest).
inline std::vector<std::string_view> split_parts(std::string_view bytes, std::string_view separator,
                                                 std::size_t max_parts) {
  std::vector<std::string_view> parts;
  while (parts.size() + 1 < max_parts) {
    const auto at = bytes.find(separator);
    if (at == std::string_view::npos) break;
    parts.push_back(bytes.substr(0, at));
    bytes.remove_prefix(at + separator.size());
  }
  parts.push_back(bytes);
  return parts;
}

//! Memory budget of the exam targets' header check, MiB. With the run's estimate (pipeline/limits.cpp: the whole exam,
//! no crop, no resampling) it admits about 16 M voxels: the reads stay fast and well under -malloc_limit_mb=1024.
inline constexpr double kExamBudgetMb = 5000.0;

//! The header check the ingest stage passes to read_exam (stages/ingest/ingest_stage.cpp), with a fixed budget and
//! no seeds: the same estimate and refusal (psm::ResourceLimitError), before any voxel is allocated.
inline void exam_header_check(const Grid& grid, int stored_bytes_per_voxel) {
  const std::int64_t work = work_voxels_estimate(grid, false, {}, {}, 0.0, -1.0);
  const MemoryEstimate estimate =
      estimate_run_memory(grid, stored_bytes_per_voxel, work, mask_grid_max_voxels(AssembleOptions{}));
  LimitsOptions limits;
  limits.max_memory_mb = kExamBudgetMb;
  check_memory_estimate(estimate, limits, "the fuzzed exam");
}

//! exam_nifti: the bytes as `dir`/exam.nii, or exam.nii.gz when they start with the gzip magic (1f 8b).
inline std::filesystem::path nifti_input(const std::filesystem::path& dir, std::string_view bytes) {
  const bool gz = bytes.size() >= 2 && bytes[0] == '\x1f' && bytes[1] == '\x8b';
  const auto file = dir / (gz ? "exam.nii.gz" : "exam.nii");
  write_bytes(file, bytes);
  return file;
}

//! exam_nrrd: an attached NRRD as exam.nrrd; when the header (up to the first blank line) has a "data file:" field, a
//! detached header exam.nhdr (up to and with the blank line) and the rest as exam.raw next to it.
inline std::filesystem::path nrrd_input(const std::filesystem::path& dir, std::string_view bytes) {
  const auto blank = bytes.find("\n\n");
  if (blank != std::string_view::npos && bytes.substr(0, blank).find("data file:") != std::string_view::npos) {
    write_bytes(dir / "exam.nhdr", bytes.substr(0, blank + 2));
    write_bytes(dir / "exam.raw", bytes.substr(blank + 2));
    return dir / "exam.nhdr";
  }
  write_bytes(dir / "exam.nrrd", bytes);
  return dir / "exam.nrrd";
}

//! exam_mha: with "ElementDataFile = LOCAL" (or no ElementDataFile line) the whole input as exam.mha; otherwise the
//! header up to the end of its ElementDataFile line as exam.mhd and the remaining bytes as exam.raw next to it.
inline std::filesystem::path mha_input(const std::filesystem::path& dir, std::string_view bytes) {
  const auto key = bytes.find("ElementDataFile");
  const auto eol = key == std::string_view::npos ? key : bytes.find('\n', key);
  const bool local = key == std::string_view::npos || eol == std::string_view::npos ||
                     bytes.substr(key, eol - key).find("LOCAL") != std::string_view::npos;
  if (local) {
    write_bytes(dir / "exam.mha", bytes);
    return dir / "exam.mha";
  }
  write_bytes(dir / "exam.mhd", bytes.substr(0, eol + 1));
  write_bytes(dir / "exam.raw", bytes.substr(eol + 1));
  return dir / "exam.mhd";
}

//! exam_dicom: separates the files of one input.
inline constexpr std::string_view kDicomFileSeparator = "PSMESH-FUZZ-NEXT-FILE";

//! exam_dicom: the input as `dir`/series/slice0.dcm, or, split at kDicomFileSeparator, as up to 8 files slice0.dcm,
//! slice1.dcm, ... Returns the series folder.
inline std::filesystem::path dicom_input(const std::filesystem::path& dir, std::string_view bytes) {
  const auto folder = dir / "series";
  std::filesystem::create_directories(folder);
  const auto parts = split_parts(bytes, kDicomFileSeparator, 8);
  for (std::size_t i = 0; i < parts.size(); ++i) write_bytes(folder / ("slice" + std::to_string(i) + ".dcm"), parts[i]);
  return folder;
}

//! The key stage_state inputs are written with and read for.
inline constexpr const char* kStageStateKey = "fuzz-key";

//! stage_state: byte 0 picks the stage (low 3 bits, modulo the six stages) and the mode (bit 3); the rest is
//!   framed mode (bit 3 clear): the payload, written with a valid header, zlib stream and CRCs (write_state_file);
//!   raw mode (bit 3 set): the whole file, with the header CRC-32 recomputed when the header size field is plausible.
//! Writes `dir`/stage.state; returns the stage name ("" for an empty input).
inline std::string stage_state_input(const std::filesystem::path& dir, std::string_view input) {
  if (input.empty()) return "";
  const std::vector<std::string>& stages = stage_state_stages();
  const auto first = static_cast<unsigned char>(input[0]);
  const std::string& stage = stages[(first & 7u) % stages.size()];
  std::string bytes(input.substr(1));
  const auto file = dir / "stage.state";
  if (first & 8u) {
    std::uint32_t header_bytes = 0;
    if (bytes.size() >= 16) std::memcpy(&header_bytes, bytes.data() + 12, 4);
    if (header_bytes >= 20 && header_bytes <= bytes.size()) {
      const auto crc = static_cast<std::uint32_t>(
          crc32(crc32(0, nullptr, 0), reinterpret_cast<const Bytef*>(bytes.data()), header_bytes - 4));
      std::memcpy(bytes.data() + header_bytes - 4, &crc, 4);
    }
    write_bytes(file, bytes);
  } else {
    stage_state_detail::write_state_file(file, stage, kStageStateKey, 1, [&](stage_state_detail::Encoder& e) {
      e.bytes(bytes.data(), bytes.size());
    });
  }
  return stage;
}

}  // namespace psm::fuzz
