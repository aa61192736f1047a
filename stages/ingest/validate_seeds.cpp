#include <algorithm>
#include <cmath>
#include <sstream>

#include "pipeline/errors.h"
#include "stages/ingest/read_seeds.h"

namespace psm {
namespace {

std::string lps_text(const Vec3& p) {
  std::ostringstream s;
  s.precision(2);
  s << std::fixed << "(" << p[0] << ", " << p[1] << ", " << p[2] << ") mm LPS";
  return s.str();
}

//! The LPS bounding box of the volume's outer faces, for messages.
std::string extent_text(const Grid& g) {
  Vec3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  for (int c = 0; c < 8; ++c) {
    const Vec3 ijk{(c & 1) ? g.size[0] - 0.5 : -0.5, (c & 2) ? g.size[1] - 0.5 : -0.5, (c & 4) ? g.size[2] - 0.5 : -0.5};
    const Vec3 p = g.index_to_lps(ijk);
    for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]);
  }
  std::ostringstream s;
  s.precision(1);
  s << std::fixed << "the volume spans x " << lo[0] << ".." << hi[0] << ", y " << lo[1] << ".." << hi[1] << ", z "
    << lo[2] << ".." << hi[2] << " mm LPS";
  return s.str();
}

double neighbourhood_mean(const Volume& v, const Vec3& ijk) {
  double sum = 0;
  int n = 0;
  const Index3 c{std::llround(ijk[0]), std::llround(ijk[1]), std::llround(ijk[2])};
  for (int dk = -1; dk <= 1; ++dk)
    for (int dj = -1; dj <= 1; ++dj)
      for (int di = -1; di <= 1; ++di) {
        const Index3 q{c[0] + di, c[1] + dj, c[2] + dk};
        bool inside = true;
        for (int a = 0; a < 3; ++a) inside = inside && q[a] >= 0 && q[a] < v.grid.size[a];
        if (!inside) continue;
        sum += v.at(q[0], q[1], q[2]);
        ++n;
      }
  return n ? sum / n : 0.0;
}

}  // namespace

void validate_seeds(const SeedSet& seeds, const Exam& exam, const IngestOptions& options) {
  if (total_seed_count(seeds) == 0) throw InvalidSeeds("no seeds given: pass --seeds FILE or --seed organ:x,y,z");
  const Grid& g = exam.image.grid;
  for (const auto& organ : seeds) {
    if (organ.points.empty()) throw InvalidSeeds("organ '" + organ.organ + "' has no seed points");
    for (const auto& s : organ.points) {
      const std::string who = "seed '" + s.label + "' of " + organ.organ + " at " + lps_text(s.lps_mm);
      if (!all_finite(s.lps_mm)) throw InvalidSeeds(who + " is NaN or infinite");
      const Vec3 ijk = g.lps_to_index(s.lps_mm);
      for (int a = 0; a < 3; ++a) {
        // distance from the seed to the volume's outer face along axis a, in mm (negative = outside)
        const double below = (ijk[a] + 0.5) * g.spacing_mm[a];
        const double above = (static_cast<double>(g.size[a]) - 0.5 - ijk[a]) * g.spacing_mm[a];
        const double inside_mm = std::min(below, above);
        if (inside_mm < 0) throw InvalidSeeds(who + " is outside the volume: " + extent_text(g));
        if (inside_mm < options.seed_border_margin_mm) {
          std::ostringstream m;
          m.precision(2);
          m << who << " is " << std::fixed << inside_mm << " mm from the volume border (ingest.seed_border_margin_mm = "
            << options.seed_border_margin_mm << ")";
          throw InvalidSeeds(m.str());
        }
      }
      if (exam.info.modality == Modality::CT) {
        const double mean = neighbourhood_mean(exam.image, ijk);
        if (mean < options.ct_air_threshold_hu) {
          std::ostringstream m;
          m << who << " is in air: mean intensity " << std::lround(mean) << " HU around it (below "
            << options.ct_air_threshold_hu << " HU, ingest.ct_air_threshold_hu)";
          if (exam.info.modality_source == "intensity-heuristic")
            m << "; the exam was taken for CT because its intensities go below -500: set ingest.modality=MR if it "
                 "is not";
          throw InvalidSeeds(m.str());
        }
      }
    }
  }
}

}  // namespace psm
