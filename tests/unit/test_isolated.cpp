// run_isolated (pipeline/isolated.h): a third-party reader in a child process. Its answer, its psm::Error and its
// death (an abort, a crash, an allocation over the cap) reach the caller as values or typed errors, and the caller's
// process is untouched. The DICOM reader's use of it is covered by tests/unit/test_fuzz_regressions.cpp (the GDCM
// assertions kept in fuzz/regressions/exam_dicom/).
#include <catch2/catch.hpp>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "pipeline/errors.h"
#include "pipeline/isolated.h"

using namespace psm;

namespace {
int g_touched = 0;  // written by a child: the parent's copy must not change
}

TEST_CASE("run_isolated returns the child's answer; its state and shared memory are its own", "[isolated]") {
  g_touched = 1;
  SharedBuffer shared(3 * sizeof(int));
  const std::string answer = run_isolated(
      [&] {
        g_touched = 42;
        int* p = static_cast<int*>(shared.data());
        p[0] = 7, p[1] = 8, p[2] = 9;
        return std::string("payload with \0 a NUL byte", 25);
      },
      {.what = "a test reader"});
  CHECK(answer == std::string("payload with \0 a NUL byte", 25));
  CHECK(g_touched == 1);  // the child's write stayed in the child
  const int* p = static_cast<const int*>(shared.data());
  CHECK((p[0] == 7 && p[1] == 8 && p[2] == 9));  // the shared buffer carries results back
  // a large answer (more than a pipe holds) arrives whole
  const std::string big = run_isolated([] { return std::string(3u << 20, 'x'); }, {.what = "a test reader"});
  CHECK(big.size() == (3u << 20));
}

TEST_CASE("run_isolated rethrows the child's psm::Error with its kind and message", "[isolated]") {
  auto throws = [](auto make) {
    return [make] { return run_isolated([make]() -> std::string { throw make(); }, {.what = "a test reader"}); };
  };
  CHECK_THROWS_AS(throws([] { return InvalidDicom("mixed series"); })(), InvalidDicom);
  CHECK_THROWS_WITH(throws([] { return InvalidDicom("mixed series"); })(), "mixed series");
  CHECK_THROWS_AS(throws([] { return InvalidExam("not greyscale"); })(), InvalidExam);
  CHECK_THROWS_AS(throws([] { return IoError("truncated"); })(), IoError);
  try {
    throws([] { return InvalidExam("x"); })();
    FAIL("no exception");
  } catch (const Error& e) {
    CHECK(e.code() == ExitCode::InvalidExam);
  }
  // another exception is a bug in the reader's wrapper: InternalError with its text
  CHECK_THROWS_AS(run_isolated([]() -> std::string { throw std::logic_error("oops"); }, {.what = "a test reader"}),
                  InternalError);
  CHECK_THROWS_WITH(run_isolated([]() -> std::string { throw std::logic_error("oops"); }, {.what = "a test reader"}),
                    Catch::Contains("unexpected exception in the reader: oops"));
}

TEST_CASE("a child that aborts or crashes is an IoError naming the cause; the caller lives on", "[isolated]") {
  const auto aborting = [] {
    std::fputs("reader.cxx:46: bool Read(): Assertion `0 && \"Should not happen\"' failed.\n", stderr);
    std::abort();
    return std::string();
  };
  CHECK_THROWS_AS(run_isolated(aborting, {.what = "reading the test headers"}), IoError);
  CHECK_THROWS_WITH(run_isolated(aborting, {.what = "reading the test headers"}),
                    Catch::StartsWith("reading the test headers failed: the reader was ended by signal 6") &&
                        Catch::Contains("an assertion or abort inside the third-party reader") &&
                        Catch::EndsWith("Assertion `0 && \"Should not happen\"' failed."));
  CHECK_THROWS_WITH(run_isolated(
                        [] {
                          std::raise(SIGSEGV);
                          return std::string();
                        },
                        {.what = "decoding the test pixels"}),
                    Catch::Contains("ended by signal 11"));
  CHECK_THROWS_WITH(run_isolated(
                        [] {
                          std::_Exit(5);
                          return std::string();
                        },
                        {.what = "decoding the test pixels"}),
                    Catch::Contains("exited with status 5 without an answer"));
  // and the caller's process still works
  CHECK(run_isolated([] { return std::string("ok"); }, {.what = "a test reader"}) == "ok");
}

TEST_CASE("an allocation over the child's memory cap ends the child, not the caller", "[isolated]") {
  if (!isolated_memory_cap_applies()) {
    WARN("sanitizer build: the memory cap is not applied (shadow memory counts against RLIMIT_DATA)");
    return;
  }
  const auto greedy = [] {
    std::vector<char> v(std::size_t{4} << 30, 1);  // 4 GiB, touched
    return std::to_string(v[12345]);
  };
  CHECK_THROWS_AS(run_isolated(greedy, {.what = "reading a hostile file", .memory_limit_mib = 64}), IoError);
  CHECK_THROWS_WITH(run_isolated(greedy, {.what = "reading a hostile file", .memory_limit_mib = 64}),
                    Catch::Contains("reading a hostile file failed: the reader ran out of memory"));
  // within the cap the same child works
  CHECK(run_isolated(
            [] {
              std::vector<char> v(std::size_t{16} << 20, 1);
              return std::to_string(v[12345]);
            },
            {.what = "reading a file", .memory_limit_mib = 64}) == "1");
}
