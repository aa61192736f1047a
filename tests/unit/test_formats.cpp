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

namespace {

//! n 16-bit values v0, v0+1, ... in the given byte order.
std::string shorts(int n, int v0, bool big_endian) {
  std::string s;
  for (int i = 0; i < n; ++i) {
    const auto v = static_cast<std::uint16_t>(v0 + i);
    const char lo = static_cast<char>(v & 0xff), hi = static_cast<char>(v >> 8);
    s += big_endian ? std::string{hi, lo} : std::string{lo, hi};
  }
  return s;
}

std::string refusal(const std::filesystem::path& p) {
  try {
    (void)read_exam(p, IngestOptions{});
  } catch (const Error& e) {
    return e.what();
  }
  return "(read without error)";
}

}  // namespace

TEST_CASE("MetaImage variants psmesh reads itself: byte order, HeaderSize, LIST, synonyms, 4-D, compressed without "
          "its size",
          "[formats]") {
  const auto dir = test::fresh_dir("formats_metaimage");
  const std::string grid = "NDims = 3\nDimSize = 3 2 2\n";
  SECTION("big-endian unsigned shorts after 5 skipped bytes, ElementSize for the spacing, Position for the offset") {
    test::write_file(dir / "be.raw", "JUNK!" + shorts(12, 1000, true));
    test::write_file(dir / "be.mhd", "ObjectType = Image\n" + grid +
                                         "ElementType = MET_USHORT\nElementSize = 0.5 0.25 3\nPosition = 1 -2 3.5\n"
                                         "BinaryDataByteOrderMSB = True\nHeaderSize = 5\nElementDataFile = be.raw\n");
    const Exam e = read_exam(dir / "be.mhd", IngestOptions{});
    CHECK(e.image.grid.spacing_mm == Vec3{0.5, 0.25, 3});
    CHECK(e.image.grid.origin_mm == Vec3{1, -2, 3.5});
    for (int v = 0; v < 12; ++v) CHECK(e.image.voxels[v] == 1000.0f + v);
    CHECK(e.info.stored_pixel_type == "unsigned_short");
    CHECK(e.info.format == "metaimage");
  }
  SECTION("HeaderSize = -1 takes the data from the file's end; 'Local' in any case; a 4-D header with one volume") {
    test::write_file(dir / "tail.raw", std::string(7, 'x') + shorts(12, -5, false));
    test::write_file(dir / "tail.mhd", grid + "ElementType = MET_SHORT\nHeaderSize = -1\nElementDataFile = tail.raw\n");
    const Exam e = read_exam(dir / "tail.mhd", IngestOptions{});
    for (int v = 0; v < 12; ++v) CHECK(e.image.voxels[v] == -5.0f + v);
    test::write_file(dir / "local.mha",
                     grid + "ElementType = MET_SHORT\nElementDataFile = Local\n" + shorts(12, 7, false));
    CHECK(read_exam(dir / "local.mha", IngestOptions{}).image.voxels[11] == 18.0f);
    // 4-D, the fourth axis of size 1; the direction of axis a is row a of the 4x4 TransformMatrix
    test::write_file(dir / "four.mha",
                     "NDims = 4\nDimSize = 3 2 2 1\nElementType = MET_SHORT\n"
                     "TransformMatrix = 0 1 0 0  -1 0 0 0  0 0 1 0  0 0 0 1\nElementSpacing = 1 2 3 9\n"
                     "ElementDataFile = LOCAL\n" +
                         shorts(12, 0, false));
    const Exam f = read_exam(dir / "four.mha", IngestOptions{});
    CHECK(f.image.grid.size == Index3{3, 2, 2});
    CHECK(f.image.grid.direction[1][0] == 1.0);   // axis i runs along +P
    CHECK(f.image.grid.direction[0][1] == -1.0);  // axis j along -L
    CHECK(norm(f.image.grid.index_to_lps({1, 1, 0}) - Vec3{-2, 1, 0}) < 1e-12);
  }
  SECTION("LIST: one file per slice, in the order listed") {
    test::write_file(dir / "b.raw", shorts(6, 600, false));
    test::write_file(dir / "a.raw", shorts(6, 100, false));
    test::write_file(dir / "list.mhd", grid + "ElementType = MET_SHORT\nElementDataFile = LIST 2D\nb.raw\n\na.raw\n");
    const Exam e = read_exam(dir / "list.mhd", IngestOptions{});
    CHECK(e.image.at(0, 0, 0) == 600.0f);
    CHECK(e.image.at(2, 1, 1) == 105.0f);
    test::write_file(dir / "short_list.mhd", grid + "ElementType = MET_SHORT\nElementDataFile = LIST\nb.raw\n");
    CHECK_THAT(refusal(dir / "short_list.mhd"), Catch::Contains("names 1 slice files for its 2 slices"));
  }
  SECTION("compressed without CompressedDataSize: the rest of the file is the stream") {
    Volume v(Grid{{4, 3, 2}, {0, 0, 0}, {1, 1, 1}, identity3()});
    for (std::size_t i = 0; i < v.voxels.size(); ++i) v.voxels[i] = static_cast<float>(i) - 3.5f;
    write_volume(v, dir / "z.mha");  // ITK's MetaIO writes it compressed
    std::string bytes = test::read_file(dir / "z.mha");
    const auto at = bytes.find("CompressedDataSize");
    REQUIRE(at != std::string::npos);
    bytes.erase(at, bytes.find('\n', at) + 1 - at);
    test::write_file(dir / "z_nosize.mha", bytes);
    CHECK(read_exam(dir / "z_nosize.mha", IngestOptions{}).image.voxels == v.voxels);
    bytes[bytes.size() - 10] ^= 0x5a;  // a corrupt stream (the adler32 or the data)
    test::write_file(dir / "z_corrupt.mha", bytes);
    CHECK_THAT(refusal(dir / "z_corrupt.mha"), Catch::Contains("truncated or corrupt"));
  }
  SECTION("malformed headers are refused with the line or field that is wrong") {
    const std::string tail = "ElementType = MET_SHORT\nElementDataFile = LOCAL\n" + shorts(12, 0, false);
    const std::vector<std::pair<std::string, std::string>> cases{
        {grid + "NDims = 3\n" + tail, "has the MetaImage field NDims twice (lines 1 and 3)"},
        {grid + "ElementSpacing 1 1 1\n" + tail, "header line 3 that is not 'Name = Value': 'ElementSpacing 1 1 1'"},
        {grid + "Offset = 0 0 0\nOrigin = 1 1 1\n" + tail, "has both Offset and Origin"},
        {grid + "ElementNumberOfChannels = 3\n" + tail, "has 3 components per voxel, psmesh needs scalar voxels"},
        {grid + "BinaryData = False\n" + tail, "stores its voxels as text (BinaryData = False)"},
        {"NDims = 3\nDimSize = 3 2\n" + tail, "has DimSize = '3 2' (expected 3 whole numbers >= 1)"},
        {"ObjectType = Mesh\n" + grid + tail, "is a MetaImage 'Mesh' object, not an Image"},
        {grid + "ElementSpacing = 1 nan 1\n" + tail, "has ElementSpacing = '1 nan 1' (expected 3 finite numbers)"},
        {grid + "TransformMatrix = 1 0 0 0 1 0 0 0\n" + tail, "has TransformMatrix = '1 0 0 0 1 0 0 0' (expected 9"},
        {grid + "TransformMatrix = 1 0 0 0 2 0 0 0 1\n" + tail, "direction column 1 is not a unit vector"},
        {grid + "ElementByteOrderMSB = maybe\n" + tail, "has ElementByteOrderMSB = 'maybe' (expected True or False)"},
        {grid + "ElementType = MET_SHORT\n", "has no 'ElementDataFile = ...' line"},
        {grid + "ElementType = MET_FLOAT_ARRAY\nElementDataFile = LOCAL\n", "has an unknown voxel type 'MET_FLOAT_ARRAY'"},
        // what crashed, hung or misled ITK's MetaIO (fuzz/regressions/exam_mha/ holds the fuzzer's inputs)
        {"NDims = 1e308\nDimSize = 3 2 2\n" + tail, "has NDims = '1e308' (expected a whole number from 1 to 16)"},
        {grid + std::string(273, 'A') + " = 1\n" + tail, "whose field name 'AAAA"},
        {grid + "ElementType = MET_SHORT\nElementDataFile = s%03d.raw 1 2 0\n", "malformed ElementDataFile pattern"},
        {grid + "CompressedData = True\nCompressedDataSize = 1000\n" + tail, "holds 24 bytes of compressed voxel data, "
                                                                            "its header announces 1000"},
        {grid + "ElementType = MET_SHORT\nElementDataFile = LOCAL\n" + shorts(11, 0, false),
         "holds 22 bytes of voxel data, its header announces 24"},
    };
    for (std::size_t n = 0; n < cases.size(); ++n) {
      INFO(cases[n].first.substr(0, cases[n].first.find("ElementDataFile")));
      const auto p = dir / ("bad" + std::to_string(n) + ".mha");
      test::write_file(p, cases[n].first);
      CHECK_THAT(refusal(p), Catch::Contains(cases[n].second));
    }
  }
}

TEST_CASE("NRRD: a field line over 400 characters is refused before ITK's NrrdIO sees it (it overflows a 1 KiB "
          "buffer quoting it), long comments and key:=value lines are read",
          "[formats]") {
  const auto dir = test::fresh_dir("formats_nrrd_lines");
  const std::string data(4 * 4 * 4 * 2, '\0');
  const std::string head = "NRRD0004\ntype: int16\ndimension: 3\nsizes: 4 4 4\nendian: little\n";
  test::write_file(dir / "long_notes.nrrd", head + "# " + std::string(5000, 'c') + "\nnote:=" + std::string(5000, 'v') +
                                                "\nencoding: raw\n\n" + data);
  CHECK(read_exam(dir / "long_notes.nrrd", IngestOptions{}).image.grid.size == Index3{4, 4, 4});
  test::write_file(dir / "long_field.nrrd", head + "encoding: " + std::string(1000, 't') + "\n\n" + data);
  CHECK_THAT(refusal(dir / "long_field.nrrd"),
             Catch::Contains("has an NRRD header line 6 of 1010 characters (at most 400 outside comments and key:=value "
                             "lines): 'encoding: tttt"));
}
