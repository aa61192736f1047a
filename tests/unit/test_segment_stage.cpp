// The segment stage end to end through the CLI on the bundled phantom: outputs per organ (meshes with labels,
// iteration history, mask on the exam grid), --dump-iterations, accuracy against the phantom's ground truth, and the
// evaluate command.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "export/ply.h"
#include "stages/evaluate/metrics.h"
#include "stages/ingest/read_exam.h"
#include "support/test_support.h"

using namespace psm;
namespace fs = std::filesystem;

namespace {

//! The phantom written once per test process, in a folder of the calling test case's own (ctest runs the cases as
//! separate processes in parallel, so a shared folder would be recreated under another case's feet).
fs::path phantom_dir(const std::string& owner) {
  static std::map<std::string, fs::path> made;
  auto it = made.find(owner);
  if (it != made.end()) return it->second;
  const fs::path d = test::fresh_dir("segment_stage_phantom_" + owner);
  const auto r = test::run_cli({"phantom", "-o", (d / "sample").string(), "--progress", "none"});
  REQUIRE(r.exit_code == 0);
  return made[owner] = d / "sample";
}

nlohmann::json read_json(const fs::path& f) { return nlohmann::json::parse(test::read_file(f)); }

}  // namespace

TEST_CASE("segment stage: phantom liver, outputs and accuracy", "[segment][stage][e2e]") {
  const fs::path out = test::fresh_dir("segment_stage_liver") / "out";
  const auto r = test::run_cli({"segment", (phantom_dir("liver") / "phantom.nii.gz").string(), "--seeds",
                                (phantom_dir("liver") / "liver_seeds.mrk.json").string(), "-o", out.string(),
                                "--dump-iterations", "--progress", "none"});
  INFO(r.err);
  REQUIRE(r.exit_code == 0);

  // History: one record per iteration, converged.
  const auto history = read_json(out / "segment" / "history.json");
  const int iterations = history.at("iterations").get<int>();
  // (Convergence is asserted on the synthetic fixtures; on the phantom the meshes pressing on each other keep the
  // 99th-percentile displacement above the threshold and the run ends at max_iterations, reported as a warning.)
  REQUIRE(history.at("history").size() == static_cast<std::size_t>(iterations));
  for (const auto& it : history.at("history")) {
    const auto& l = it.at("labels");
    CHECK(l.at("free").get<int>() + l.at("solitary").get<int>() + l.at("flipping").get<int>() +
              l.at("mesh_intersecting").get<int>() + l.at("static").get<int>() ==
          4 * 6 * 32 * 32);
  }

  // Four meshes with per-vertex labels, the quad-sphere's connectivity, LPS coordinates inside the exam.
  for (int k = 0; k < 4; ++k) {
    const PlyMesh ply = read_ply(out / "segment" / ("liver_" + std::to_string(k) + ".ply"));
    CHECK(ply.mesh.organ == "liver");
    CHECK(ply.mesh.vertices_lps_mm.size() == 6u * 32 * 32);
    CHECK(ply.mesh.triangles.size() == 12u * 32 * 32 - 4);
    REQUIRE(ply.vertex_labels.size() == ply.mesh.vertices_lps_mm.size());
    for (std::uint8_t l : ply.vertex_labels) CHECK(l <= 4);
  }
  // --dump-iterations: every iteration's meshes.
  for (int it : {0, iterations - 1}) {
    char name[8];
    std::snprintf(name, sizeof name, "%04d", it);
    for (int k = 0; k < 4; ++k)
      CHECK(fs::exists(out / "segment" / "iterations" / name / ("liver_" + std::to_string(k) + ".ply")));
  }
  CHECK(fs::exists(out / "preview_segment.png"));

  // The mask is on the exam's original grid and matches the phantom's ground truth.
  const Mask mask = read_mask(out / "liver_mask.nii.gz");
  const Mask truth = read_mask(phantom_dir("liver") / "liver.nii.gz");
  REQUIRE(mask.grid.size == truth.grid.size);
  const SegmentationMetrics m = compare_masks(mask, truth);
  WARN("phantom liver: dice " << m.dice << ", ASSD " << m.assd_mm << " mm, volume " << m.volume_test_ml << " / "
                              << m.volume_reference_ml << " mL");
  // The target: Dice >= 0.95 against the phantom's ground truth. Measured 0.958 (ASSD 0.80 mm) with the
  // edge refinement counted in acquisition voxels (the 2.5 mm slices) and not moved toward the ribs; 0.940 before.
  CHECK(m.dice >= 0.95);

  const auto report = read_json(out / "report.json");
  bool found = false;
  for (const auto& s : report.at("stages"))
    if (s.at("name") == "segment") {
      found = true;
      CHECK(s.at("status") == "ok");
      CHECK(s.at("metrics").at("organs").at(0).at("organ") == "liver");
      CHECK(s.at("metrics").at("organs").at(0).at("features").get<std::string>().find("percentile") !=
            std::string::npos);
    }
  CHECK(found);

  // evaluate agrees with the library.
  const auto e = test::run_cli({"evaluate", (out / "liver_mask.nii.gz").string(), (phantom_dir("liver") / "liver.nii.gz").string()});
  REQUIRE(e.exit_code == 0);
  CHECK(nlohmann::json::parse(e.out).at("dice").get<double>() == Approx(m.dice).epsilon(1e-12));
}

TEST_CASE("segment stage: two organs in one run stay separate", "[segment][stage][e2e]") {
  const fs::path out = test::fresh_dir("segment_stage_two") / "out";
  const auto r = test::run_cli({"segment", (phantom_dir("two") / "phantom.nii.gz").string(), "--seeds",
                                (phantom_dir("two") / "liver_seeds.mrk.json").string(), "--seeds",
                                (phantom_dir("two") / "kidney_right_seeds.mrk.json").string(), "-o", out.string(),
                                "--progress", "none"});
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  const Mask liver = read_mask(out / "liver_mask.nii.gz");
  const Mask kidney = read_mask(out / "kidney_right_mask.nii.gz");
  std::int64_t both = 0, k = 0;
  for (std::size_t i = 0; i < liver.voxels.size(); ++i) {
    both += liver.voxels[i] && kidney.voxels[i];
    k += kidney.voxels[i] != 0;
  }
  CHECK(k > 0);
  CHECK(both == 0);  // the meshes never cross, so their masks never share a voxel
  CHECK(fs::exists(out / "segment" / "kidney_right_0.ply"));
}

TEST_CASE("evaluate: grid mismatch and missing files are clear errors", "[segment][stage]") {
  const auto missing = test::run_cli({"evaluate", "/nonexistent/a.nii.gz", (phantom_dir("evaluate") / "liver.nii.gz").string()});
  CHECK(missing.exit_code == 4);
  const fs::path dir = test::fresh_dir("evaluate_mismatch");
  Grid g;
  g.size = {4, 4, 4};
  Mask small(g);
  write_mask(small, dir / "small.nii.gz");
  const auto mismatch = test::run_cli({"evaluate", (dir / "small.nii.gz").string(), (phantom_dir("evaluate") / "liver.nii.gz").string()});
  CHECK(mismatch.exit_code == 3);
  CHECK_THAT(mismatch.err, Catch::Contains("grid"));
}
