// The real Siemens CT series (20 JPEG 2000 lossless slices): geometry against case.json and ITK's series reader,
// the TotalSegmentator label file (NIfTI, LAS on disk) sampling the same physical points, and HU = stored - 1024.
#include <gdcmImageReader.h>
#include <itkGDCMImageIO.h>
#include <itkGDCMSeriesFileNames.h>
#include <itkImage.h>
#include <itkImageFileReader.h>
#include <itkImageSeriesReader.h>
#include <itkNiftiImageIO.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>
#include <vector>

#include "stages/ingest/read_exam.h"
#include "support/test_support.h"

namespace fs = std::filesystem;
using psm::operator+, psm::operator-, psm::operator*;  // Vec3 is a std::array: no ADL into psm

namespace {

fs::path case_dir() { return psm::test::data_dir() / "dicom_totalseg_example"; }

nlohmann::json case_json() { return nlohmann::json::parse(std::ifstream(case_dir() / "case.json")); }

psm::Vec3 vec3(const nlohmann::json& j) {
  return {j.at(0).get<double>(), j.at(1).get<double>(), j.at(2).get<double>()};
}

//! The series read once for all test cases (it is the slow part).
const psm::Exam& real_exam() {
  static const psm::Exam exam = [] {
    const auto start = std::chrono::steady_clock::now();
    psm::Exam e = psm::read_dicom_series(case_dir() / "series", {});
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    std::cout << "read_dicom_series(dicom_totalseg_example): " << ms << " ms\n";
    return e;
  }();
  return exam;
}

using Labels = itk::Image<int, 3>;

Labels::Pointer read_labels() {
  auto reader = itk::ImageFileReader<Labels>::New();
  reader->SetImageIO(itk::NiftiImageIO::New());
  reader->SetFileName((case_dir() / "labels_totalseg_v2.nii.gz").string());
  reader->Update();
  return reader->GetOutput();
}

psm::Vec3 lps_of(const Labels* labels, const Labels::IndexType& idx) {
  Labels::PointType p;
  labels->TransformIndexToPhysicalPoint(idx, p);
  return {p[0], p[1], p[2]};
}

//! Distance (mm) from a continuous index of `grid` to the nearest voxel centre.
double off_centre_mm(const psm::Grid& grid, const psm::Vec3& ijk) {
  double sq = 0;
  for (int a = 0; a < 3; ++a) sq += std::pow((ijk[a] - std::round(ijk[a])) * grid.spacing_mm[a], 2);
  return std::sqrt(sq);
}

psm::Vec3 rounded(const psm::Vec3& v) { return {std::round(v[0]), std::round(v[1]), std::round(v[2])}; }

}  // namespace

TEST_CASE("real DICOM: geometry, info and ITK agreement", "[dicom][data]") {
  const psm::Exam& exam = real_exam();
  const nlohmann::json info = case_json();
  const psm::Grid& g = exam.image.grid;
  REQUIRE(g.size == psm::Index3{512, 512, 20});
  REQUIRE(g.spacing_mm[0] == 0.9765625);
  REQUIRE(g.spacing_mm[1] == 0.9765625);
  REQUIRE(std::abs(g.spacing_mm[2] - info.at("slice_step_mm").get<double>()) < 1e-9);
  REQUIRE(g.direction == psm::identity3());

  // case.json's "first slice" is the first file / lowest InstanceNumber, the most superior slice (z = -766.5). Slices
  // are sorted along the normal (0,0,1), so it is k = 19 and the origin is the most inferior slice, 38 mm below.
  const psm::Vec3 first_file_ipp = vec3(info.at("first_slice_image_position_patient"));
  REQUIRE(psm::norm(g.index_to_lps({0, 0, 19}) - first_file_ipp) < 1e-9);
  REQUIRE(psm::norm(g.origin_mm - (first_file_ipp - psm::Vec3{0, 0, 38.0})) < 1e-9);

  REQUIRE(exam.info.format == "dicom");
  REQUIRE(exam.info.modality == psm::Modality::CT);
  REQUIRE(exam.info.stored_pixel_type == "uint16");
  REQUIRE(exam.info.rescale_slope == 1.0);
  REQUIRE(exam.info.rescale_intercept == info.at("rescale_intercept").get<double>());
  REQUIRE(exam.info.file_count == 20);
  REQUIRE(info.at("manufacturer").get<std::string>().rfind(exam.info.manufacturer, 0) == 0);
  REQUIRE(exam.info.series_instance_uid.empty());  // the anonymised export blanks the UIDs
  const auto series = psm::list_dicom_series(case_dir() / "series");
  REQUIRE(series.size() == 1);
  REQUIRE(series[0].modality == "CT");
  REQUIRE(series[0].file_count == 20);

  SECTION("same grid and voxels as ITK's GDCMSeriesFileNames + ImageSeriesReader") {
    using Volume3 = itk::Image<float, 3>;
    auto names = itk::GDCMSeriesFileNames::New();
    names->SetDirectory((case_dir() / "series").string());
    auto reader = itk::ImageSeriesReader<Volume3>::New();
    reader->SetImageIO(itk::GDCMImageIO::New());
    reader->SetFileNames(names->GetFileNames(names->GetSeriesUIDs().front()));
    reader->Update();
    const Volume3* itk_image = reader->GetOutput();
    for (int a = 0; a < 3; ++a) {
      REQUIRE(static_cast<std::int64_t>(itk_image->GetLargestPossibleRegion().GetSize()[a]) == g.size[a]);
      REQUIRE(itk_image->GetOrigin()[a] == g.origin_mm[a]);
      REQUIRE(std::abs(itk_image->GetSpacing()[a] - g.spacing_mm[a]) < 1e-9);
      for (int c = 0; c < 3; ++c) REQUIRE(itk_image->GetDirection()[a][c] == g.direction[a][c]);
    }
    REQUIRE(std::equal(exam.image.voxels.begin(), exam.image.voxels.end(), itk_image->GetBufferPointer()));
  }
}

TEST_CASE("real DICOM: the label file's voxel centres are the series' voxel centres", "[dicom][data]") {
  const psm::Grid& g = real_exam().image.grid;
  const Labels::Pointer labels = read_labels();
  const auto size = labels->GetLargestPossibleRegion().GetSize();
  REQUIRE(size[0] == 512);
  REQUIRE(size[1] == 512);
  REQUIRE(size[2] == 20);

  std::vector<Labels::IndexType> samples;
  for (int c = 0; c < 8; ++c) samples.push_back({(c & 1) ? 511 : 0, (c & 2) ? 511 : 0, (c & 4) ? 19 : 0});
  std::mt19937 rng(42);
  for (int n = 0; n < 400; ++n)
    samples.push_back({std::uniform_int_distribution<int>(0, 511)(rng), std::uniform_int_distribution<int>(0, 511)(rng),
                       std::uniform_int_distribution<int>(0, 19)(rng)});
  double worst_mm = 0;
  for (const auto& idx : samples) {
    const psm::Vec3 ijk = g.lps_to_index(lps_of(labels, idx));
    worst_mm = std::max(worst_mm, off_centre_mm(g, ijk));
    REQUIRE(off_centre_mm(g, ijk) < 0.01);
    REQUIRE(g.contains_index(rounded(ijk)));
  }
  std::cout << "label voxel centres vs DICOM voxel centres: max " << worst_mm << " mm over " << samples.size()
            << " voxels\n";
}

TEST_CASE("real DICOM: liver centroid from the labels and through the DICOM grid", "[dicom][data]") {
  const psm::Grid& g = real_exam().image.grid;
  const nlohmann::json liver = case_json().at("organs_in_labels").at("liver");
  const int value = liver.at("label_value").get<int>();
  const psm::Vec3 expected = vec3(liver.at("centroid_lps_mm"));
  const Labels::Pointer labels = read_labels();

  psm::Vec3 sum_labels{0, 0, 0}, sum_dicom{0, 0, 0};
  std::int64_t count = 0;
  double worst_mm = 0;
  const auto region = labels->GetLargestPossibleRegion();
  const auto size = region.GetSize();
  for (Labels::IndexValueType k = 0; k < Labels::IndexValueType(size[2]); ++k)
    for (Labels::IndexValueType j = 0; j < Labels::IndexValueType(size[1]); ++j)
      for (Labels::IndexValueType i = 0; i < Labels::IndexValueType(size[0]); ++i) {
        if (labels->GetPixel({i, j, k}) != value) continue;
        const psm::Vec3 p = lps_of(labels, {i, j, k});
        const psm::Vec3 ijk = g.lps_to_index(p);
        worst_mm = std::max(worst_mm, off_centre_mm(g, ijk));
        sum_labels = sum_labels + p;
        sum_dicom = sum_dicom + g.index_to_lps(rounded(ijk));
        ++count;
      }
  REQUIRE(count == liver.at("voxels").get<std::int64_t>());
  const psm::Vec3 c_labels = (1.0 / double(count)) * sum_labels, c_dicom = (1.0 / double(count)) * sum_dicom;
  std::cout << "liver centroid: labels (" << c_labels[0] << ", " << c_labels[1] << ", " << c_labels[2]
            << ") via DICOM grid (" << c_dicom[0] << ", " << c_dicom[1] << ", " << c_dicom[2]
            << "), worst liver voxel off-centre " << worst_mm << " mm\n";
  for (int a = 0; a < 3; ++a) {
    REQUIRE(std::abs(c_labels[a] - expected[a]) < 0.05);
    REQUIRE(std::abs(c_dicom[a] - expected[a]) < 0.05);
  }
}

TEST_CASE("real DICOM: HU are the independently decoded stored values + intercept", "[dicom][data]") {
  const psm::Exam& exam = real_exam();
  const psm::Grid& g = exam.image.grid;
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(case_dir() / "series")) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  REQUIRE(files.size() == 20);

  for (const fs::path& file : {files.front(), files[7], files.back()}) {
    gdcm::ImageReader reader;  // no rescale: the raw stored values, JPEG 2000 decoded by GDCM
    reader.SetFileName(file.string().c_str());
    REQUIRE(reader.Read());
    const gdcm::Image& image = reader.GetImage();
    REQUIRE(image.GetPixelFormat().GetScalarType() == gdcm::PixelFormat::UINT16);
    std::vector<std::uint16_t> stored(image.GetBufferLength() / 2);
    REQUIRE(stored.size() == 512u * 512u);
    REQUIRE(image.GetBuffer(reinterpret_cast<char*>(stored.data())));
    const double* o = image.GetOrigin();
    const psm::Vec3 ijk = g.lps_to_index({o[0], o[1], o[2]});
    const auto k = static_cast<std::int64_t>(std::lround(ijk[2]));
    REQUIRE(std::abs(ijk[0]) < 1e-9);
    REQUIRE(std::abs(ijk[1]) < 1e-9);
    REQUIRE(std::abs(ijk[2] - double(k)) < 1e-9);
    std::size_t mismatches = 0;
    for (std::int64_t j = 0; j < 512; ++j)
      for (std::int64_t i = 0; i < 512; ++i)
        if (exam.image.at(i, j, k) != float(stored[std::size_t(i + 512 * j)]) - 1024.0f) ++mismatches;
    REQUIRE(mismatches == 0);
  }
}
