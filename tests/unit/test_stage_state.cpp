// Stage state files (pipeline/stage_state.h): exact round trip of every stage's fields on a real pipeline run of a
// small phantom and on synthetic data with every optional field filled; wrong key / stage / version; truncated,
// bit-flipped and hostile files are refused with a reason and leave the data untouched.
#include <zlib.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>

#include "pipeline/config.h"
#include "pipeline/errors.h"
#include "pipeline/pipeline_data.h"
#include "pipeline/stage.h"
#include "pipeline/stage_state.h"
#include "pipeline/stage_state_codec.h"
#include "samples/phantom.h"
#include "stages/registry.h"
#include "support/test_support.h"

using namespace psm;
namespace fs = std::filesystem;

namespace {

// ------------------------------------------------------------------------------------- bitwise comparisons

template <class T>
bool same(const T& a, const T& b) {
  static_assert(std::is_trivially_copyable_v<T>);
  return std::memcmp(&a, &b, sizeof(T)) == 0;
}
template <class T>
bool same(const std::vector<T>& a, const std::vector<T>& b) {
  static_assert(std::is_trivially_copyable_v<T>);
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

bool same(const Grid& a, const Grid& b) {
  return same(a.size, b.size) && same(a.origin_mm, b.origin_mm) && same(a.spacing_mm, b.spacing_mm) &&
         same(a.direction, b.direction);
}
template <class T>
bool same(const Image<T>& a, const Image<T>& b) {
  return same(a.grid, b.grid) && same(a.voxels, b.voxels);
}
bool same(const ExamInfo& a, const ExamInfo& b) {
  return a.source_path == b.source_path && a.format == b.format && a.modality == b.modality &&
         a.modality_source == b.modality_source && a.stored_pixel_type == b.stored_pixel_type &&
         same(a.rescale_slope, b.rescale_slope) && same(a.rescale_intercept, b.rescale_intercept) &&
         a.series_instance_uid == b.series_instance_uid && a.study_instance_uid == b.study_instance_uid &&
         a.patient_id == b.patient_id && a.manufacturer == b.manufacturer &&
         a.series_description == b.series_description && a.file_count == b.file_count;
}
bool same(const Exam& a, const Exam& b) { return same(a.image, b.image) && same(a.info, b.info); }
bool same(const SeedSet& a, const SeedSet& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t o = 0; o < a.size(); ++o) {
    if (a[o].organ != b[o].organ || a[o].source != b[o].source || a[o].points.size() != b[o].points.size())
      return false;
    for (std::size_t i = 0; i < a[o].points.size(); ++i)
      if (a[o].points[i].label != b[o].points[i].label || !same(a[o].points[i].lps_mm, b[o].points[i].lps_mm))
        return false;
  }
  return true;
}
bool same(const QuadSphere& a, const QuadSphere& b) {
  if (a.side != b.side || !same(a.unit_positions, b.unit_positions) || !same(a.neighbours, b.neighbours) ||
      !same(a.triangles, b.triangles) || !same(a.ring_slots, b.ring_slots) || a.rings.size() != b.rings.size())
    return false;
  for (std::size_t r = 0; r < a.rings.size(); ++r)
    if (!same(a.rings[r], b.rings[r])) return false;
  return true;
}
bool same(const DeformedMesh& a, const DeformedMesh& b) {
  return a.organ == b.organ && a.seed_index == b.seed_index && same(a.initial_radius_mm, b.initial_radius_mm) &&
         same(a.positions_lps_mm, b.positions_lps_mm) && same(a.labels, b.labels);
}
bool same(const IntensityWindow& a, const IntensityWindow& b) { return same(a.lo, b.lo) && same(a.hi, b.hi); }
bool same(const FeatureModel& a, const FeatureModel& b) {
  if (!same(a.kinds, b.kinds) || a.combine != b.combine || !same(a.sphere_radius_mm, b.sphere_radius_mm) ||
      a.seeds.size() != b.seeds.size() || a.gmm.components.size() != b.gmm.components.size())
    return false;
  for (std::size_t i = 0; i < a.seeds.size(); ++i) {
    const SeedSphereStats &s = a.seeds[i], &t = b.seeds[i];
    if (!same(s.centre_lps, t.centre_lps) || s.voxel_count != t.voxel_count || !same(s.min, t.min) ||
        !same(s.max, t.max) || !same(s.mean, t.mean) || !same(s.stddev, t.stddev))
      return false;
  }
  for (std::size_t i = 0; i < a.gmm.components.size(); ++i) {
    const GmmComponent &c = a.gmm.components[i], &d = b.gmm.components[i];
    if (!same(c.weight, d.weight) || !same(c.mean, d.mean) || !same(c.variance, d.variance)) return false;
  }
  return same(a.window, b.window) && same(a.percentile, b.percentile) && same(a.in_sphere_spread, b.in_sphere_spread) &&
         same(a.organ_sigma, b.organ_sigma) && same(a.step_noise, b.step_noise) &&
         same(a.gradient_threshold_per_mm, b.gradient_threshold_per_mm) &&
         same(a.gmm.log_likelihood, b.gmm.log_likelihood) && a.gmm.iterations == b.gmm.iterations &&
         a.gmm.converged == b.gmm.converged && a.gmm.sample_count == b.gmm.sample_count && a.gmm_organ == b.gmm_organ &&
         same(a.gmm_organ_share, b.gmm_organ_share) && same(a.gmm_posterior_min, b.gmm_posterior_min);
}
bool same(const LabelCounts& a, const LabelCounts& b) {
  return a.free == b.free && a.solitary == b.solitary && a.flipping == b.flipping &&
         a.mesh_intersecting == b.mesh_intersecting && a.fixed == b.fixed;
}
bool same(const IterationRecord& a, const IterationRecord& b) {
  return a.iteration == b.iteration && same(a.search_length_mm, b.search_length_mm) &&
         same(a.mean_displacement_mm, b.mean_displacement_mm) && same(a.max_displacement_mm, b.max_displacement_mm) &&
         same(a.p99_displacement_mm, b.p99_displacement_mm) && same(a.volume_ml, b.volume_ml) &&
         same(a.volume_change_rel, b.volume_change_rel) && same(a.labels, b.labels) &&
         a.border_hits == b.border_hits && a.newly_static == b.newly_static && a.guard_reverted == b.guard_reverted &&
         a.guard_static == b.guard_static && a.contact_moved == b.contact_moved && a.guard_frozen == b.guard_frozen &&
         same(a.contact_gap_mm, b.contact_gap_mm) && a.guard_rounds == b.guard_rounds && same(a.wall_s, b.wall_s) &&
         same(a.mesh_steps_s, b.mesh_steps_s) && same(a.intermesh_s, b.intermesh_s) && same(a.guard_s, b.guard_s) &&
         same(a.search_cpu_s, b.search_cpu_s) && same(a.checks_cpu_s, b.checks_cpu_s) &&
         same(a.solve_cpu_s, b.solve_cpu_s);
}
bool same(const SurfaceMesh& a, const SurfaceMesh& b) {
  return a.organ == b.organ && same(a.vertices_lps_mm, b.vertices_lps_mm) && same(a.triangles, b.triangles);
}
bool same(const TetMesh& a, const TetMesh& b) {
  return same(a.vertices_lps_mm, b.vertices_lps_mm) && same(a.tets, b.tets) && same(a.region, b.region) &&
         a.organs == b.organs;
}
bool same(const InflationSnapshot& a, const InflationSnapshot& b) {
  if (a.iteration != b.iteration || a.positions_lps_mm.size() != b.positions_lps_mm.size()) return false;
  for (std::size_t m = 0; m < a.positions_lps_mm.size(); ++m)
    if (!same(a.positions_lps_mm[m], b.positions_lps_mm[m])) return false;
  return true;
}
template <class T>
bool same_list(const std::vector<T>& a, const std::vector<T>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (!same(a[i], b[i])) return false;
  return true;
}
bool same(const DeformResult& a, const DeformResult& b) {
  return same(a.sphere, b.sphere) && same_list(a.meshes, b.meshes) && same_list(a.feature_models, b.feature_models) &&
         same_list(a.history, b.history) && a.organ_contacts == b.organ_contacts && a.converged == b.converged &&
         a.iterations == b.iterations && a.convergence_measure == b.convergence_measure &&
         same(a.convergence_threshold, b.convergence_threshold) && same(a.wall_s, b.wall_s);
}
template <class T>
bool same(const std::optional<T>& a, const std::optional<T>& b) {
  return a.has_value() == b.has_value() && (!a || same(*a, *b));
}

//! The fields of `stage` in a and b are identical, bit for bit.
bool same_stage_fields(const PipelineData& a, const PipelineData& b, const std::string& stage) {
  if (stage == "ingest") return same(a.exam, b.exam) && same(a.seeds, b.seeds);
  if (stage == "preprocess")
    return same(a.work_volume, b.work_volume) && same(a.work_roi_in_exam.lo, b.work_roi_in_exam.lo) &&
           same(a.work_roi_in_exam.hi, b.work_roi_in_exam.hi);
  if (stage == "segment")
    return a.organs == b.organs && same(a.segmentation, b.segmentation) && same_list(a.organ_masks, b.organ_masks) &&
           same_list(a.inflation, b.inflation);
  if (stage == "assemble") return same_list(a.surfaces, b.surfaces);
  if (stage == "tetrahedralize") return same_list(a.tet_meshes, b.tet_meshes);
  return true;  // export
}

bool same_all_fields(const PipelineData& a, const PipelineData& b) {
  for (const std::string& s : stage_state_stages())
    if (!same_stage_fields(a, b, s)) return false;
  return true;
}

// ------------------------------------------------------------------------------------------------- fixtures

//! The real stages ingest .. tetrahedralize on a small phantom with the fast test configuration, run once.
const PipelineData& phantom_pipeline_data() {
  static PipelineData data = [] {
    const fs::path dir = test::fresh_dir("stage_state_phantom");
    const Phantom ph = make_phantom({.size = {96, 80, 32}, .spacing_mm = {1.8, 1.8, 5}});
    write_phantom(ph, dir / "sample");
    PipelineData d;
    apply_config_json(d.config, {{"segment", {{"sphere", {{"side", 12}}}, {"iteration", {{"max_iterations", 30}}}}}},
                      "test");
    d.config.output.write_previews = false;
    d.config.output.write_work_volume = false;
    d.inputs.exam = dir / "sample" / "phantom.nii.gz";
    d.inputs.seed_files = {dir / "sample" / "liver_seeds.mrk.json", dir / "sample" / "kidney_right_seeds.mrk.json"};
    // The stages directly (not through the runner, whose interface is moving with the incremental-run work).
    fs::create_directories(dir / "out");
    for (const auto& stage : stages_up_to("tetrahedralize")) {
      StageReport report;
      StageContext ctx(report, Progress{}, dir / "out", [](const std::string&) {});
      stage->check_preconditions(d);
      stage->run(d, ctx);
    }
    return d;
  }();
  return data;
}

//! A small synthetic state with every optional field filled and awkward values (NaN payloads, -0, infinities).
PipelineData synthetic() {
  PipelineData d;
  Exam x;
  x.image = Volume(Grid{.size = {3, 2, 2}, .origin_mm = {-1.5, 2, 3}, .spacing_mm = {0.5, 0.7, 2.5}});
  for (std::size_t i = 0; i < x.image.voxels.size(); ++i) x.image.voxels[i] = static_cast<float>(i) * 1.25f - 3.0f;
  x.image.voxels[1] = -0.0f;
  x.image.voxels[2] = std::numeric_limits<float>::quiet_NaN();
  x.image.grid.direction[0] = {0, -1, 0};
  x.image.grid.direction[1] = {1, 0, 0};
  x.info = {.source_path = "/a/b",
            .format = "dicom",
            .modality = Modality::MR,
            .modality_source = "dicom-tag",
            .stored_pixel_type = "int16",
            .rescale_slope = 0.5,
            .rescale_intercept = -1024,
            .series_instance_uid = "1.2.3",
            .study_instance_uid = "4.5",
            .patient_id = "anon",
            .manufacturer = "ACME",
            .series_description = "T1 ü",
            .file_count = 7};
  d.exam = std::move(x);
  d.seeds = {{"liver", {{"deepest", {1, 2, 3}}, {"", {-0.0, 1e-300, 4}}}, "liver.mrk.json"}, {"empty", {}, ""}};
  d.work_volume = Volume(Grid{.size = {2, 2, 1}});
  d.work_volume->voxels = {1, 2, std::numeric_limits<float>::infinity(), 4};
  d.work_roi_in_exam = {{1, 0, 0}, {3, 2, 2}};
  d.organs = {"liver", "kidney_right"};
  DeformResult r;
  r.sphere = make_quad_sphere(3);
  for (int m = 0; m < 2; ++m) {
    DeformedMesh dm;
    dm.organ = m;
    dm.seed_index = m;
    dm.initial_radius_mm = 3.5 + m;
    dm.positions_lps_mm = place_sphere(r.sphere, {1.0 * m, 2, 3}, 3.5 + m);
    dm.labels.assign(dm.positions_lps_mm.size(), VertexLabel::Free);
    dm.labels[1] = VertexLabel::Static;
    dm.labels[2] = VertexLabel::MeshIntersecting;
    r.meshes.push_back(dm);
  }
  FeatureModel f;
  f.kinds = {FeatureKind::Window, FeatureKind::Gmm};
  f.combine = FeatureCombine::All;
  f.sphere_radius_mm = 4;
  f.seeds = {{{1, 2, 3}, 17, -5, 90, 40.5, 3.25}};
  f.window = {-5, 90};
  f.percentile = {1, 80};
  f.in_sphere_spread = 79;
  f.organ_sigma = 4.5;
  f.step_noise = 0.25;
  f.gradient_threshold_per_mm = 12;
  f.gmm = {{{0.25, 10, 4}, {0.75, 60, 9}}, -1234.5, 17, true, 999};
  f.gmm_organ = {1};
  f.gmm_organ_share = {0.1, 0.9};
  f.gmm_posterior_min = 0.6;
  r.feature_models = {f, FeatureModel{}};
  std::uint64_t nan_bits = 0x7ff8dead0000beefULL;
  IterationRecord it;
  it.iteration = 3;
  it.search_length_mm = 2.5;
  it.p99_displacement_mm = 0.125;
  it.volume_ml = 1234.5;
  it.volume_change_rel = 0.004;
  it.border_hits = 5;
  std::memcpy(&it.mean_displacement_mm, &nan_bits, 8);
  it.labels = {1, 2, 3, 4, 5};
  it.guard_rounds = 2;
  it.solve_cpu_s = 0.001;
  r.history = {it, IterationRecord{}};
  r.organ_contacts = {{0, 5, 1, 7}, {0, 6, 1, 9}};
  r.converged = true;
  r.iterations = 2;
  r.convergence_measure = ConvergenceMeasure::Mean;
  r.convergence_threshold = 0.05;
  r.wall_s = 1.5;
  d.inflation = {{0, {r.meshes[0].positions_lps_mm, r.meshes[1].positions_lps_mm}},
                 {7, {r.meshes[1].positions_lps_mm, r.meshes[0].positions_lps_mm}}};
  d.inflation[1].positions_lps_mm[0][4] = {-0.0, std::numeric_limits<double>::infinity(), 1e-300};
  d.segmentation = std::move(r);
  Mask m(Grid{.size = {3, 2, 2}});
  m.voxels[3] = 1;
  d.organ_masks = {m, Mask{}};
  d.surfaces = {{"liver", {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}}},
                {"", {}, {}}};
  d.tet_meshes = {{{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, {{0, 1, 2, 3}}, {0}, {"liver"}}, TetMesh{}};
  return d;
}

//! Data that differs from everything the tests write, to check that failed loads leave it untouched.
PipelineData sentinel() {
  PipelineData d;
  d.exam = Exam{};
  d.exam->info.format = "sentinel";
  d.seeds = {{"sentinel", {}, ""}};
  d.organs = {"sentinel"};
  d.work_roi_in_exam = {{9, 9, 9}, {9, 9, 9}};
  d.surfaces = {{"sentinel", {}, {}}};
  d.tet_meshes = {TetMesh{}};
  return d;
}

std::string read_bytes(const fs::path& f) { return test::read_file(f); }

std::uint32_t header_bytes(const std::string& file) {
  std::uint32_t h = 0;
  std::memcpy(&h, file.data() + 12, 4);
  return h;
}

//! Recomputes the header CRC after a test patched a header field (layout: pipeline/stage_state_codec.h).
void reseal_header(std::string& file) {
  const std::uint32_t h = header_bytes(file);
  const auto crc = static_cast<std::uint32_t>(crc32(0, reinterpret_cast<const Bytef*>(file.data()), h - 4));
  std::memcpy(file.data() + h - 4, &crc, 4);
}

}  // namespace

TEST_CASE("stage state: exact round trip of every stage of a real phantom run", "[stage_state]") {
  const PipelineData& run = phantom_pipeline_data();
  // The run filled every stage's fields.
  REQUIRE(run.exam);
  REQUIRE(run.seeds.size() == 2);
  REQUIRE(run.work_volume);
  REQUIRE(!run.work_roi_in_exam.empty());
  REQUIRE(run.organs.size() == 2);
  REQUIRE(run.segmentation);
  CHECK(run.segmentation->sphere.side == 12);
  CHECK(run.segmentation->meshes.size() == 6);
  CHECK(!run.segmentation->history.empty());
  // The inflation snapshots: the initial spheres, two in between, the last iteration.
  REQUIRE(run.inflation.size() == 4);
  CHECK(run.inflation.front().iteration == 0);
  CHECK(run.inflation.back().iteration == run.segmentation->iterations);
  CHECK(same(run.inflation.back().positions_lps_mm.back(), run.segmentation->meshes.back().positions_lps_mm));
  REQUIRE(run.organ_masks.size() == 2);
  REQUIRE(run.surfaces.size() == 2);
  REQUIRE(!run.tet_meshes.empty());

  const fs::path dir = test::fresh_dir("stage_state_roundtrip");
  for (const std::string& stage : stage_state_stages()) {
    INFO("stage " << stage);
    const fs::path file = dir / (stage + ".psmstate");
    write_stage_state(run, stage, file, "key-" + stage);
    CHECK(fs::exists(file));
    CHECK(!fs::exists(file.string() + ".tmp"));
    PipelineData loaded;
    const StageStateLoad r = read_stage_state(loaded, stage, file, "key-" + stage);
    REQUIRE(r.why == "");
    REQUIRE(r.loaded);
    CHECK(same_stage_fields(run, loaded, stage));
    // Nothing else was touched.
    for (const std::string& other : stage_state_stages())
      if (other != stage) CHECK(same_stage_fields(PipelineData{}, loaded, other));
  }
  // Unshuffled and stored (level 0) files load identically.
  write_stage_state(run, "ingest", dir / "plain", "k", {.zlib_level = 0, .shuffle_floats = false});
  PipelineData loaded;
  REQUIRE(read_stage_state(loaded, "ingest", dir / "plain", "k").loaded);
  CHECK(same_stage_fields(run, loaded, "ingest"));
}

TEST_CASE("stage state: synthetic data with every optional field, and empty data", "[stage_state]") {
  const fs::path dir = test::fresh_dir("stage_state_synthetic");
  const PipelineData full = synthetic();
  for (const std::string& stage : stage_state_stages()) {
    INFO("stage " << stage);
    write_stage_state(full, stage, dir / "full", "k");
    PipelineData loaded;
    REQUIRE(read_stage_state(loaded, stage, dir / "full", "k").loaded);
    CHECK(same_stage_fields(full, loaded, stage));
    // An empty state replaces filled fields with empty ones.
    write_stage_state(PipelineData{}, stage, dir / "empty", "k");
    PipelineData filled = synthetic();
    REQUIRE(read_stage_state(filled, stage, dir / "empty", "k").loaded);
    CHECK(same_stage_fields(PipelineData{}, filled, stage));
  }
  // The NaN payload survived bit for bit.
  write_stage_state(full, "segment", dir / "seg", "k");
  PipelineData loaded;
  REQUIRE(read_stage_state(loaded, "segment", dir / "seg", "k").loaded);
  std::uint64_t bits = 0;
  std::memcpy(&bits, &loaded.segmentation->history[0].mean_displacement_mm, 8);
  CHECK(bits == 0x7ff8dead0000beefULL);
}

TEST_CASE("stage state: missing file, other key, other stage, other format version, unknown stage", "[stage_state]") {
  const fs::path dir = test::fresh_dir("stage_state_refused");
  const PipelineData full = synthetic();
  PipelineData data = sentinel();
  const PipelineData before = sentinel();
  CHECK(read_stage_state(data, "segment", dir / "none", "k").why == "missing");

  write_stage_state(full, "segment", dir / "seg", "abc123");
  StageStateLoad r = read_stage_state(data, "segment", dir / "seg", "abc124");
  CHECK(!r.loaded);
  CHECK(r.why == "other key");
  r = read_stage_state(data, "assemble", dir / "seg", "abc123");
  CHECK(!r.loaded);
  CHECK(r.why == "other stage 'segment'");

  std::string bytes = read_bytes(dir / "seg");
  const std::uint32_t version = kStageStateFormatVersion + 1;
  std::memcpy(bytes.data() + 8, &version, 4);
  reseal_header(bytes);
  test::write_file(dir / "v2", bytes);
  r = read_stage_state(data, "segment", dir / "v2", "abc123");
  CHECK(!r.loaded);
  CHECK(r.why.rfind("format version " + std::to_string(version), 0) == 0);
  CHECK(same_all_fields(data, before));

  CHECK_THROWS_AS(write_stage_state(full, "evaluate", dir / "x", "k"), InvalidInput);
  CHECK_THROWS_AS(read_stage_state(data, "evaluate", dir / "seg", "k"), InvalidInput);
  CHECK_THROWS_AS(write_stage_state(full, "ingest", dir / "no" / "such" / "folder" / "x", "k"), OutputError);
  CHECK_THROWS_AS(write_stage_state(full, "ingest", dir / "x", "k", {.zlib_level = 10}), InvalidInput);
  CHECK(!fs::exists(dir / "x.tmp"));
}

TEST_CASE("stage state: truncated and bit-flipped files are refused as corrupt", "[stage_state]") {
  const fs::path dir = test::fresh_dir("stage_state_corrupt");
  PipelineData full = synthetic();
  full.exam->image = Volume(Grid{.size = {40, 30, 20}});  // a payload of several zlib blocks
  for (std::size_t i = 0; i < full.exam->image.voxels.size(); ++i)
    full.exam->image.voxels[i] = static_cast<float>((i * 2654435761u) % 1000);
  const PipelineData before = sentinel();
  for (const std::string stage : {"ingest", "segment", "tetrahedralize"}) {
    INFO("stage " << stage);
    write_stage_state(full, stage, dir / "good", "k");
    const std::string good = read_bytes(dir / "good");
    const std::size_t n = good.size(), h = header_bytes(good);
    REQUIRE(n > h + 16);
    std::vector<std::size_t> lengths = {0, 1, 8, 15, 16, 17, h - 4, h - 1, h, h + 1, h + 2, n / 2, n - 4, n - 1};
    for (std::size_t len : lengths) {
      INFO("truncated to " << len << " of " << n << " bytes");
      test::write_file(dir / "bad", good.substr(0, len));
      PipelineData data = sentinel();
      const StageStateLoad r = read_stage_state(data, stage, dir / "bad", "k");
      CHECK(!r.loaded);
      CHECK(r.why.rfind("corrupt", 0) == 0);
      CHECK(same_all_fields(data, before));
    }
    // Longer than written: trailing garbage.
    test::write_file(dir / "bad", good + "x");
    PipelineData data = sentinel();
    CHECK(read_stage_state(data, stage, dir / "bad", "k").why.rfind("corrupt", 0) == 0);

    std::vector<std::size_t> offsets = {0, 7, 8, 12, 13, 16, 24, 32, 36, 44, h - 5, h - 1, h, h + 1, h + 2};
    for (std::size_t k = 1; k < 24; ++k) offsets.push_back(h + (n - h) * k / 24);
    offsets.push_back(n - 5);
    offsets.push_back(n - 1);
    for (std::size_t at : offsets)
      for (unsigned char mask : {0x01, 0x80, 0xff}) {
        INFO("byte " << at << " of " << n << " xor " << int(mask));
        std::string bad = good;
        bad[at] = static_cast<char>(bad[at] ^ mask);
        test::write_file(dir / "bad", bad);
        PipelineData flipped = sentinel();
        const StageStateLoad r = read_stage_state(flipped, stage, dir / "bad", "k");
        CHECK(!r.loaded);
        CHECK(r.why.rfind("corrupt", 0) == 0);
        CHECK(same_all_fields(flipped, before));
      }
  }
}

TEST_CASE("stage state: every truncation and every byte flip of a small file is refused", "[stage_state]") {
  const fs::path dir = test::fresh_dir("stage_state_every_byte");
  write_stage_state(synthetic(), "segment", dir / "good", "k");
  const std::string good = read_bytes(dir / "good");
  const PipelineData before = sentinel();
  std::size_t refused = 0;
  for (std::size_t at = 0; at < good.size(); ++at) {
    for (const std::string& bad :
         {good.substr(0, at), good.substr(0, at) + char(good[at] ^ 0x5a) + good.substr(at + 1)}) {
      test::write_file(dir / "bad", bad);
      PipelineData data = sentinel();
      const StageStateLoad r = read_stage_state(data, "segment", dir / "bad", "k");
      if (!r.loaded && r.why.rfind("corrupt", 0) == 0 && same_all_fields(data, before)) ++refused;
    }
  }
  CHECK(refused == 2 * good.size());
}

TEST_CASE("stage state: hostile sizes with valid checksums are refused without huge allocations", "[stage_state]") {
  using namespace psm::stage_state_detail;
  const fs::path dir = test::fresh_dir("stage_state_hostile");
  const std::uint64_t huge = std::uint64_t{1} << 40;
  const PipelineData before = sentinel();
  auto refused = [&](const std::string& stage, const std::function<void(Encoder&)>& body, const std::string& why) {
    write_state_file(dir / "hostile", stage, "k", 1, body);
    PipelineData data = sentinel();
    const StageStateLoad r = read_stage_state(data, stage, dir / "hostile", "k");
    CHECK(!r.loaded);
    CHECK_THAT(r.why, Catch::StartsWith("corrupt") && Catch::Contains(why));
    CHECK(same_all_fields(data, before));
  };
  // 2^40 elements claimed by counts at several depths; rejected by the count check, not by a failed allocation.
  const char* exceeds = "exceeds the remaining payload";
  using Body = std::function<void(Encoder&)>;
  const Body organ_count = [&](Encoder& e) { e.u64(huge); };
  const Body organ_name = [&](Encoder& e) {
    e.u64(1);
    e.u64(huge);
  };
  const Body vertices = [&](Encoder& e) {
    e.u64(1);
    e.str("liver");
    e.u64(huge);
  };
  const Body voxels = [&](Encoder& e) {
    e.boolean(true);  // exam present
    e.boolean(true);  // shuffled
    e.pod(Grid{.size = {1 << 20, 1 << 20, 1}});
    e.u64(huge);
  };
  const Body masks = [&](Encoder& e) {
    e.u64(0);          // organs
    e.boolean(false);  // no segmentation
    e.u64(huge);
  };
  const Body tets = [&](Encoder& e) {
    e.u64(1);  // one tet mesh
    e.u64(0);  // no vertices
    e.u64(huge);
  };
  refused("assemble", organ_count, exceeds);
  refused("assemble", organ_name, exceeds);
  refused("assemble", vertices, exceeds);
  refused("ingest", voxels, exceeds);
  refused("segment", masks, exceeds);
  refused("tetrahedralize", tets, exceeds);

  // Consistent counts, inconsistent content.
  const Body bad_index = [&](Encoder& e) {
    e.u64(1);
    e.str("liver");
    e.pod_vector(std::vector<Vec3>(3));
    e.pod_vector(std::vector<std::array<std::int32_t, 3>>{{0, 1, 3}});
  };
  const Body bad_voxel_count = [&](Encoder& e) {
    e.boolean(true);
    e.boolean(false);
    e.pod(Grid{.size = {2, 2, 2}});
    e.floats(std::vector<float>(7), false);
  };
  const Body bad_boolean = [&](Encoder& e) { e.u8(2); };
  const Body trailing = [&](Encoder& e) {
    e.u64(0);
    e.u64(0);
  };
  refused("assemble", bad_index, "index 3");
  refused("ingest", bad_voxel_count, "7 voxels");
  refused("preprocess", bad_boolean, "boolean");
  refused("assemble", trailing, "unread");

  // A header claiming a 2^40-byte payload (valid header checksum).
  write_stage_state(synthetic(), "assemble", dir / "seg", "k");
  std::string bytes = read_bytes(dir / "seg");
  std::memcpy(bytes.data() + 16, &huge, 8);
  reseal_header(bytes);
  test::write_file(dir / "claims", bytes);
  PipelineData data = sentinel();
  const StageStateLoad r = read_stage_state(data, "assemble", dir / "claims", "k");
  CHECK(!r.loaded);
  CHECK_THAT(r.why, Catch::StartsWith("corrupt") && Catch::Contains("cannot come from"));
  CHECK(same_all_fields(data, before));
}
