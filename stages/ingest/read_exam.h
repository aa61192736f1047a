#pragma once
// Reading exams into psm::Exam (LPS mm, float intensities, rescale applied). ITK stays inside the .cpp files.
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "pipeline/volume.h"
#include "stages/ingest/ingest_options.h"

namespace psm {

//! Called once the exam's header is read and checked, with its grid and the stored bytes per voxel, before any voxel
//! is allocated (the memory budget of pipeline/limits.h); it throws to refuse the exam.
using ExamHeaderCheck = std::function<void(const Grid& grid, int stored_bytes_per_voxel)>;

//! Reads a NIfTI (.nii, .nii.gz), NRRD (.nrrd, .nhdr), MetaImage (.mha, .mhd) file or a DICOM series folder.
//! Geometry (origin, spacing, direction) is kept exactly as ITK reports it in LPS. Any scalar pixel type is converted
//! to float. \throw InputNotFound, IoError (unreadable, truncated, unknown format), InvalidExam (2-D, bad spacing,
//! non-scalar pixels), InvalidDicom (see read_dicom_series).
Exam read_exam(const std::filesystem::path& path, const IngestOptions& options, const ExamHeaderCheck& check = {});

//! Reads one image file (not DICOM). Same errors as read_exam.
Exam read_image_file(const std::filesystem::path& file, const IngestOptions& options,
                     const ExamHeaderCheck& check = {});

//! One DICOM series found in a folder.
struct DicomSeriesInfo {
  std::string series_instance_uid;
  std::string modality;
  std::string description;
  std::int64_t file_count = 0;
};

//! Lists the image series in a DICOM folder (recursively). \throw InputNotFound, InvalidDicom (no DICOM files).
std::vector<DicomSeriesInfo> list_dicom_series(const std::filesystem::path& folder);

//! Reads a DICOM series folder: picks options.series_uid (or the only series), sorts slices by position along the
//! slice normal, and rejects with InvalidDicom: an empty folder, several series without series_uid, an unknown
//! series_uid, missing slices or uneven slice steps (beyond slice_step_tolerance_rel), gantry tilt (beyond
//! max_gantry_tilt_deg), multi-frame files, and modalities other than CT/MR. Rescale slope/intercept are applied.
Exam read_dicom_series(const std::filesystem::path& folder, const IngestOptions& options,
                       const ExamHeaderCheck& check = {});

//! Voxel type written to disk. Int16 rounds to the nearest integer and clamps to [-32768, 32767] (CT HU).
enum class StoredType { Float32, Int16 };

//! Writes a volume with ITK (format from the extension: .nii, .nii.gz, .nrrd, .mha, .mhd; NRRD/MetaImage are
//! gzip-compressed), geometry exact. \throw OutputError when the file cannot be written.
void write_volume(const Volume& volume, const std::filesystem::path& file, StoredType type = StoredType::Float32);
void write_mask(const Mask& mask, const std::filesystem::path& file);

//! Reads a binary/label mask file on its own grid (for ground truth). \throw as read_image_file.
Mask read_mask(const std::filesystem::path& file);

}  // namespace psm
