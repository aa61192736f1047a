// Storage order: exams arrive stored in LPS, RAS, LAS or sagittal order, and the header's direction says which. The
// segmentation works in LPS millimetres, so the same exam stored another way must give the same meshes, and the mask
// psmesh writes must lie on the exam's own grid in the exam's own storage order (so it opens over the exam in
// Slicer). End to end through the CLI on the bundled phantom, whose 2.5 mm slices make the axes unequal.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <string>

#include "export/ply.h"
#include "stages/evaluate/metrics.h"
#include "stages/ingest/read_exam.h"
#include "stages/preprocess/preprocess.h"
#include "support/test_support.h"

using namespace psm;
namespace fs = std::filesystem;

namespace storage_order {

//! The bundled phantom written into `dir`/sample (seeds, ground truth) and read back.
struct PhantomExam {
  fs::path dir, seeds;
  Volume exam;
};
PhantomExam write_phantom(const std::string& test_dir) {
  PhantomExam p;
  p.dir = test::fresh_dir(test_dir);
  REQUIRE(test::run_cli({"phantom", "-o", (p.dir / "sample").string(), "--progress", "none"}).exit_code == 0);
  p.seeds = p.dir / "sample" / "liver_seeds.mrk.json";
  p.exam = read_exam(p.dir / "sample" / "phantom.nii.gz", IngestOptions{}).image;
  return p;
}

//! `volume` written as `tag`.nii.gz beside the phantom and segmented with its seeds; returns the output folder.
fs::path segment_written(const PhantomExam& p, const Volume& volume, const std::string& tag) {
  const fs::path file = p.dir / (tag + ".nii.gz");
  write_volume(volume, file);
  const fs::path out = p.dir / ("out_" + tag);
  const auto r =
      test::run_cli({"segment", file.string(), "--seeds", p.seeds.string(), "-o", out.string(), "--progress", "none"});
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  return out;
}

}  // namespace storage_order

TEST_CASE("segment stage: the exam stored in another axis order gives the same meshes, and its mask in that order",
          "[segment][stage][e2e]") {
  const storage_order::PhantomExam phantom = storage_order::write_phantom("segment_storage_order");
  const Volume& exam = phantom.exam;

  struct Order {
    std::string name;
    std::array<int, 3> perm;
    std::array<bool, 3> reverse;
  };
  // The first is the phantom as written (LPS, float32 like the others, so only the order differs).
  const std::vector<Order> orders = {{"LPS", {0, 1, 2}, {false, false, false}},
                                     {"RAS (i and j reversed)", {0, 1, 2}, {true, true, false}},
                                     {"LAS, a left-handed index frame (i reversed)", {0, 1, 2}, {true, false, false}},
                                     {"slices first: axes k, i, j", {2, 0, 1}, {false, false, false}},
                                     {"k reversed, j, i", {2, 1, 0}, {true, false, false}}};

  struct Result {
    std::vector<PlyMesh> meshes;
    Mask mask;
  };
  std::vector<Result> results;
  for (const Order& o : orders) {
    INFO(o.name);
    const Volume stored = test::reorder_axes(exam, o.perm, o.reverse);
    // The helper keeps every voxel's LPS position and value.
    for (const Index3& n : {Index3{0, 0, 0}, Index3{stored.grid.size[0] - 1, 3, stored.grid.size[2] - 1}}) {
      std::int64_t old[3];
      for (int a = 0; a < 3; ++a) old[o.perm[a]] = o.reverse[a] ? exam.grid.size[o.perm[a]] - 1 - n[a] : n[a];
      const Vec3 p = stored.grid.index_to_lps({double(n[0]), double(n[1]), double(n[2])});
      const Vec3 q = exam.grid.index_to_lps({double(old[0]), double(old[1]), double(old[2])});
      REQUIRE(norm(p - q) < 1e-9);
      REQUIRE(stored.voxels[stored.linear(n[0], n[1], n[2])] == exam.voxels[exam.linear(old[0], old[1], old[2])]);
    }
    const fs::path out = storage_order::segment_written(phantom, stored, "order_" + std::to_string(results.size()));
    Result res;
    for (int k = 0; k < 4; ++k)
      res.meshes.push_back(read_ply(out / "segment" / ("liver_" + std::to_string(k) + ".ply")));
    res.mask = read_mask(out / "liver_mask.nii.gz");
    // The mask is on the exam's grid as stored.
    REQUIRE(res.mask.grid.size == stored.grid.size);
    CHECK(norm(res.mask.grid.origin_mm - stored.grid.origin_mm) < 1e-4);
    for (int a = 0; a < 3; ++a) {
      CHECK(res.mask.grid.spacing_mm[a] == Approx(stored.grid.spacing_mm[a]).epsilon(1e-6));
      for (int b = 0; b < 3; ++b)
        CHECK(res.mask.grid.direction[a][b] == Approx(stored.grid.direction[a][b]).margin(1e-6));
    }
    results.push_back(std::move(res));
  }

  const Result& ref = results[0];
  const Mask& ref_mask = ref.mask;
  const std::int64_t ref_count = test::count_set(ref_mask);
  REQUIRE(ref_count > 0);
  for (std::size_t v = 1; v < orders.size(); ++v) {
    const Order& o = orders[v];
    INFO(o.name);
    // The same meshes in LPS: the work grid keeps the exam's direction and extent, so it samples the same points.
    double worst = 0.0, sum = 0.0;
    std::size_t count = 0, moved = 0;
    for (std::size_t m = 0; m < ref.meshes.size(); ++m) {
      const auto& a = ref.meshes[m].mesh.vertices_lps_mm;
      const auto& b = results[v].meshes[m].mesh.vertices_lps_mm;
      REQUIRE(a.size() == b.size());
      for (std::size_t i = 0; i < a.size(); ++i) {
        const double d = norm(a[i] - b[i]);
        worst = std::max(worst, d);
        sum += d;
        ++count;
        moved += d > 1e-3;
      }
    }
    WARN(o.name << ": vertex difference to LPS storage: largest " << worst << " mm, mean " << sum / count << " mm, "
                << moved << " of " << count << " vertices beyond 1e-3 mm");
    // What is left is float rounding (trilinear weights t and 1 - t swap when an axis is reversed) that the guard's
    // decisions amplify here and there. Before the index hairs (seed_roi, the seed balls) the ROI and the seeds'
    // voxels differed by one voxel at one end: the meshes differed by up to 3.7 mm and the masks by 114-171 voxels
    // (up to 5.1 mm and 354 voxels with one of the two fixed).
    const double voxel = exam.grid.min_spacing_mm();
    CHECK(worst < 0.5 * voxel);
    CHECK(sum / static_cast<double>(count) < 1e-3 * voxel);
    // The mask, put back into LPS order, is the LPS run's mask.
    const Mask expected = test::reorder_axes(ref_mask, o.perm, o.reverse);
    std::int64_t differ = 0;
    for (std::size_t i = 0; i < expected.voxels.size(); ++i)
      differ += (expected.voxels[i] != 0) != (results[v].mask.voxels[i] != 0);
    WARN(o.name << ": " << differ << " of " << ref_count << " mask voxels differ");
    CHECK(static_cast<double>(differ) <= 1e-4 * static_cast<double>(ref_count));
  }
}

TEST_CASE("segment stage: an oblique exam segments as well as the axis-aligned one", "[segment][stage][e2e]") {
  // Exams are often oblique (MR slices planned along an organ, tilted CT gantries). The work grid keeps the exam's
  // direction, so it samples other points than for the axis-aligned exam: the result may differ by sampling, not by
  // a frame error. The phantom and its ground truth are resampled onto grids rotated about S (in the slice plane) and
  // about L (tilted slices), with the same spacing and centre.
  const storage_order::PhantomExam phantom = storage_order::write_phantom("segment_oblique");
  const Volume& exam = phantom.exam;
  const Mask truth = read_mask(phantom.dir / "sample" / "liver.nii.gz");
  Volume truth_f(truth.grid);
  for (std::size_t i = 0; i < truth.voxels.size(); ++i) truth_f.voxels[i] = truth.voxels[i] ? 1.0f : 0.0f;

  struct Pose {
    std::string name;
    Vec3 axis;
    double deg;
  };
  double axis_aligned_dice = 0.0;
  for (const Pose& pose : std::vector<Pose>{{"axis-aligned", {0, 0, 1}, 0.0},
                                            {"rotated 20 degrees about S", {0, 0, 1}, 20.0},
                                            {"slices tilted 15 degrees about L", {1, 0, 0}, 15.0},
                                            {"rotated 25 degrees about an oblique axis", {1, 1, 2}, 25.0}}) {
    INFO(pose.name);
    Grid g = exam.grid;
    const Vec3 mid{0.5 * double(g.size[0] - 1), 0.5 * double(g.size[1] - 1), 0.5 * double(g.size[2] - 1)};
    const Vec3 centre = exam.grid.index_to_lps(mid);
    const Mat3 R = test::rotation(pose.axis, pose.deg * 3.14159265358979323846 / 180.0);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) {
        double s = 0.0;
        for (int m = 0; m < 3; ++m) s += R[r][m] * exam.grid.direction[m][c];
        g.direction[r][c] = s;
      }
    g.origin_mm = {0, 0, 0};
    g.origin_mm = centre - g.index_to_lps(mid);
    const Volume stored = pose.deg == 0.0 ? exam : resample_trilinear(exam, g);
    const Volume truth_rf = resample_trilinear(truth_f, g);
    Mask truth_r(g);
    for (std::size_t i = 0; i < truth_r.voxels.size(); ++i) truth_r.voxels[i] = truth_rf.voxels[i] >= 0.5f;
    const fs::path out = storage_order::segment_written(phantom, stored, "pose_" + std::to_string(int(pose.deg)));
    const Mask mask = read_mask(out / "liver_mask.nii.gz");
    REQUIRE(mask.grid.size == g.size);
    const SegmentationMetrics m = compare_masks(mask, truth_r);
    WARN(pose.name << ": Dice " << m.dice << ", ASSD " << m.assd_mm << " mm");
    if (pose.deg == 0.0)
      axis_aligned_dice = m.dice;
    else
      CHECK(m.dice == Approx(axis_aligned_dice).margin(0.01));
    CHECK(m.dice >= 0.94);
  }
}
