// Where the real exams are: compiled into the real-exam test program only, which alone defines PSMESH_DATA_DIR.
#include <cstdlib>

#include "support/test_support.h"

namespace psm::test {

std::filesystem::path data_dir() {
  if (const char* env = std::getenv("PSMESH_DATA")) return env;
  return PSMESH_DATA_DIR;
}

}  // namespace psm::test
