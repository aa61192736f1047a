#include "pipeline/seeds.h"

namespace psm {

std::size_t total_seed_count(const SeedSet& seeds) {
  std::size_t n = 0;
  for (const auto& o : seeds) n += o.points.size();
  return n;
}

}  // namespace psm
