// Writing volumes and masks through ITK. ITK translation unit (psmesh_itk).
#include <itkImageFileWriter.h>

#include <algorithm>
#include <cmath>
#include <mutex>

#include "pipeline/errors.h"
#include "stages/ingest/itk_io.h"
#include "stages/ingest/itk_volume.h"
#include "stages/ingest/read_exam.h"

namespace psm {
namespace {

template <class TImage>
void write_itk(const TImage* image, const std::filesystem::path& file) {
  itk_bridge::register_file_factories();
  std::error_code ec;
  if (file.has_parent_path() && !std::filesystem::is_directory(file.parent_path(), ec))
    throw OutputError("cannot write " + file.string() + ": folder does not exist");
  auto writer = itk::ImageFileWriter<TImage>::New();
  writer->SetFileName(file.string());
  writer->SetInput(image);
  writer->SetUseCompression(true);
  try {
    writer->Update();
  } catch (const itk::ExceptionObject& e) {
    throw OutputError("cannot write " + file.string() + ": " + itk_bridge::one_line(e));
  }
}

}  // namespace

void write_volume(const Volume& volume, const std::filesystem::path& file, StoredType type) {
  if (type == StoredType::Int16) {
    auto image = itk::Image<std::int16_t, 3>::New();
    itk_bridge::set_grid(image.GetPointer(), volume.grid);
    image->Allocate();
    std::transform(volume.voxels.begin(), volume.voxels.end(), image->GetBufferPointer(), [](float v) {
      return static_cast<std::int16_t>(std::clamp(std::lround(v), -32768L, 32767L));
    });
    write_itk(image.GetPointer(), file);
  } else {
    auto image = itk_bridge::to_itk<float>(volume);
    write_itk(image.GetPointer(), file);
  }
}

void write_mask(const Mask& mask, const std::filesystem::path& file) {
  auto image = itk_bridge::to_itk<std::uint8_t>(mask);
  write_itk(image.GetPointer(), file);
}

}  // namespace psm
