// psmesh reads NIfTI voxels through ITK's ImageIO straight into its own buffer; this checks the result against ITK's
// ordinary ImageFileReader pipeline on every real exam and mask: same grid, same voxel values.
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkNiftiImageIOFactory.h>

#include <catch2/catch.hpp>
#include <filesystem>

#include "stages/ingest/read_exam.h"
#include "support/test_support.h"

namespace fs = std::filesystem;

TEST_CASE("real exams and masks: psmesh's reader equals ITK's ImageFileReader", "[data]") {
  itk::NiftiImageIOFactory::RegisterOneFactory();
  int files = 0;
  for (const auto& c : fs::directory_iterator(psm::test::data_dir())) {
    if (!fs::exists(c.path() / "image.nii.gz")) continue;
    for (const auto& f : fs::directory_iterator(c.path())) {
      const std::string name = f.path().filename().string();
      if (!name.ends_with(".nii.gz")) continue;
      INFO(f.path().string());
      using Image = itk::Image<float, 3>;
      auto reader = itk::ImageFileReader<Image>::New();
      reader->SetFileName(f.path().string());
      reader->Update();
      const Image* ref = reader->GetOutput();
      const psm::Exam exam = psm::read_exam(f.path(), {});
      const psm::Grid& g = exam.image.grid;
      for (unsigned a = 0; a < 3; ++a) {
        REQUIRE(g.size[a] == static_cast<std::int64_t>(ref->GetLargestPossibleRegion().GetSize()[a]));
        REQUIRE(g.origin_mm[a] == ref->GetOrigin()[a]);
        REQUIRE(g.spacing_mm[a] == ref->GetSpacing()[a]);
        for (unsigned b = 0; b < 3; ++b) REQUIRE(g.direction[a][b] == ref->GetDirection()[a][b]);
      }
      const float* p = ref->GetBufferPointer();
      std::size_t differ = 0;
      for (std::size_t i = 0; i < exam.image.voxels.size(); ++i) differ += exam.image.voxels[i] != p[i];
      REQUIRE(differ == 0);
      ++files;
    }
  }
  REQUIRE(files >= 20);
}
