// The TSan build's self-check: a deliberate data race that ThreadSanitizer must report. Hidden from the normal run
// ([.]); ctest runs it on its own and passes only when the report appears (tests/tsan/CMakeLists.txt), so a build
// that silently lost -fsanitize=thread, or TSAN_OPTIONS that hide reports, fails CI instead of passing everything.
#include <catch2/catch.hpp>
#include <thread>

namespace {

int unsynchronised = 0;  // written by two threads without a lock or an atomic: the race TSan must see

void bump() {
  for (int i = 0; i < 1000; ++i) unsynchronised = unsynchronised + 1;
}

}  // namespace

TEST_CASE("tsan self-check: an unsynchronised counter is reported as a data race", "[.][tsan_selfcheck]") {
  std::thread a(bump), b(bump);
  a.join();
  b.join();
  CHECK(unsynchronised > 0);
}
