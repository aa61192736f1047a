#include <catch2/catch.hpp>

#include <cmath>
#include <fstream>

#include "pipeline/errors.h"
#include "stages/ingest/read_exam.h"
#include "support/test_support.h"

using namespace psm;

namespace {

//! An oblique, anisotropic volume with distinct values: a rotation about an oblique axis.
Volume oblique_volume() {
  Grid g;
  g.size = {17, 13, 9};
  g.spacing_mm = {0.75, 0.8, 2.5};
  g.origin_mm = {-123.456, 78.9, -543.21};
  const double c = std::cos(0.35), s = std::sin(0.35), c2 = std::cos(-0.2), s2 = std::sin(-0.2);
  // R = Rz(0.35) * Rx(-0.2)
  g.direction = {{{c, -s * c2, s * s2}, {s, c * c2, -c * s2}, {0, s2, c2}}};
  Volume v(g);
  for (std::int64_t k = 0; k < 9; ++k)
    for (std::int64_t j = 0; j < 13; ++j)
      for (std::int64_t i = 0; i < 17; ++i) v.at(i, j, k) = static_cast<float>(i * 100 + j * 10 + k - 700);
  return v;
}

}  // namespace

TEST_CASE("volume formats round-trip geometry and values, oblique direction included", "[formats]") {
  const Volume v = oblique_volume();
  const auto dir = test::fresh_dir("formats");
  for (const std::string name : {"v.nii", "v.nii.gz", "v.nrrd", "v.mha", "v.mhd"}) {
    for (const StoredType type : {StoredType::Float32, StoredType::Int16}) {
      INFO(name << (type == StoredType::Int16 ? " int16" : " float32"));
      write_volume(v, dir / name, type);
      const Exam e = read_exam(dir / name, IngestOptions{});
      REQUIRE(e.image.grid.size == v.grid.size);
      // NIfTI keeps the sform in float32: sub-micrometre, not bit-exact
      const double tol = name.starts_with("v.nii") ? 1e-4 : 1e-9;
      for (int a = 0; a < 3; ++a) {
        REQUIRE(e.image.grid.spacing_mm[a] == Approx(v.grid.spacing_mm[a]).margin(tol));
        REQUIRE(e.image.grid.origin_mm[a] == Approx(v.grid.origin_mm[a]).margin(tol));
        for (int b = 0; b < 3; ++b) REQUIRE(e.image.grid.direction[a][b] == Approx(v.grid.direction[a][b]).margin(1e-5));
      }
      // the physical position of the far corner voxel agrees
      const Vec3 far{16, 12, 8};
      REQUIRE(norm(e.image.grid.index_to_lps(far) - v.grid.index_to_lps(far)) < 1e-3);
      REQUIRE(e.image.voxels == v.voxels);
      REQUIRE(e.info.modality == Modality::CT);  // min is -700 HU: looks like CT
      REQUIRE(e.info.modality_source == "intensity-heuristic");
    }
  }
}

TEST_CASE("masks round-trip and the modality option overrides the heuristic", "[formats]") {
  Volume v = oblique_volume();
  Mask m;
  m.grid = v.grid;
  for (float x : v.voxels) m.voxels.push_back(x > 0 ? 1 : 0);
  const auto dir = test::fresh_dir("formats-mask");
  write_mask(m, dir / "m.nii.gz");
  const Mask back = read_mask(dir / "m.nii.gz");
  REQUIRE(back.voxels == m.voxels);
  write_volume(v, dir / "v.nrrd");
  IngestOptions o;
  o.modality = Modality::MR;
  const Exam e = read_exam(dir / "v.nrrd", o);
  REQUIRE(e.info.modality == Modality::MR);
  REQUIRE(e.info.modality_source == "option");
}

TEST_CASE("NIfTI scl_slope / scl_inter are applied (stored int16 -> real values)", "[formats]") {
  Grid g;
  g.size = {6, 5, 4};
  g.spacing_mm = {1.0, 1.5, 2.0};
  Volume v(g);
  for (std::size_t i = 0; i < v.voxels.size(); ++i) v.voxels[i] = static_cast<float>(static_cast<int>(i) * 3 - 40);
  const auto dir = test::fresh_dir("formats-rescale");
  write_volume(v, dir / "r.nii", StoredType::Int16);
  {  // patch scl_slope = 2, scl_inter = -1024 into the 348-byte header (offsets 112 and 116, little endian floats)
    std::fstream f(dir / "r.nii", std::ios::in | std::ios::out | std::ios::binary);
    const float slope = 2.0f, inter = -1024.0f;
    f.seekp(112);
    f.write(reinterpret_cast<const char*>(&slope), 4);
    f.write(reinterpret_cast<const char*>(&inter), 4);
  }
  const Exam e = read_exam(dir / "r.nii", {});
  for (std::size_t i = 0; i < v.voxels.size(); ++i) REQUIRE(e.image.voxels[i] == 2.0f * v.voxels[i] - 1024.0f);
}

TEST_CASE("MetaImage with one data file per slice (ElementDataFile pattern) is read, a missing slice is refused",
          "[formats]") {
  const auto dir = test::fresh_dir("formats_pattern");
  const std::string header = "ObjectType = Image\nNDims = 3\nDimSize = 3 2 4\nElementType = MET_SHORT\n"
                             "ElementSpacing = 1 1 2\nElementByteOrderMSB = False\n";
  for (int k = 0; k < 4; ++k) {
    char name[32];
    std::snprintf(name, sizeof name, "slice%03d.raw", 10 + 2 * k);
    std::ofstream raw(dir / name, std::ios::binary);
    for (int v = 0; v < 6; ++v) {
      const auto value = static_cast<std::int16_t>(100 * k + v);
      raw.write(reinterpret_cast<const char*>(&value), 2);
    }
  }
  std::ofstream(dir / "p.mhd") << header << "ElementDataFile = slice%03d.raw 10 16 2\n";
  const Exam e = read_exam(dir / "p.mhd", IngestOptions{});
  REQUIRE(e.image.grid.size == Index3{3, 2, 4});
  for (int k = 0; k < 4; ++k)
    for (int v = 0; v < 6; ++v) CHECK(e.image.at(v % 3, v / 3, k) == static_cast<float>(100 * k + v));

  std::filesystem::remove(dir / "slice014.raw");
  try {
    (void)read_exam(dir / "p.mhd", IngestOptions{});
    FAIL("a missing slice file was read");
  } catch (const IoError& err) {
    CHECK_THAT(err.what(), Catch::Contains("slice014.raw named by the pattern of") &&
                               Catch::Contains("does not exist or is not a regular file"));
  }
  // Without the step MetaIO divides by zero; with two conversions it would read garbage through sprintf.
  for (const std::string pattern : {"slice%03d.raw 10 16", "slice%03d%d.raw 10 16 2", "slice%s.raw 10 16 2"}) {
    INFO(pattern);
    std::ofstream(dir / "bad.mhd") << header << "ElementDataFile = " << pattern << "\n";
    try {
      (void)read_exam(dir / "bad.mhd", IngestOptions{});
      FAIL("a malformed pattern was read");
    } catch (const IoError& err) {
      CHECK_THAT(err.what(), Catch::Contains("malformed ElementDataFile pattern"));
    }
  }
}
