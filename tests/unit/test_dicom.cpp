// DICOM series reading on synthetic series written by a third-party writer (ITK's GDCMImageIO, one file per slice):
// geometry and values against what was written and against ITK's own ImageSeriesReader, and every rejection path.
#include <gdcmImageReader.h>
#include <gdcmTrace.h>
#include <itkGDCMImageIO.h>
#include <itkGDCMSeriesFileNames.h>
#include <itkImage.h>
#include <itkImageFileWriter.h>
#include <itkImageSeriesReader.h>
#include <itkMetaDataObject.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "pipeline/errors.h"
#include "stages/ingest/read_exam.h"
#include "support/test_support.h"

namespace fs = std::filesystem;
using Catch::Contains;
using psm::operator+, psm::operator-, psm::operator*;  // Vec3 is a std::array: no ADL into psm

namespace {

//! A synthetic series: slice k of `count` sits at position(k); defaults give a regular stack along the normal.
struct SeriesSpec {
  int nx = 32, ny = 24, nz = 10;
  double col_spacing_mm = 0.7;  //!< between columns, i.e. along the row direction (ITK spacing[0])
  double row_spacing_mm = 0.9;  //!< between rows, along the column direction (ITK spacing[1])
  double step_mm = 1.5;
  psm::Vec3 origin{-100.25, 50.5, 30.125};
  psm::Vec3 row{1, 0, 0}, col{0, 1, 0};
  std::string modality = "CT";
  std::string series_uid = "1.2.826.0.1.3680043.2.1125.9.1";
  double intercept = -1024.0;
  std::function<psm::Vec3(const SeriesSpec&, int)> position;  //!< default: origin + k * step * normal
  std::function<std::string(int)> file_name = [](int k) {
    char name[32];
    std::snprintf(name, sizeof name, "slice_%03d.dcm", k);
    return std::string(name);
  };
};

psm::Vec3 normal_of(const SeriesSpec& s) { return psm::cross(s.row, s.col); }

psm::Vec3 position_of(const SeriesSpec& s, int k) {
  return s.position ? s.position(s, k) : s.origin + (k * s.step_mm) * normal_of(s);
}

//! The real-world value (HU) written at voxel (i, j, k); stored = value - intercept.
std::int16_t hu_value(int i, int j, int k) {
  return static_cast<std::int16_t>(-1000 + 7 * i + 13 * j + 101 * k + (i * j) % 17);
}

std::string ds(const std::vector<double>& v) {
  std::string s;
  char buf[64];
  for (double x : v) {
    std::snprintf(buf, sizeof buf, "%.10g", x);
    if (!s.empty()) s += '\\';
    s += buf;
  }
  return s;
}

using Slice2 = itk::Image<std::int16_t, 2>;

void put(itk::MetaDataDictionary& d, const std::string& key, const std::string& value) {
  itk::EncapsulateMetaData<std::string>(d, key, value);
}

//! Writes slice k of the series into dir with ITK's GDCMImageIO; returns its path.
fs::path write_slice(const fs::path& dir, const SeriesSpec& s, int k, int instance) {
  auto image = Slice2::New();
  Slice2::RegionType region;
  region.SetSize({static_cast<itk::SizeValueType>(s.nx), static_cast<itk::SizeValueType>(s.ny)});
  image->SetRegions(region);
  const double spacing[2] = {s.col_spacing_mm, s.row_spacing_mm};
  image->SetSpacing(spacing);
  image->Allocate();
  for (int j = 0; j < s.ny; ++j)
    for (int i = 0; i < s.nx; ++i) image->SetPixel({i, j}, hu_value(i, j, k));

  itk::MetaDataDictionary& d = image->GetMetaDataDictionary();
  const psm::Vec3 p = position_of(s, k);
  put(d, "0008|0060", s.modality);
  if (s.modality == "CT") put(d, "0008|0016", "1.2.840.10008.5.1.4.1.1.2");
  if (s.modality == "MR") put(d, "0008|0016", "1.2.840.10008.5.1.4.1.1.4");
  put(d, "0008|0018", s.series_uid + ".100." + std::to_string(k + 1));
  put(d, "0008|0070", "psmesh-test");
  put(d, "0008|103e", "synthetic " + s.modality);
  put(d, "0010|0020", "PSM-0001");
  put(d, "0020|000d", "1.2.826.0.1.3680043.2.1125.9.77");
  put(d, "0020|000e", s.series_uid);
  put(d, "0020|0013", std::to_string(instance));
  put(d, "0020|0032", ds({p[0], p[1], p[2]}));
  put(d, "0020|0037", ds({s.row[0], s.row[1], s.row[2], s.col[0], s.col[1], s.col[2]}));
  put(d, "0028|1052", ds({s.intercept}));
  put(d, "0028|1053", "1");

  gdcm::Trace::WarningOff();  // GDCM's writer warns about the photometric interpretation it adds itself
  auto io = itk::GDCMImageIO::New();
  io->KeepOriginalUIDOn();
  auto writer = itk::ImageFileWriter<Slice2>::New();
  writer->SetImageIO(io);
  writer->SetInput(image);
  const fs::path file = dir / s.file_name(k);
  writer->SetFileName(file.string());
  writer->Update();
  return file;
}

//! Writes the whole series, slices in `order` (default 0..nz-1); returns the files indexed by slice k.
std::vector<fs::path> write_series(const fs::path& dir, const SeriesSpec& s, std::vector<int> order = {}) {
  if (order.empty()) {
    order.resize(static_cast<std::size_t>(s.nz));
    std::iota(order.begin(), order.end(), 0);
  }
  std::vector<fs::path> files(static_cast<std::size_t>(s.nz));
  for (std::size_t n = 0; n < order.size(); ++n)
    files[static_cast<std::size_t>(order[n])] = write_slice(dir, s, order[n], static_cast<int>(n) + 1);
  return files;
}

psm::Vec3 rotate(const psm::Vec3& v, double about_z_deg, double about_x_deg) {
  const double a = about_z_deg * M_PI / 180.0, b = about_x_deg * M_PI / 180.0;
  const psm::Vec3 x{v[0], std::cos(b) * v[1] - std::sin(b) * v[2], std::sin(b) * v[1] + std::cos(b) * v[2]};
  return {std::cos(a) * x[0] - std::sin(a) * x[1], std::sin(a) * x[0] + std::cos(a) * x[1], x[2]};
}

SeriesSpec oblique_ct() {
  SeriesSpec s;
  s.row = rotate({1, 0, 0}, 20, 20);
  s.col = rotate({0, 1, 0}, 20, 20);
  return s;
}

psm::Vec3 column(const psm::Mat3& m, int c) { return {m[0][c], m[1][c], m[2][c]}; }

//! Raw stored pixel values of one file, decoded by GDCM without rescale (int16 files only).
std::vector<std::int16_t> stored_values(const fs::path& file) {
  gdcm::ImageReader reader;
  reader.SetFileName(file.string().c_str());
  REQUIRE(reader.Read());
  const gdcm::Image& image = reader.GetImage();
  REQUIRE(image.GetPixelFormat().GetScalarType() == gdcm::PixelFormat::INT16);
  std::vector<std::int16_t> v(image.GetBufferLength() / sizeof(std::int16_t));
  REQUIRE(image.GetBuffer(reinterpret_cast<char*>(v.data())));
  return v;
}

}  // namespace

TEST_CASE("DICOM: oblique CT series has the written geometry and values", "[dicom]") {
  const fs::path dir = psm::test::fresh_dir("dicom-oblique");
  const SeriesSpec s = oblique_ct();
  const auto files = write_series(dir, s);
  const psm::Exam exam = psm::read_dicom_series(dir, {});
  const psm::Grid& g = exam.image.grid;

  REQUIRE(g.size == psm::Index3{s.nx, s.ny, s.nz});
  for (int a = 0; a < 3; ++a) REQUIRE(std::abs(g.origin_mm[a] - s.origin[a]) < 1e-4);
  REQUIRE(std::abs(g.spacing_mm[0] - s.col_spacing_mm) < 1e-6);
  REQUIRE(std::abs(g.spacing_mm[1] - s.row_spacing_mm) < 1e-6);
  REQUIRE(std::abs(g.spacing_mm[2] - s.step_mm) < 1e-4);
  const psm::Vec3 n = normal_of(s);
  for (int r = 0; r < 3; ++r) {
    REQUIRE(std::abs(g.direction[r][0] - s.row[r]) < 1e-6);
    REQUIRE(std::abs(g.direction[r][1] - s.col[r]) < 1e-6);
    REQUIRE(std::abs(g.direction[r][2] - n[r]) < 1e-6);
  }

  SECTION("physical position of a voxel = IPP of its slice + i*colspacing*row + j*rowspacing*col") {
    for (const psm::Index3& v : {psm::Index3{0, 0, 0}, {31, 0, 0}, {0, 23, 9}, {31, 23, 9}, {5, 17, 4}, {12, 3, 7}}) {
      const psm::Vec3 expected = position_of(s, static_cast<int>(v[2])) + (v[0] * s.col_spacing_mm) * s.row +
                                 (v[1] * s.row_spacing_mm) * s.col;
      const psm::Vec3 got = g.index_to_lps({double(v[0]), double(v[1]), double(v[2])});
      REQUIRE(psm::norm(got - expected) < 1e-4);
    }
  }

  SECTION("values are stored + intercept, as written") {
    for (const psm::Index3& v : {psm::Index3{0, 0, 0}, {31, 23, 9}, {5, 17, 4}, {12, 3, 7}, {30, 1, 2}})
      REQUIRE(exam.image.at(v[0], v[1], v[2]) == float(hu_value(int(v[0]), int(v[1]), int(v[2]))));
    for (int k : {0, 4, 9}) {
      const auto stored = stored_values(files[static_cast<std::size_t>(k)]);
      REQUIRE(stored.size() == std::size_t(s.nx * s.ny));
      for (int j = 0; j < s.ny; ++j)
        for (int i = 0; i < s.nx; ++i)
          REQUIRE(exam.image.at(i, j, k) == float(stored[std::size_t(i + s.nx * j)]) - 1024.0f);
    }
  }

  SECTION("exam info") {
    const psm::ExamInfo& info = exam.info;
    REQUIRE(info.format == "dicom");
    REQUIRE(info.modality == psm::Modality::CT);
    REQUIRE(info.stored_pixel_type == "int16");
    REQUIRE(info.rescale_slope == 1.0);
    REQUIRE(info.rescale_intercept == -1024.0);
    REQUIRE(info.series_instance_uid == s.series_uid);
    REQUIRE(info.study_instance_uid == "1.2.826.0.1.3680043.2.1125.9.77");
    REQUIRE(info.patient_id == "PSM-0001");
    REQUIRE(info.manufacturer == "psmesh-test");
    REQUIRE(info.series_description == "synthetic CT");
    REQUIRE(info.file_count == s.nz);
    REQUIRE(info.source_path == dir.string());
  }

  SECTION("matches ITK's GDCMSeriesFileNames + ImageSeriesReader") {
    using Volume3 = itk::Image<float, 3>;
    auto names = itk::GDCMSeriesFileNames::New();
    names->SetDirectory(dir.string());
    REQUIRE(names->GetSeriesUIDs().size() == 1);
    auto reader = itk::ImageSeriesReader<Volume3>::New();
    reader->SetImageIO(itk::GDCMImageIO::New());
    reader->SetFileNames(names->GetFileNames(names->GetSeriesUIDs().front()));
    reader->Update();
    const Volume3* itk_image = reader->GetOutput();
    const auto size = itk_image->GetLargestPossibleRegion().GetSize();
    for (int a = 0; a < 3; ++a) {
      REQUIRE(static_cast<std::int64_t>(size[a]) == g.size[a]);
      REQUIRE(std::abs(itk_image->GetOrigin()[a] - g.origin_mm[a]) < 1e-6);
      REQUIRE(std::abs(itk_image->GetSpacing()[a] - g.spacing_mm[a]) < 1e-6);
      for (int c = 0; c < 3; ++c) REQUIRE(std::abs(itk_image->GetDirection()[a][c] - g.direction[a][c]) < 1e-9);
    }
    const float* itk_voxels = itk_image->GetBufferPointer();
    REQUIRE(std::equal(exam.image.voxels.begin(), exam.image.voxels.end(), itk_voxels));
  }
}

TEST_CASE("DICOM: shuffled file names and write order still sort along the normal", "[dicom]") {
  const SeriesSpec plain = oblique_ct();
  const psm::Exam reference = psm::read_dicom_series(
      [&] {
        const auto d = psm::test::fresh_dir("dicom-sorted");
        write_series(d, plain);
        return d;
      }(),
      {});

  SeriesSpec s = oblique_ct();
  std::vector<int> order(static_cast<std::size_t>(s.nz));
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), std::mt19937(7));
  s.file_name = [order](int k) {  // names sort in neither slice nor instance order
    const auto pos = std::find(order.begin(), order.end(), k) - order.begin();
    return "IM" + std::to_string((pos * 7919 + 13) % 1000);
  };
  const fs::path dir = psm::test::fresh_dir("dicom-shuffled");
  fs::create_directories(dir / "sub");  // and half of them one folder down
  write_series(dir, s, order);
  for (std::size_t n = 0; n < order.size(); n += 2)
    fs::rename(dir / s.file_name(order[n]), dir / "sub" / s.file_name(order[n]));

  const psm::Exam exam = psm::read_dicom_series(dir, {});
  REQUIRE(exam.image.grid.size == reference.image.grid.size);
  for (int a = 0; a < 3; ++a) {
    REQUIRE(exam.image.grid.origin_mm[a] == reference.image.grid.origin_mm[a]);
    REQUIRE(exam.image.grid.spacing_mm[a] == Approx(reference.image.grid.spacing_mm[a]).epsilon(1e-12));
  }
  REQUIRE(exam.image.voxels == reference.image.voxels);
}

TEST_CASE("DICOM: slices stacked against the file order put k along +normal", "[dicom]") {
  SeriesSpec s;
  s.position = [](const SeriesSpec& spec, int k) {
    return spec.origin + ((spec.nz - 1 - k) * spec.step_mm) * normal_of(spec);
  };
  const fs::path dir = psm::test::fresh_dir("dicom-reversed");
  write_series(dir, s);
  const psm::Exam exam = psm::read_dicom_series(dir, {});
  REQUIRE(psm::norm(exam.image.grid.origin_mm - position_of(s, s.nz - 1)) < 1e-6);
  REQUIRE(column(exam.image.grid.direction, 2) == psm::Vec3{0, 0, 1});
  REQUIRE(exam.image.at(3, 4, 0) == float(hu_value(3, 4, s.nz - 1)));
  REQUIRE(exam.image.at(3, 4, s.nz - 1) == float(hu_value(3, 4, 0)));
}

TEST_CASE("DICOM: missing, uneven, duplicate and tilted slices are rejected", "[dicom]") {
  SECTION("missing slice") {
    const fs::path dir = psm::test::fresh_dir("dicom-missing");
    const auto files = write_series(dir, oblique_ct());
    fs::remove(files[4]);
    REQUIRE_THROWS_AS(psm::read_dicom_series(dir, {}), psm::InvalidDicom);
    REQUIRE_THROWS_WITH(psm::read_dicom_series(dir, {}), Contains("missing slice") && Contains("expected 1.5 mm"));
  }
  SECTION("uneven steps") {
    SeriesSpec s;
    s.position = [](const SeriesSpec& spec, int k) {
      return spec.origin + ((k * spec.step_mm) + (k == 6 ? 0.4 : 0.0)) * normal_of(spec);
    };
    const fs::path dir = psm::test::fresh_dir("dicom-uneven");
    write_series(dir, s);
    REQUIRE_THROWS_AS(psm::read_dicom_series(dir, {}), psm::InvalidDicom);
    REQUIRE_THROWS_WITH(psm::read_dicom_series(dir, {}), Contains("uneven") && Contains("1.9 mm"));
    psm::IngestOptions lenient;
    lenient.slice_step_tolerance_rel = 0.3;  // 0.4 mm of 1.5 mm is 27 %
    REQUIRE(psm::read_dicom_series(dir, lenient).image.grid.size[2] == s.nz);
  }
  SECTION("duplicate position") {
    SeriesSpec s;
    s.position = [](const SeriesSpec& spec, int k) {
      return spec.origin + ((k == 5 ? 4 : k) * spec.step_mm) * normal_of(spec);
    };
    const fs::path dir = psm::test::fresh_dir("dicom-duplicate");
    write_series(dir, s);
    REQUIRE_THROWS_AS(psm::read_dicom_series(dir, {}), psm::InvalidDicom);
    REQUIRE_THROWS_WITH(psm::read_dicom_series(dir, {}), Contains("duplicate slice position"));
  }
  SECTION("gantry tilt") {
    SeriesSpec s = oblique_ct();
    s.position = [](const SeriesSpec& spec, int k) {  // 10 degrees: each slice shifted along the row direction
      return spec.origin + (k * spec.step_mm) * normal_of(spec) +
             (k * spec.step_mm * std::tan(10 * M_PI / 180)) * spec.row;
    };
    const fs::path dir = psm::test::fresh_dir("dicom-tilt");
    write_series(dir, s);
    REQUIRE_THROWS_AS(psm::read_dicom_series(dir, {}), psm::InvalidDicom);
    REQUIRE_THROWS_WITH(psm::read_dicom_series(dir, {}), Contains("tilt") && Contains("10 deg"));
    psm::IngestOptions lenient;
    lenient.max_gantry_tilt_deg = 10.5;
    REQUIRE(psm::read_dicom_series(dir, lenient).image.grid.size[2] == s.nz);
  }
  SECTION("inconsistent orientation") {
    const fs::path dir = psm::test::fresh_dir("dicom-orientation");
    SeriesSpec s;
    write_series(dir, s);
    SeriesSpec rotated = s;
    rotated.row = rotate({1, 0, 0}, 5, 0);
    rotated.col = rotate({0, 1, 0}, 5, 0);
    write_slice(dir, rotated, 3, 4);  // overwrites slice 3
    REQUIRE_THROWS_AS(psm::read_dicom_series(dir, {}), psm::InvalidDicom);
    REQUIRE_THROWS_WITH(psm::read_dicom_series(dir, {}), Contains("inconsistent slice orientation"));
  }
  SECTION("inconsistent slice size") {
    const fs::path dir = psm::test::fresh_dir("dicom-slice-size");
    SeriesSpec s;
    write_series(dir, s);
    SeriesSpec smaller = s;
    smaller.nx = 16;
    write_slice(dir, smaller, 3, 4);
    REQUIRE_THROWS_WITH(psm::read_dicom_series(dir, {}), Contains("mixes slice sizes"));
  }
}

TEST_CASE("DICOM: a folder with two series needs --series", "[dicom]") {
  const fs::path dir = psm::test::fresh_dir("dicom-mixed");
  SeriesSpec ct;
  SeriesSpec mr;
  mr.modality = "MR";
  mr.series_uid = "1.2.826.0.1.3680043.2.1125.9.2";
  mr.nx = 20, mr.ny = 20, mr.nz = 6;
  mr.intercept = 0.0;
  mr.file_name = [](int k) { return "mr_" + std::to_string(k) + ".dcm"; };
  write_series(dir, ct);
  write_series(dir, mr);

  const auto series = psm::list_dicom_series(dir);
  REQUIRE(series.size() == 2);
  REQUIRE(series[0].series_instance_uid == ct.series_uid);
  REQUIRE(series[0].modality == "CT");
  REQUIRE(series[0].file_count == 10);
  REQUIRE(series[1].series_instance_uid == mr.series_uid);
  REQUIRE(series[1].description == "synthetic MR");
  REQUIRE(series[1].file_count == 6);

  REQUIRE_THROWS_AS(psm::read_dicom_series(dir, {}), psm::InvalidDicom);
  REQUIRE_THROWS_WITH(psm::read_dicom_series(dir, {}), Contains(ct.series_uid + " (CT, 'synthetic CT', 10 files)") &&
                                                           Contains(mr.series_uid + " (MR, 'synthetic MR', 6 files)") &&
                                                           Contains("--series UID"));
  psm::IngestOptions pick;
  pick.series_uid = mr.series_uid;
  const psm::Exam exam = psm::read_dicom_series(dir, pick);
  REQUIRE(exam.image.grid.size == psm::Index3{20, 20, 6});
  REQUIRE(exam.info.modality == psm::Modality::MR);
  REQUIRE(exam.info.file_count == 6);
  REQUIRE(exam.image.at(7, 9, 5) == float(hu_value(7, 9, 5)));

  pick.series_uid = "1.2.3.4";
  REQUIRE_THROWS_AS(psm::read_dicom_series(dir, pick), psm::InvalidDicom);
  REQUIRE_THROWS_WITH(psm::read_dicom_series(dir, pick), Contains("'1.2.3.4' is not in") && Contains(ct.series_uid));

  // the same through the CLI (README bad-input row "mixed DICOM series"): exit 7 and one line, then --series works
  const psm::Vec3 centre = mr.origin + psm::Vec3{7.0, 9.0, 4.5};
  const std::string seed = "organ:" + std::to_string(centre[0]) + "," + std::to_string(centre[1]) + "," +
                           std::to_string(centre[2]);
  const fs::path out = psm::test::fresh_dir("dicom-mixed-out") / "asset";
  const auto bad = psm::test::run_cli({"run", dir.string(), "--seed", seed, "-o", out.string(), "--quiet"});
  REQUIRE(bad.exit_code == static_cast<int>(psm::ExitCode::InvalidDicom));
  REQUIRE_THAT(bad.err, Catch::StartsWith("psmesh: error: ") && Contains("holds 2 DICOM series"));
  REQUIRE(std::count(bad.err.begin(), bad.err.end(), '\n') == 1);
  REQUIRE(!fs::exists(out));
  const auto good = psm::test::run_cli({"ingest", dir.string(), "--seed", seed, "-o", out.string(), "--quiet",
                                        "--series", mr.series_uid});
  INFO(good.err);
  REQUIRE(good.exit_code == 0);
  REQUIRE(fs::exists(out / "report.json"));
}

TEST_CASE("DICOM: empty, non-DICOM and nonexistent folders", "[dicom]") {
  const fs::path empty = psm::test::fresh_dir("dicom-empty");
  REQUIRE_THROWS_AS(psm::read_dicom_series(empty, {}), psm::InvalidDicom);
  REQUIRE_THROWS_WITH(psm::read_dicom_series(empty, {}), Contains("no DICOM files in " + empty.string()));
  std::ofstream(empty / "notes.txt") << "not a DICOM file\n";
  REQUIRE_THROWS_WITH(psm::read_dicom_series(empty, {}), Contains("no DICOM files in"));
  REQUIRE_THROWS_AS(psm::list_dicom_series(empty), psm::InvalidDicom);
  REQUIRE_THROWS_AS(psm::read_dicom_series(empty / "nope", {}), psm::InputNotFound);
  REQUIRE_THROWS_AS(psm::list_dicom_series(empty / "nope"), psm::InputNotFound);
}

TEST_CASE("DICOM: a non-DICOM file next to a series is ignored", "[dicom]") {
  const fs::path dir = psm::test::fresh_dir("dicom-with-junk");
  write_series(dir, SeriesSpec{});
  std::ofstream(dir / "README") << "scanner export\n";
  REQUIRE(psm::read_dicom_series(dir, {}).info.file_count == 10);
}

TEST_CASE("DICOM: modalities other than CT and MR are rejected by name", "[dicom]") {
  for (const std::string modality : {"US", "OT"}) {
    SeriesSpec s;
    s.modality = modality;
    s.intercept = 0.0;  // GDCM refuses rescale tags for these storage classes
    s.nz = 3;
    const fs::path dir = psm::test::fresh_dir("dicom-modality-" + modality);
    write_series(dir, s);
    REQUIRE_THROWS_AS(psm::read_dicom_series(dir, {}), psm::InvalidDicom);
    REQUIRE_THROWS_WITH(psm::read_dicom_series(dir, {}), Contains("modality '" + modality + "'"));
  }
}

TEST_CASE("DICOM: multi-frame files are rejected", "[dicom]") {
  using Image3 = itk::Image<std::int16_t, 3>;
  auto image = Image3::New();
  Image3::RegionType region;
  region.SetSize({16, 12, 5});
  image->SetRegions(region);
  image->Allocate();
  image->FillBuffer(100);
  put(image->GetMetaDataDictionary(), "0008|0060", "CT");
  auto writer = itk::ImageFileWriter<Image3>::New();
  writer->SetImageIO(itk::GDCMImageIO::New());
  writer->SetInput(image);
  const fs::path dir = psm::test::fresh_dir("dicom-multiframe");
  writer->SetFileName((dir / "volume.dcm").string());
  writer->Update();

  REQUIRE_THROWS_AS(psm::read_dicom_series(dir, {}), psm::InvalidDicom);
  REQUIRE_THROWS_WITH(psm::read_dicom_series(dir, {}), Contains("multi-frame") && Contains("NumberOfFrames 5"));
}
