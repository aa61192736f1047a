#pragma once
// Fixtures for the assemble stage: small synthetic organs (a rounded box, intensity 100 on 0, partial-volume edges,
// light Gaussian noise) with seeds placed so that 1, 2, 3 (a triple junction), 4 and 8 deformed quad-spheres meet
// inside the organ, deformed by the segment stage's deform() with the segment tests' options (side 16).
#include <string>
#include <vector>

#include "stages/segment/deform.h"

namespace psm::test {

struct ContactFixture {
  std::string name;
  double voxel_mm = 1.5;
  DeformResult deformed;  //!< one organ (0)
};

//! Names: "one", "two", "three_junction", "three_row", "four", "eight".
std::vector<std::string> contact_fixture_names();

//! Builds and deforms one fixture (cached per process: the same object on every call). \throw psm::InvalidInput for
//! an unknown name.
const ContactFixture& contact_fixture(const std::string& name);

}  // namespace psm::test
