// Replays every input of fuzz/regressions/<target>/ (the inputs that crashed a fuzz target before the fix, see
// fuzz/CMakeLists.txt) through the same entry point as the target, with the normal build: each must now end in a
// psm::Error of the expected kind whose message says what is wrong. A new regression file without an expectation
// below fails the test, so each one is looked at.
#include <catch2/catch.hpp>

#include <algorithm>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "fuzz/fuzz_inputs.h"
#include "pipeline/cli/batch_manifest.h"
#include "pipeline/config.h"
#include "pipeline/errors.h"
#include "psmesh/version.h"
#include "stages/ingest/read_exam.h"
#include "stages/ingest/read_seeds.h"
#include "support/test_support.h"

namespace {

namespace fs = std::filesystem;

struct Expected {
  psm::ExitCode code;
  std::string message_part;  //!< a substring the error message must hold
};

struct Outcome {
  bool psm_error = false;
  psm::ExitCode code = psm::ExitCode::Ok;
  std::string message;
};

Outcome run(const std::function<void()>& f) {
  Outcome o;
  try {
    f();
  } catch (const psm::Error& e) {
    o.psm_error = true;
    o.code = e.code();
    o.message = e.what();
  }
  return o;
}

std::vector<fs::path> regression_files(const std::string& target) {
  const fs::path dir = fs::path(PSMESH_SOURCE_DIR) / "fuzz" / "regressions" / target;
  std::vector<fs::path> files;
  if (fs::is_directory(dir))
    for (const auto& e : fs::directory_iterator(dir))
      if (e.is_regular_file()) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  return files;
}

//! Replays each file of the target's regressions folder with `entry` (input bytes, fresh folder) and checks the
//! outcome against `expected` (by file name). Returns the number of files replayed.
std::size_t replay(const std::string& target, const std::map<std::string, Expected>& expected,
                   const std::function<void(const std::string& bytes, const fs::path& dir)>& entry) {
  const auto files = regression_files(target);
  for (const fs::path& file : files) {
    const std::string name = file.filename().string();
    INFO("fuzz/regressions/" << target << "/" << name);
    const auto it = expected.find(name);
    if (it == expected.end()) FAIL("no expectation for this regression file: add it to test_fuzz_regressions.cpp");
    const fs::path dir = psm::test::fresh_dir("fuzz_regression_" + target);
    const std::string bytes = psm::test::read_file(file);
    const Outcome o = run([&] { entry(bytes, dir); });
    INFO("message: " << o.message);
    REQUIRE(o.psm_error);
    CHECK(static_cast<int>(o.code) == static_cast<int>(it->second.code));
    CHECK(o.message.find(it->second.message_part) != std::string::npos);
    CHECK(o.message.size() < 2000);  // a clear one-liner, not the input echoed back
  }
  return files.size();
}

void write(const fs::path& file, const std::string& bytes) { psm::fuzz::write_bytes(file, bytes); }

}  // namespace

TEST_CASE("fuzz regressions: batch manifests", "[fuzz][batch]") {
  const std::map<std::string, Expected> expected{
      {"regex_stack_overflow_long_name.json", {psm::ExitCode::Config, "characters is too long (at most 200"}},
      {"stack_overflow_deep_exams_array.json", {psm::ExitCode::Config, "JSON nested deeper than 64 levels"}},
      {"stack_overflow_deep_set_array.json", {psm::ExitCode::Config, "JSON nested deeper than 64 levels"}},
  };
  const auto n = replay("batch_manifest", expected, [](const std::string& bytes, const fs::path& dir) {
    write(dir / "manifest.json", bytes);
    const psm::BatchManifest m = psm::read_batch_manifest(dir / "manifest.json");
    for (const auto& exam : m.exams) (void)psm::psmesh_run_arguments(exam);
  });
  CHECK(n == expected.size());
}

TEST_CASE("fuzz regressions: markups seed files", "[fuzz][seeds]") {
  const std::map<std::string, Expected> expected{
      {"type_error_control_point_not_object.json", {psm::ExitCode::InvalidSeeds, "control point 1 is not an object"}},
      {"type_error_coordinate_system_number.json",
       {psm::ExitCode::InvalidSeeds, "'coordinateSystem' must be a string, got number"}},
      {"type_error_name_array.json", {psm::ExitCode::InvalidSeeds, "'name' must be a string, got array"}},
      {"type_error_position_status_null.json",
       {psm::ExitCode::InvalidSeeds, "'positionStatus' must be a string, got null"}},
  };
  const auto n = replay("seeds_markups", expected, [](const std::string& bytes, const fs::path& dir) {
    write(dir / "seeds.mrk.json", bytes);
    (void)psm::read_markups_json(dir / "seeds.mrk.json");
  });
  CHECK(n == expected.size());
}

TEST_CASE("fuzz regressions: configuration files and overrides", "[fuzz][config]") {
  // As fuzz_config: the bytes as a config file (load_config_file), then each line as a --set override
  // (apply_override). Every call must end normally or in a psm::Error; the expected message is one of them.
  const std::map<std::string, Expected> expected{
      // flatten() recursed once per level: SIGSEGV
      {"stack_overflow_deep_nesting.json", {psm::ExitCode::Config, "nested deeper than"}},
      // Param::set's message dumped the invalid UTF-8 choice: nlohmann type_error.316 escaped
      {"type_error_316_invalid_utf8_override.txt",
       {psm::ExitCode::Config, "parameter 'segment.features_profile' = \"thesis"}},
      // find_param's "did you mean" took tens of seconds on a 4 kB key (edit distances in the sort comparator)
      {"slow_edit_distance_long_key.txt", {psm::ExitCode::Config, "unknown parameter 'preprocess.xxxx"}},
  };
  const auto files = regression_files("config");
  for (const fs::path& file : files) {
    const std::string name = file.filename().string();
    INFO("fuzz/regressions/config/" << name);
    const auto it = expected.find(name);
    if (it == expected.end()) FAIL("no expectation for this regression file: add it to test_fuzz_regressions.cpp");
    const fs::path dir = psm::test::fresh_dir("fuzz_regression_config");
    const std::string bytes = psm::test::read_file(file);
    write(dir / "config.json", bytes);
    std::vector<Outcome> outcomes;
    outcomes.push_back(run([&] {
      psm::Config config;
      psm::load_config_file(config, dir / "config.json");
    }));
    psm::Config overridden;
    for (std::string_view line : psm::fuzz::split_parts(bytes, "\n", 64))
      outcomes.push_back(run([&] { psm::apply_override(overridden, std::string(line)); }));
    const auto match = std::find_if(outcomes.begin(), outcomes.end(), [&](const Outcome& o) {
      return o.psm_error && o.message.find(it->second.message_part) != std::string::npos;
    });
    REQUIRE(match != outcomes.end());
    CHECK(static_cast<int>(match->code) == static_cast<int>(it->second.code));
    CHECK(match->message.size() < 2000);
  }
  CHECK(files.size() == expected.size());
}

TEST_CASE("fuzz regressions: exam files", "[fuzz][exam]") {
  // As fuzz_exam_*: the bytes become files as the target writes them, read with the header check of a real run.
  auto read = [](const fs::path& file) {
    (void)psm::read_image_file(file, psm::IngestOptions{}, psm::fuzz::exam_header_check);
  };
  SECTION("NIfTI") {
    const std::map<std::string, Expected> expected{
        // ITK's NIfTI reader abort()ed the process in vnl_svd on the NaN sform
        {"vnl_abort_nan_srow.nii", {psm::ExitCode::InvalidExam, "non-finite or implausible NIfTI srow[0]"}},
        // the same abort through a header whose sizeof_hdr is damaged (niftilib reads it anyway), a NaN in the srow
        {"vnl_abort_bad_sizeof_hdr.bin", {psm::ExitCode::InvalidExam, "non-finite or implausible NIfTI srow[9]"}},
    };
    const auto n = replay("exam_nifti", expected, [&](const std::string& bytes, const fs::path& dir) {
      read(psm::fuzz::nifti_input(dir, bytes));
    });
    CHECK(n == expected.size());
  }
  SECTION("NRRD") {
    const std::map<std::string, Expected> expected{
        // leaked inside ITK's NrrdIO on the error path (suppressed in fuzz/lsan.supp); the error itself is clear
        {"nrrdio_leak_bad_data.nrrd", {psm::ExitCode::InputUnreadable, "cannot be read (truncated or corrupt?)"}},
        // 3037000500 x 3037000500 x 1 overflowed Grid::voxel_count() in the header check (UBSan), then the allocation
        {"ubsan_voxel_count_overflow.nrrd",
         {psm::ExitCode::InvalidExam, "header announces 3037000500 x 3037000500 x 1 voxels (more than 2^40)"}},
        // NrrdIO quoted this 1228-character field line into its 1 KiB error buffer: stack smashing (abort)
        {"nrrdio_stack_smash_long_field_line.nrrd",
         {psm::ExitCode::InputUnreadable, "has an NRRD header line 3 of 1228 characters (at most 400"}},
    };
    const auto n = replay("exam_nrrd", expected, [&](const std::string& bytes, const fs::path& dir) {
      read(psm::fuzz::nrrd_input(dir, bytes));
    });
    CHECK(n == expected.size());
  }
  SECTION("MetaImage") {
    // Found in ITK's MetaIO, which read MetaImage files until psmesh got its own reader (read_metaimage.cpp); each is
    // now refused by that reader's strict header parsing, most of them at the first malformed line.
    const std::map<std::string, Expected> expected{
        // MetaIO leaked on the error path of a missing data file
        {"metaio_leak_missing_data_file.mhd", {psm::ExitCode::InputUnreadable, "ation = RAI named by"}},
        // MetaIO divided by the pattern's step 0: SIGFPE
        {"metaio_fpe_data_file_pattern_step.mha",
         {psm::ExitCode::InputUnreadable, "header line 3 that is not 'Name = Value': 'BinaryDa-q 0 1 0'"}},
        // GetComponentSize() threw an itk::ExceptionObject out of read_image_file (ElementType unknown)
        {"itk_exception_unknown_component_type.mha", {psm::ExitCode::InvalidExam, "has an unknown voxel type"}},
        // MetaIO read NDims as 1e308 and looped that many times: a hang (libFuzzer timeout)
        {"metaio_hang_ndims_1e308.mha",
         {psm::ExitCode::InputUnreadable, "has a control character in its MetaImage header line 6"}},
        // DimSize 4000000000 x ... (MetaIO kept ints: 2^31 each) overflowed Grid::voxel_count() in the header check
        {"ubsan_voxel_count_overflow.mha",
         {psm::ExitCode::InvalidExam, "header announces 4000000000 x 4000000000 x 4000000000 voxels (more than 2^40)"}},
        // "ElementDataFile = \0\0LOCAL" named the folder itself: MetaIO asked for a 2^63-byte buffer
        {"asan_alloc_nul_data_file_name.mha",
         {psm::ExitCode::InputUnreadable, "has a control character in its MetaImage header line 12"}},
        // compressed, no well-formed ElementDataFile line: the same allocation
        {"asan_alloc_compressed_broken_data_file_line.mha",
         {psm::ExitCode::InputUnreadable, "header line 3 that is not 'Name = Value': 'BinarzData ? True'"}},
        // a 273-character field name: MetaIO strcpy()s unknown field names into a 255-byte buffer (fortify abort)
        {"metaio_abort_long_field_name.mha",
         {psm::ExitCode::InputUnreadable, "has a control character in its MetaImage header line 3"}},
        // CompressedData = True without CompressedDataSize: MetaIO took the stream's length, -1, as the data's size
        {"asan_alloc_compressed_without_size.mha",
         {psm::ExitCode::InputUnreadable, "header line 8 that is not 'Name = Value': 'NDims CAL'"}},
        // a pattern without its step ("LIS% 2  2"): MetaIO divided by zero (SIGFPE)
        {"metaio_fpe_pattern_without_step.mha",
         {psm::ExitCode::InputUnreadable, "header line 6 that is not 'Name = Value': 'ElementDataFil 1'"}},
        // a line without '=' made MetaIO take the next line's value for it, hiding an ElementDataFile line (SIGFPE)
        {"metaio_fpe_hidden_data_file_line.mha",
         {psm::ExitCode::InputUnreadable, "header line 3 that is not 'Name = Value': 'BinaomicalOrielor"}},
    };
    const auto n = replay("exam_mha", expected, [&](const std::string& bytes, const fs::path& dir) {
      read(psm::fuzz::mha_input(dir, bytes));
    });
    CHECK(n == expected.size());
  }
  SECTION("DICOM") {
    const std::map<std::string, Expected> expected{
        // GDCM allocated the 1.3 GB an element of this 1.8 KB file declares
        {"gdcm_oom_huge_value_length.bin", {psm::ExitCode::InputUnreadable, "declares 1296255300 bytes"}},
        // GDCM read on as implicit VR and allocated (and zeroed) the declared lengths: over 10 s per input
        {"gdcm_timeout_explicit_implicit_length.bin", {psm::ExitCode::InputUnreadable, "declares 3760206080 bytes"}},
        {"gdcm_slow_unit_length.bin", {psm::ExitCode::InputUnreadable, "declares 1114152 bytes"}},
        // a lying length after the pixel data: gdcm::ImageReader's retry hit assert(is.good()) and abort()ed
        {"gdcm_assert_lying_length_after_pixel_data.bin", {psm::ExitCode::InputUnreadable, "declares 17965 bytes"}},
        // VR "SI" in the file meta information: gdcm::ReadExplicitDataElement's assert(0 && "Should not happen")
        {"gdcm_assert_unknown_meta_vr.bin",
         {psm::ExitCode::InputUnreadable, "unknown value representation 'SI' in its file meta information"}},
        // a file that ends inside its meta group: the same assert in gdcm::ReadExplicitDataElement
        {"gdcm_assert_truncated_meta.bin", {psm::ExitCode::InputUnreadable, "ends inside its file meta information"}},
        // VR "MR" in a data set: gdcm::Scanner read on misaligned and allocated the 1.5 GB that the bytes "0.7\\" of a
        // later value spell as a length (three files; each one alone read fine)
        {"gdcm_scanner_oom_unknown_vr.bin",
         {psm::ExitCode::InputUnreadable, "unknown value representation 'MR' in element (0020,0032)"}},
        // GDCM's "VR16bits" retry on a buggy file: assert(0 && "Should not happen") in VR16ExplicitDataElement, now
        // inside the child process that reads the headers (pipeline/isolated.h)
        {"gdcm_assert_vr16_fallback.bin", {psm::ExitCode::InputUnreadable, "the reader was ended by signal 6"}},
    };
    const auto n = replay("exam_dicom", expected, [&](const std::string& bytes, const fs::path& dir) {
      (void)psm::read_dicom_series(psm::fuzz::dicom_input(dir, bytes), psm::IngestOptions{},
                                   psm::fuzz::exam_header_check);
    });
    CHECK(n == expected.size());
  }
}
