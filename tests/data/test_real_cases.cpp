// The real cases in ../shared/data load with correct geometry: grids, axis codes, organ volumes and seed positions
// read through psmesh match each case.json, and the default preprocessing keeps every organ inside its ROI.
#include <catch2/catch.hpp>

#include <cmath>
#include <fstream>

#include <nlohmann/json.hpp>

#include "stages/ingest/read_exam.h"
#include "stages/ingest/read_seeds.h"
#include "stages/preprocess/preprocess.h"
#include "support/test_support.h"

using namespace psm;
namespace fs = std::filesystem;

namespace {

std::vector<fs::path> image_cases() {
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(test::data_dir()))
    if (fs::exists(e.path() / "case.json") && fs::exists(e.path() / "image.nii.gz")) out.push_back(e.path());
  std::sort(out.begin(), out.end());
  return out;
}

nlohmann::json case_json(const fs::path& dir) {
  std::ifstream in(dir / "case.json");
  return nlohmann::json::parse(in);
}

}  // namespace

TEST_CASE("real cases: the shared data folder holds the expected cases", "[data]") {
  const auto cases = image_cases();
  REQUIRE(cases.size() >= 5);
}

TEST_CASE("real cases: grid, axis codes, organ volumes and seeds match case.json", "[data]") {
  for (const auto& dir : image_cases()) {
    const auto cj = case_json(dir);
    INFO(dir.filename().string());
    const Exam exam = read_exam(dir / "image.nii.gz", IngestOptions{});
    const Grid& g = exam.image.grid;
    for (int a = 0; a < 3; ++a) {
      REQUIRE(g.size[a] == cj["shape"][a].get<std::int64_t>());
      REQUIRE(g.spacing_mm[a] == Approx(cj["spacing_mm"][a].get<double>()).epsilon(1e-4));
    }
    // axis codes name where each index axis points (RAS: i towards the patient's right = -x in LPS)
    const std::string ax = cj["axcodes"];
    for (int a = 0; a < 3; ++a) {
      const char c = ax[static_cast<std::size_t>(a)];
      const int world = (c == 'L' || c == 'R') ? 0 : (c == 'P' || c == 'A') ? 1 : 2;
      const double sign = (c == 'L' || c == 'P' || c == 'S') ? 1.0 : -1.0;
      REQUIRE(g.direction[world][a] == Approx(sign).margin(1e-3));
    }
    const bool is_ct = dir.filename().string().rfind("ct_", 0) == 0;
    REQUIRE(exam.info.modality == (is_ct ? Modality::CT : Modality::MR));

    for (const auto& [organ, info] : cj["organs"].items()) {
      INFO(organ);
      const Mask mask = read_mask(dir / info["mask"].get<std::string>());
      REQUIRE(mask.grid.size == g.size);
      std::int64_t count = 0;
      for (auto v : mask.voxels) count += v != 0;
      const double ml = count * g.spacing_mm[0] * g.spacing_mm[1] * g.spacing_mm[2] / 1000.0;
      REQUIRE(ml == Approx(info["volume_ml"].get<double>()).margin(0.06));
      const SeedSet seeds = read_seed_file(dir / info["seeds"].get<std::string>());
      REQUIRE(seeds.size() == 1);
      REQUIRE(seeds[0].organ == organ);
      REQUIRE(seeds[0].points.size() == info["seed_points"].size());
      for (std::size_t s = 0; s < seeds[0].points.size(); ++s) {
        const auto& expect = info["seed_points"][s];
        const Seed& seed = seeds[0].points[s];
        REQUIRE(seed.label == expect["label"].get<std::string>());
        // the seed's LPS position maps to the voxel case.json names (positions are rounded to 0.01 mm)
        const Vec3 ijk = g.lps_to_index(seed.lps_mm);
        for (int a = 0; a < 3; ++a) REQUIRE(ijk[a] == Approx(expect["ijk"][a].get<double>()).margin(0.02 / g.spacing_mm[a]));
        const auto& e = expect["ijk"];
        REQUIRE(mask.at(e[0].get<std::int64_t>(), e[1].get<std::int64_t>(), e[2].get<std::int64_t>()) != 0);
        // and back: the voxel centre's LPS position is the stored one
        const Vec3 p = g.index_to_lps({e[0].get<double>(), e[1].get<double>(), e[2].get<double>()});
        for (int a = 0; a < 3; ++a) REQUIRE(p[a] == Approx(expect["lps_mm"][a].get<double>()).margin(0.006));
      }
      REQUIRE_NOTHROW(validate_seeds(seeds, exam, IngestOptions{}));
    }
  }
}

TEST_CASE("real cases: default preprocessing is isotropic and its ROI holds the whole organ", "[data]") {
  for (const auto& dir : image_cases()) {
    const auto cj = case_json(dir);
    const Exam exam = read_exam(dir / "image.nii.gz", IngestOptions{});
    for (const auto& [organ, info] : cj["organs"].items()) {
      INFO(dir.filename().string() << " " << organ);
      const SeedSet seeds = read_seed_file(dir / info["seeds"].get<std::string>());
      PreprocessOptions opt;
      opt.smooth.iterations = 1;  // smoothing is tested elsewhere; keep this test fast
      const PreprocessResult r = preprocess(exam, seeds, opt);
      for (int a = 0; a < 3; ++a) REQUIRE(r.volume.grid.spacing_mm[a] == Approx(exam.image.grid.min_spacing_mm()));
      const Mask mask = read_mask(dir / info["mask"].get<std::string>());
      std::int64_t total = 0, inside = 0;
      for (std::int64_t k = 0; k < mask.grid.size[2]; ++k)
        for (std::int64_t j = 0; j < mask.grid.size[1]; ++j)
          for (std::int64_t i = 0; i < mask.grid.size[0]; ++i) {
            if (!mask.at(i, j, k)) continue;
            ++total;
            const auto& b = r.roi_in_exam;
            inside += i >= b.lo[0] && i < b.hi[0] && j >= b.lo[1] && j < b.hi[1] && k >= b.lo[2] && k < b.hi[2];
          }
      UNSCOPED_INFO("organ voxels inside the ROI: " << inside << " / " << total << ", growth steps "
                                                   << r.roi_growth_steps);
      REQUIRE(static_cast<double>(inside) >= 0.999 * static_cast<double>(total));
    }
  }
}
