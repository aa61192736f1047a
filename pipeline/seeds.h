#pragma once
// Seed points: the user's clicks inside each organ, always stored in LPS millimetres.
#include <string>
#include <vector>

#include "pipeline/geometry.h"

namespace psm {

//! Frame of coordinates given by a user. Inside psmesh everything is LPS; RAS = (-x, -y, z) of LPS.
enum class Frame { LPS, RAS };

struct Seed {
  std::string label;  //!< e.g. "deepest", "1"
  Vec3 lps_mm{0, 0, 0};
};

struct OrganSeeds {
  std::string organ;  //!< e.g. "liver"
  std::vector<Seed> points;
  std::string source;  //!< file or "--seed" it came from
};

using SeedSet = std::vector<OrganSeeds>;

std::size_t total_seed_count(const SeedSet& seeds);

}  // namespace psm
