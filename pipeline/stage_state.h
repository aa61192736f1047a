#pragma once
// Stage state files for incremental runs (`psmesh run` skips a stage whose inputs did not change): what one stage
// added to psm::PipelineData, written after the stage succeeded and loaded instead of running it again.
//
// What each stage stores (stages/*/*_stage.cpp):
//   ingest         exam (Volume + ExamInfo), seeds
//   preprocess     work_volume, work_roi_in_exam
//   segment        organs, segmentation (DeformResult: quad-sphere, meshes, feature models, history, contacts, ...),
//                  organ_masks
//   assemble       surfaces
//   tetrahedralize tet_meshes
//   export         nothing (files only): an empty payload, so every stage has a state file
// Not stored: config, inputs (the caller's key covers them), the stage's files in the output folder and its
// StageReport (metrics, warnings, outputs).
//
// File: a header (magic "PSMSTATE", format version, stage name, key, payload sizes and CRC-32, header CRC-32) and the
// payload, little-endian, zlib-compressed. Doubles and floats are stored bitwise; float arrays byte-shuffled (the four
// byte planes one after another), which compresses CT intensities much better.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/pipeline_data.h"

namespace psm {

//! Bumped whenever the file layout or a serialized type changes; files of another version are not loaded.
inline constexpr std::uint32_t kStageStateFormatVersion = 3;

struct StageStateWriteOptions {
  int zlib_level = 1;          //!< 0 (store) .. 9; 1 is the fastest and close in size to 3 on volumes
  bool shuffle_floats = true;  //!< byte-shuffle float arrays before compressing (smaller, about as fast)
};

//! The stage names that have a state: ingest, preprocess, segment, assemble, tetrahedralize, export.
const std::vector<std::string>& stage_state_stages();

//! Writes what `stage` added to `data` into `file` (atomically: `file`.tmp + rename), tagged with `key` (an opaque
//! string, e.g. a hex SHA-256) and kStageStateFormatVersion. Fields the stage has not filled are written empty.
//! \throw psm::InvalidInput for an unknown stage name; psm::OutputError when the file cannot be written.
void write_stage_state(const PipelineData& data, const std::string& stage, const std::filesystem::path& file,
                       const std::string& key, const StageStateWriteOptions& options = {});

struct StageStateLoad {
  bool loaded = false;
  //! Empty when loaded; else "missing", "other key", "other stage 'x'", "format version N (this psmesh reads M)",
  //! "unreadable: ..." (cannot open or read) or "corrupt: ..." (anything wrong with the bytes).
  std::string why;
};

//! Loads the fields of `stage` into `data` (replacing them) when `file` exists, was written for `stage` and `key` by
//! this format version and is intact; otherwise leaves `data` untouched and says why. Never throws for a bad file
//! (truncated, bit-flipped, hostile sizes): the header and the payload are CRC-32 checked, every count is checked
//! against the remaining payload before allocating, enum values, image sizes and mesh indices are validated.
//! \throw psm::InvalidInput for an unknown stage name.
StageStateLoad read_stage_state(PipelineData& data, const std::string& stage, const std::filesystem::path& file,
                                const std::string& key);

}  // namespace psm
