#include "stages/ingest/read_exam.h"

#include "pipeline/errors.h"

namespace psm {

Exam read_exam(const std::filesystem::path& path, const IngestOptions& options, const ExamHeaderCheck& check) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw InputNotFound("exam not found: " + path.string());
  if (std::filesystem::is_directory(path, ec)) return read_dicom_series(path, options, check);
  return read_image_file(path, options, check);
}

}  // namespace psm
