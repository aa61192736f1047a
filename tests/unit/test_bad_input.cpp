// The README's bad-input table, one test per row, through the real CLI: each gets a one-line error naming the
// problem and its own exit code, nothing crashes, and the previous good output folder is left exactly as it was.
#include <unistd.h>
#include <zlib.h>

#include <catch2/catch.hpp>
#include <cstring>
#include <fstream>

#include "fuzz/fuzz_inputs.h"
#include "pipeline/errors.h"
#include "pipeline/sha256.h"
#include "psmesh/version.h"
#include "stages/ingest/read_exam.h"
#include "support/test_support.h"

using namespace psm;
namespace fs = std::filesystem;

namespace {

struct Fixture {
  fs::path dir, exam, seeds, good_out;
  std::string good_hash;
};

//! A small CT-like exam (body of 40 HU in air), a seed file, and a good output folder from a successful run.
const Fixture& fixture() {
  static Fixture f = [] {
    Fixture x;
    x.dir = test::fresh_dir("bad-input-" + std::to_string(::getpid()));  // ctest runs cases in parallel processes
    Grid g;
    g.size = {48, 40, 16};
    g.spacing_mm = {1.0, 1.0, 2.0};
    g.origin_mm = {-24, -20, 0};
    Volume v(g, -1000.f);
    for (std::int64_t k = 2; k < 14; ++k)
      for (std::int64_t j = 5; j < 35; ++j)
        for (std::int64_t i = 5; i < 43; ++i) v.at(i, j, k) = 40.f;
    x.exam = x.dir / "exam.nii.gz";
    write_volume(v, x.exam, StoredType::Int16);
    x.seeds = x.dir / "organ_seeds.mrk.json";
    std::ofstream(x.seeds) << R"({"markups": [{"type": "Fiducial", "coordinateSystem": "LPS", "name": "organ_seeds",
      "controlPoints": [{"label": "a", "position": [0, 0, 14]}, {"label": "b", "position": [5, 3, 10]}]}]})";
    x.good_out = x.dir / "good";
    // The good asset only has to exist: the stages up to preprocess make one in a second, where a whole run takes
    // ten (and a minute under the sanitizers) in every one of these test processes.
    const auto r = test::run_cli({"preprocess", x.exam.string(), "--seeds", x.seeds.string(), "-o", x.good_out.string(),
                                  "--quiet", "--preprocess.smooth.iterations", "1"});
    if (r.exit_code != 0) FAIL("fixture run failed: " << r.err);
    x.good_hash = sha256_tree(x.good_out);
    return x;
  }();
  return f;
}

//! Runs `psmesh run` with `args` into the good output folder and checks the failure contract.
void expect_failure(std::vector<std::string> args, ExitCode code, const std::string& message_part) {
  const Fixture& f = fixture();
  args.insert(args.begin(), "run");
  args.insert(args.end(), {"-o", f.good_out.string(), "--quiet"});
  const auto r = test::run_cli(args);
  INFO("stderr: " << r.err);
  REQUIRE(r.exit_code == static_cast<int>(code));
  REQUIRE(r.err.rfind("psmesh: error: ", 0) == 0);
  REQUIRE(std::count(r.err.begin(), r.err.end(), '\n') == 1);  // one line
  REQUIRE_THAT(r.err, Catch::Contains(message_part));
  REQUIRE(sha256_tree(f.good_out) == f.good_hash);     // the previous good asset is untouched
  for (const auto& e : fs::directory_iterator(f.dir))  // and no staging folder is left behind
    REQUIRE(e.path().filename().string().find("psmesh-staging") == std::string::npos);
}

std::string mha_header(const std::string& ndims, const std::string& size, const std::string& spacing) {
  return "ObjectType = Image\nNDims = " + ndims + "\nDimSize = " + size +
         "\nElementType = MET_SHORT\nElementSpacing = " + spacing +
         "\nElementByteOrderMSB = False\nElementDataFile = LOCAL\n";
}

}  // namespace

TEST_CASE("bad input: missing exam file", "[bad-input]") {
  expect_failure({(fixture().dir / "nope.nii.gz").string(), "--seeds", fixture().seeds.string()},
                 ExitCode::InputNotFound, "exam not found");
}

TEST_CASE("bad input: truncated exam file", "[bad-input]") {
  const auto& f = fixture();
  const Volume v = read_exam(f.exam, {}).image;
  for (const std::string name : {"trunc.nii", "trunc.nii.gz", "trunc.nrrd", "trunc.mha"}) {
    INFO(name);
    const auto p = f.dir / name;
    write_volume(v, p);
    fs::resize_file(p, fs::file_size(p) * 2 / 3);
    expect_failure({p.string(), "--seeds", f.seeds.string()}, ExitCode::InputUnreadable, "truncated or corrupt");
  }
}

TEST_CASE("bad input: a truncated mask is reported as a mask, not as an exam", "[bad-input]") {
  const auto& f = fixture();
  Grid g;
  g.size = {20, 16, 12};
  Mask m(g, 0);
  for (std::int64_t k = 3; k < 9; ++k)
    for (std::int64_t j = 3; j < 13; ++j)
      for (std::int64_t i = 3; i < 17; ++i) m.at(i, j, k) = 1;
  for (const std::string name : {"mask_trunc.nii", "mask_trunc.nii.gz", "mask_trunc.mha"}) {
    INFO(name);
    const auto p = f.dir / name;
    write_mask(m, p);
    REQUIRE(read_mask(p).voxels == m.voxels);
    fs::resize_file(p, fs::file_size(p) - 8);  // the voxels' (or the compressed stream's) last bytes
    try {
      read_mask(p);
      FAIL("a truncated mask was read");
    } catch (const IoError& e) {
      const std::string what = e.what();
      INFO(what);
      CHECK_THAT(what, Catch::Contains("truncated or corrupt") && Catch::StartsWith("mask"));
      CHECK_THAT(what, !Catch::Contains("exam"));
    }
  }
}

TEST_CASE("bad input: a MetaImage header whose ElementDataFile names a folder or holds a control character, or whose compressed data are not a zlib stream",
          "[bad-input]") {
  const auto& f = fixture();
  const std::string header = mha_header("3", "4 3 2", "1 1 1");
  const std::string head = header.substr(0, header.find("ElementDataFile"));
  fs::create_directories(f.dir / "voxels.raw");  // a folder with a file's name
  test::write_file(f.dir / "folder.mhd", head + "ElementDataFile = voxels.raw\n");
  expect_failure({(f.dir / "folder.mhd").string(), "--seeds", f.seeds.string()}, ExitCode::InputUnreadable,
                 "voxels.raw named by " + (f.dir / "folder.mhd").string() + " is not a regular file");
  test::write_file(f.dir / "nul.mha", head + std::string("ElementDataFile = \0\0LOCAL\n", 26) + std::string(48, '\0'));
  expect_failure({(f.dir / "nul.mha").string(), "--seeds", f.seeds.string()}, ExitCode::InputUnreadable,
                 "has a control character in its MetaImage header line 7");
  // without CompressedDataSize the rest of the file is the stream: 48 zero bytes are not one
  test::write_file(f.dir / "no_size.mha",
                   head + "CompressedData = True\nElementDataFile = LOCAL\n" + std::string(48, '\0'));
  expect_failure({(f.dir / "no_size.mha").string(), "--seeds", f.seeds.string()}, ExitCode::InputUnreadable,
                 "the compressed voxels of " + (f.dir / "no_size.mha").string() +
                     " give 0 bytes, its header announces 48 (the stream stops: unknown compression method)");
}

TEST_CASE("bad input: unreadable exam file", "[bad-input]") {
  const auto& f = fixture();
  if (::geteuid() == 0) {
    // root reads any file whatever its mode; a folder that is not a DICOM series is the unreadable case here
    const auto p = f.dir / "empty.nii";
    test::write_file(p, "");
    expect_failure({p.string(), "--seeds", f.seeds.string()}, ExitCode::InputUnreadable, "empty");
  } else {
    const auto p = f.dir / "locked.nii.gz";
    fs::copy_file(f.exam, p, fs::copy_options::overwrite_existing);
    fs::permissions(p, fs::perms::none);
    expect_failure({p.string(), "--seeds", f.seeds.string()}, ExitCode::InputUnreadable, "cannot open");
  }
}

TEST_CASE("bad input: wrong format", "[bad-input]") {
  const auto& f = fixture();
  test::write_file(f.dir / "notes.nii.gz", "this is not an image\n");
  expect_failure({(f.dir / "notes.nii.gz").string(), "--seeds", f.seeds.string()}, ExitCode::InputUnreadable,
                 "not a readable NIfTI, NRRD or MetaImage file");
  test::write_file(f.dir / "photo.jpg", "\xff\xd8\xff\xe0 not really");
  expect_failure({(f.dir / "photo.jpg").string(), "--seeds", f.seeds.string()}, ExitCode::InputUnreadable,
                 "not a readable");
}

TEST_CASE("bad input: 2-D image", "[bad-input]") {
  const auto& f = fixture();
  test::write_file(f.dir / "slice.mha", mha_header("2", "4 4", "1 1") + std::string(32, '\0'));
  expect_failure({(f.dir / "slice.mha").string(), "--seeds", f.seeds.string()}, ExitCode::InvalidExam,
                 "2-D image, psmesh needs a 3-D volume");
}

TEST_CASE("bad input: zero, negative and NaN spacing", "[bad-input]") {
  const auto& f = fixture();
  for (const std::string bad : {"0", "-1"}) {
    INFO("spacing " << bad);
    const auto p = f.dir / ("spacing_" + bad + ".mha");
    test::write_file(p, mha_header("3", "4 4 4", "1 " + bad + " 1") + std::string(128, '\0'));
    expect_failure({p.string(), "--seeds", f.seeds.string()}, ExitCode::InvalidExam, "spacing");
  }
  // NRRD can say "nan" for an unknown spacing; MetaImage cannot even parse it
  for (const std::string bad : {"nan", "0", "-2"}) {
    INFO("nrrd spacing " << bad);
    const auto p = f.dir / ("spacing_" + bad + ".nrrd");
    test::write_file(p, "NRRD0004\ntype: short\ndimension: 3\nsizes: 4 4 4\nspacings: 1 " + bad +
                            " 1\nendian: little\nencoding: raw\n\n" + std::string(128, '\0'));
    expect_failure({p.string(), "--seeds", f.seeds.string()}, ExitCode::InvalidExam, "spacing");
  }
}

TEST_CASE("bad input: empty DICOM folder", "[bad-input]") {
  const auto& f = fixture();
  fs::create_directories(f.dir / "empty_dicom");
  expect_failure({(f.dir / "empty_dicom").string(), "--seeds", f.seeds.string()}, ExitCode::InvalidDicom,
                 "no DICOM files");
}

TEST_CASE("bad input: a DICOM folder whose file makes GDCM assert()", "[bad-input]") {
  // fuzz/regressions/exam_dicom/gdcm_assert_vr16_fallback.bin: two files; GDCM's header scan aborts on the first. It
  // runs in a child process (pipeline/isolated.h), so psmesh reports it in one line and leaves the asset alone.
  const auto& f = fixture();
  const std::string bytes =
      test::read_file(fs::path(PSMESH_SOURCE_DIR) / "fuzz/regressions/exam_dicom/gdcm_assert_vr16_fallback.bin");
  REQUIRE(bytes.size() > 100);
  const fs::path folder = psm::fuzz::dicom_input(f.dir / "gdcm_assert", bytes);
  expect_failure({folder.string(), "--seeds", f.seeds.string()}, ExitCode::InputUnreadable,
                 "reading the DICOM headers in " + folder.string() +
                     " failed: the reader was ended by signal 6 (Aborted, an assertion or abort inside the "
                     "third-party reader); the input is corrupt or not supported: ");
}

TEST_CASE("bad input: seeds outside the volume", "[bad-input]") {
  expect_failure({fixture().exam.string(), "--seed", "organ:0,0,500"}, ExitCode::InvalidSeeds, "outside the volume");
}

TEST_CASE("bad input: seed in air", "[bad-input]") {
  expect_failure({fixture().exam.string(), "--seed", "organ:-21,-17,14"}, ExitCode::InvalidSeeds, "in air");
  // The NIfTI exam says no modality: psmesh took it for CT by its intensities, and says how to correct that (an MR
  // stored with a negative offset goes below -500 too).
  expect_failure(
      {fixture().exam.string(), "--seed", "organ:-21,-17,14"}, ExitCode::InvalidSeeds,
      "the exam was taken for CT because its intensities go below -500: set ingest.modality=MR if it is not");
}

TEST_CASE("bad input: NaN seed and malformed seed argument", "[bad-input]") {
  expect_failure({fixture().exam.string(), "--seed", "organ:nan,0,10"}, ExitCode::InvalidSeeds, "not finite");
  expect_failure({fixture().exam.string(), "--seed", "organ:1,2"}, ExitCode::InvalidSeeds, "three");
}

TEST_CASE("bad input: unknown config key", "[bad-input]") {
  const auto& f = fixture();
  test::write_file(f.dir / "typo.json", R"({"preprocess": {"smooth": {"iteratons": 2}}})");
  expect_failure({f.exam.string(), "--seeds", f.seeds.string(), "--config", (f.dir / "typo.json").string()},
                 ExitCode::Config, "unknown parameter 'preprocess.smooth.iteratons'");
  expect_failure({f.exam.string(), "--seeds", f.seeds.string(), "--set", "ingest.bogus=1"}, ExitCode::Config,
                 "unknown parameter 'ingest.bogus'");
}

TEST_CASE("bad input: out-of-range parameter", "[bad-input]") {
  const auto& f = fixture();
  expect_failure({f.exam.string(), "--seeds", f.seeds.string(), "--preprocess.crop.margin_mm", "-5"}, ExitCode::Config,
                 "'preprocess.crop.margin_mm' = -5.0: out of range (allowed: [0, 1000], unit mm)");
}

TEST_CASE("bad input: output folder not writable", "[bad-input]") {
  const auto& f = fixture();
  std::vector<std::string> args{"run", f.exam.string(), "--seeds", f.seeds.string(), "--quiet", "-o"};
  fs::path ro = f.dir / "readonly";
  if (::geteuid() == 0) {
    ro = "/sys";  // root ignores permission bits; /sys refuses new entries to everyone
  } else {
    fs::create_directories(ro);
    fs::permissions(ro, fs::perms::owner_read | fs::perms::owner_exec);
  }
  args.push_back((ro / "asset").string());
  const auto r = test::run_cli(args);
  INFO(r.err);
  REQUIRE(r.exit_code == static_cast<int>(ExitCode::OutputError));
  REQUIRE_THAT(r.err, Catch::StartsWith("psmesh: error: output folder") && Catch::Contains("not writable"));
  REQUIRE(std::count(r.err.begin(), r.err.end(), '\n') == 1);
}

TEST_CASE("bad input: command-line usage errors", "[bad-input]") {
  const auto r = test::run_cli({"run", fixture().exam.string(), "--no-such-flag"});
  REQUIRE(r.exit_code == static_cast<int>(ExitCode::Usage));
  REQUIRE_THAT(r.err, Catch::Contains("usage error"));
  REQUIRE(test::run_cli({}).exit_code == static_cast<int>(ExitCode::Usage));
}

TEST_CASE("bad input: exam over the memory budget (--max-memory)", "[bad-input][limits]") {
  const auto& f = fixture();
  expect_failure({f.exam.string(), "--seeds", f.seeds.string(), "--max-memory", "1"}, ExitCode::ResourceLimit,
                 "would need an estimated");
}

namespace {

//! A NIfTI-1 header (352 bytes with the extension flag) of int16 voxels of size `dim`, 1 mm, scl_slope 1.
std::string nifti_header(std::int16_t ni, std::int16_t nj, std::int16_t nk) {
  std::string h(352, '\0');
  auto put = [&h](std::size_t off, const auto& v) { std::memcpy(&h[off], &v, sizeof v); };
  put(0, std::int32_t{348});
  const std::int16_t dim[8] = {3, ni, nj, nk, 1, 1, 1, 1};
  for (int a = 0; a < 8; ++a) put(40 + 2 * static_cast<std::size_t>(a), dim[a]);
  put(70, std::int16_t{4});                                                    // DT_INT16
  put(72, std::int16_t{16});                                                   // bitpix
  for (int a = 0; a < 8; ++a) put(76 + 4 * static_cast<std::size_t>(a), 1.f);  // pixdim
  put(108, 352.f);                                                             // vox_offset
  put(112, 1.f);                                                               // scl_slope
  h.replace(344, 4, std::string("n+1\0", 4));
  return h;
}

}  // namespace

TEST_CASE("bad input: a complete exam over the memory budget is refused from its header, before allocation",
          "[bad-input][limits]") {
  // A complete (sparse) 1024 x 1024 x 512 int16 NIfTI: every length check passes; read as float it would take 2 GiB
  // and the run an estimated 6 GiB or more. With a 2000 MiB budget the header alone refuses it.
  const auto& f = fixture();
  const fs::path big = f.dir / "big.nii";
  test::write_file(big, nifti_header(1024, 1024, 512));
  fs::resize_file(big, 352 + 1024ULL * 1024ULL * 512ULL * 2ULL);  // sparse: no disk used
  expect_failure({big.string(), "--seeds", f.seeds.string(), "--max-memory", "2000"}, ExitCode::ResourceLimit,
                 "would need an estimated");
  fs::remove(big);
}

TEST_CASE("bad input: a small .nii.gz whose header announces 16384 x 16384 x 64 voxels is refused as truncated",
          "[bad-input][limits]") {
  // 352 + 2^35 bytes announced; the gzip trailer holds the length modulo 2^32, i.e. 352, which matches. Deflate
  // cannot expand 100 bytes to 32 GiB, so psmesh counts the stream instead of trusting the trailer.
  const auto& f = fixture();
  const fs::path lying = f.dir / "lying.nii.gz";
  {
    const std::string h = nifti_header(16384, 16384, 64);
    gzFile gz = gzopen(lying.c_str(), "wb");
    REQUIRE(gz != nullptr);
    REQUIRE(gzwrite(gz, h.data(), static_cast<unsigned>(h.size())) == static_cast<int>(h.size()));
    REQUIRE(gzclose(gz) == Z_OK);
  }
  expect_failure({lying.string(), "--seeds", f.seeds.string()}, ExitCode::InputUnreadable, "truncated or corrupt");
}

TEST_CASE("bad input: a run over its time limit (--timeout) stops with nothing written", "[bad-input][limits]") {
  const auto& f = fixture();
  expect_failure({f.exam.string(), "--seeds", f.seeds.string(), "--timeout", "0.05"}, ExitCode::Timeout,
                 "longer than its time limit of 0.05 s (--timeout)");
}
