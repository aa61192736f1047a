#include "pipeline/stage_state.h"

#include "pipeline/errors.h"
#include "pipeline/stage_state_codec.h"

namespace psm {
namespace {

using stage_state_detail::CorruptState;
using stage_state_detail::Decoder;
using stage_state_detail::Encoder;

// Element types written as raw arrays: no padding, so the bytes are exactly the fields.
static_assert(sizeof(Vec3) == 24 && sizeof(Mat3) == 72 && sizeof(Index3) == 24);
static_assert(sizeof(std::array<std::int32_t, 3>) == 12 && sizeof(std::array<std::int32_t, 4>) == 16);
static_assert(sizeof(std::array<RingSlot, 2>) == 16 && sizeof(ContactPair) == 16);
static_assert(sizeof(VertexLabel) == 1 && sizeof(FeatureKind) == 1);

void check(bool ok, const std::string& what) {
  if (!ok) throw CorruptState(what);
}

//! Every index in [0, n).
template <std::size_t N>
void check_indices(const std::vector<std::array<std::int32_t, N>>& items, std::size_t n, const char* what) {
  for (const auto& item : items)
    for (std::int32_t i : item)
      check(i >= 0 && static_cast<std::size_t>(i) < n,
            std::string(what) + ": index " + std::to_string(i) + " outside [0, " + std::to_string(n) + ")");
}

// ------------------------------------------------------------------------------------------------- images, ingest

void put_grid(Encoder& e, const Grid& g) {
  e.pod(g.size);
  e.pod(g.origin_mm);
  e.pod(g.spacing_mm);
  e.pod(g.direction);
}

Grid get_grid(Decoder& d) {
  Grid g;
  g.size = d.pod<Index3>();
  g.origin_mm = d.pod<Vec3>();
  g.spacing_mm = d.pod<Vec3>();
  g.direction = d.pod<Mat3>();
  for (std::int64_t s : g.size) check(s >= 0 && s <= (std::int64_t{1} << 31), "grid size " + std::to_string(s));
  return g;
}

void check_voxels(const Grid& g, std::size_t voxels, const char* what) {
  // sizes <= 2^31 each: the product of two fits, the third is checked by division
  const std::uint64_t ij = static_cast<std::uint64_t>(g.size[0]) * static_cast<std::uint64_t>(g.size[1]);
  const auto k = static_cast<std::uint64_t>(g.size[2]);
  const bool ok = ij == 0 || k == 0 ? voxels == 0 : (voxels % ij == 0 && voxels / ij == k);
  check(ok, std::string(what) + ": " + std::to_string(voxels) + " voxels for a grid of " + std::to_string(g.size[0]) +
                " x " + std::to_string(g.size[1]) + " x " + std::to_string(g.size[2]));
}

void put_volume(Encoder& e, const Volume& v, bool shuffle) {
  put_grid(e, v.grid);
  e.floats(v.voxels, shuffle);
}

Volume get_volume(Decoder& d, bool shuffle, const char* what) {
  Volume v;
  v.grid = get_grid(d);
  v.voxels = d.floats(shuffle, what);
  check_voxels(v.grid, v.voxels.size(), what);
  return v;
}

void put_mask(Encoder& e, const Mask& m) {
  put_grid(e, m.grid);
  e.pod_vector(m.voxels);
}

Mask get_mask(Decoder& d) {
  Mask m;
  m.grid = get_grid(d);
  m.voxels = d.pod_vector<std::uint8_t>("mask voxels");
  check_voxels(m.grid, m.voxels.size(), "mask");
  return m;
}

void put_exam(Encoder& e, const Exam& x, bool shuffle) {
  put_volume(e, x.image, shuffle);
  const ExamInfo& i = x.info;
  e.str(i.source_path);
  e.str(i.format);
  e.u8(static_cast<std::uint8_t>(i.modality));
  e.str(i.modality_source);
  e.str(i.stored_pixel_type);
  e.f64(i.rescale_slope);
  e.f64(i.rescale_intercept);
  for (const std::string* s :
       {&i.series_instance_uid, &i.study_instance_uid, &i.patient_id, &i.manufacturer, &i.series_description})
    e.str(*s);
  e.i64(i.file_count);
}

Exam get_exam(Decoder& d, bool shuffle) {
  Exam x;
  x.image = get_volume(d, shuffle, "exam voxels");
  ExamInfo& i = x.info;
  i.source_path = d.str("source_path");
  i.format = d.str("format");
  const std::uint8_t modality = d.u8();
  check(modality <= static_cast<std::uint8_t>(Modality::MR), "modality " + std::to_string(modality));
  i.modality = static_cast<Modality>(modality);
  i.modality_source = d.str("modality_source");
  i.stored_pixel_type = d.str("stored_pixel_type");
  i.rescale_slope = d.f64();
  i.rescale_intercept = d.f64();
  for (std::string* s :
       {&i.series_instance_uid, &i.study_instance_uid, &i.patient_id, &i.manufacturer, &i.series_description})
    *s = d.str("dicom identifier");
  i.file_count = d.i64();
  return x;
}

void put_seeds(Encoder& e, const SeedSet& seeds) {
  e.u64(seeds.size());
  for (const OrganSeeds& o : seeds) {
    e.str(o.organ);
    e.u64(o.points.size());
    for (const Seed& s : o.points) {
      e.str(s.label);
      e.pod(s.lps_mm);
    }
    e.str(o.source);
  }
}

SeedSet get_seeds(Decoder& d) {
  SeedSet seeds(d.count(24, "organs of the seed set"));
  for (OrganSeeds& o : seeds) {
    o.organ = d.str("organ");
    o.points.resize(d.count(8 + sizeof(Vec3), "seeds"));
    for (Seed& s : o.points) {
      s.label = d.str("seed label");
      s.lps_mm = d.pod<Vec3>();
    }
    o.source = d.str("seed source");
  }
  return seeds;
}

// ------------------------------------------------------------------------------------------------------ segment

void put_quad_sphere(Encoder& e, const QuadSphere& q) {
  e.i32(q.side);
  e.pod_vector(q.unit_positions);
  e.pod_vector(q.neighbours);
  e.pod_vector(q.triangles);
  e.u64(q.rings.size());
  for (const auto& r : q.rings) e.pod_vector(r);
  e.pod_vector(q.ring_slots);
}

QuadSphere get_quad_sphere(Decoder& d) {
  QuadSphere q;
  q.side = d.i32();
  q.unit_positions = d.pod_vector<Vec3>("quad-sphere vertices");
  q.neighbours = d.pod_vector<std::array<std::int32_t, 4>>("quad-sphere neighbours");
  q.triangles = d.pod_vector<std::array<std::int32_t, 3>>("quad-sphere triangles");
  q.rings.resize(d.count(8, "quad-sphere rings"));
  for (auto& r : q.rings) r = d.pod_vector<std::int32_t>("ring");
  q.ring_slots = d.pod_vector<std::array<RingSlot, 2>>("ring slots");
  const std::size_t n = q.unit_positions.size();
  check(q.neighbours.size() == n && q.ring_slots.size() == n, "quad-sphere: per-vertex arrays differ in size");
  check_indices(q.neighbours, n, "quad-sphere neighbours");
  check_indices(q.triangles, n, "quad-sphere triangles");
  for (const auto& r : q.rings)
    for (std::int32_t v : r) check(v >= 0 && static_cast<std::size_t>(v) < n, "ring vertex " + std::to_string(v));
  for (const auto& slots : q.ring_slots)
    for (const RingSlot& s : slots)
      check(s.ring == -1 ? s.position == -1
                         : s.ring >= 0 && static_cast<std::size_t>(s.ring) < q.rings.size() && s.position >= 0 &&
                               static_cast<std::size_t>(s.position) < q.rings[static_cast<std::size_t>(s.ring)].size(),
            "ring slot (" + std::to_string(s.ring) + ", " + std::to_string(s.position) + ")");
  return q;
}

void put_mesh(Encoder& e, const DeformedMesh& m) {
  e.i32(m.organ);
  e.i32(m.seed_index);
  e.f64(m.initial_radius_mm);
  e.pod_vector(m.positions_lps_mm);
  e.pod_vector(m.labels);
}

DeformedMesh get_mesh(Decoder& d, std::size_t vertex_count) {
  DeformedMesh m;
  m.organ = d.i32();
  m.seed_index = d.i32();
  m.initial_radius_mm = d.f64();
  m.positions_lps_mm = d.pod_vector<Vec3>("mesh positions");
  m.labels = d.pod_vector<VertexLabel>("mesh labels");
  check(m.positions_lps_mm.size() == vertex_count, "deformed mesh of " + std::to_string(m.positions_lps_mm.size()) +
                                                       " vertices on a quad-sphere of " + std::to_string(vertex_count));
  check(m.labels.empty() || m.labels.size() == vertex_count, "deformed mesh labels");
  for (VertexLabel l : m.labels)
    check(static_cast<std::uint8_t>(l) <= static_cast<std::uint8_t>(VertexLabel::Static),
          "vertex label " + std::to_string(static_cast<int>(l)));
  return m;
}

void put_window(Encoder& e, const IntensityWindow& w) {
  e.f64(w.lo);
  e.f64(w.hi);
}

IntensityWindow get_window(Decoder& d) {
  IntensityWindow w;
  w.lo = d.f64();
  w.hi = d.f64();
  return w;
}

void put_feature_model(Encoder& e, const FeatureModel& f) {
  e.pod_vector(f.kinds);
  e.u8(static_cast<std::uint8_t>(f.combine));
  e.f64(f.sphere_radius_mm);
  e.u64(f.seeds.size());
  for (const SeedSphereStats& s : f.seeds) {
    e.pod(s.centre_lps);
    e.u64(s.voxel_count);
    for (double v : {s.min, s.max, s.mean, s.stddev}) e.f64(v);
  }
  put_window(e, f.window);
  put_window(e, f.percentile);
  for (double v : {f.in_sphere_spread, f.organ_sigma, f.step_noise, f.gradient_threshold_per_mm}) e.f64(v);
  e.u64(f.gmm.components.size());
  for (const GmmComponent& c : f.gmm.components)
    for (double v : {c.weight, c.mean, c.variance}) e.f64(v);
  e.f64(f.gmm.log_likelihood);
  e.i32(f.gmm.iterations);
  e.boolean(f.gmm.converged);
  e.u64(f.gmm.sample_count);
  std::vector<std::int32_t> organ(f.gmm_organ.begin(), f.gmm_organ.end());
  e.pod_vector(organ);
  e.pod_vector(f.gmm_organ_share);
  e.f64(f.gmm_posterior_min);
}

FeatureModel get_feature_model(Decoder& d) {
  FeatureModel f;
  f.kinds = d.pod_vector<FeatureKind>("feature kinds");
  for (FeatureKind k : f.kinds) {
    const auto v = static_cast<std::uint8_t>(k);
    check(v == 1 || v == 2 || v == 4 || v == 8, "feature kind " + std::to_string(v));
  }
  const std::uint8_t combine = d.u8();
  check(combine <= static_cast<std::uint8_t>(FeatureCombine::All), "feature combine " + std::to_string(combine));
  f.combine = static_cast<FeatureCombine>(combine);
  f.sphere_radius_mm = d.f64();
  f.seeds.resize(d.count(sizeof(Vec3) + 8 + 4 * 8, "seed sphere stats"));
  for (SeedSphereStats& s : f.seeds) {
    s.centre_lps = d.pod<Vec3>();
    s.voxel_count = static_cast<std::size_t>(d.u64());
    for (double* v : {&s.min, &s.max, &s.mean, &s.stddev}) *v = d.f64();
  }
  f.window = get_window(d);
  f.percentile = get_window(d);
  for (double* v : {&f.in_sphere_spread, &f.organ_sigma, &f.step_noise, &f.gradient_threshold_per_mm}) *v = d.f64();
  f.gmm.components.resize(d.count(3 * 8, "gmm components"));
  for (GmmComponent& c : f.gmm.components)
    for (double* v : {&c.weight, &c.mean, &c.variance}) *v = d.f64();
  f.gmm.log_likelihood = d.f64();
  f.gmm.iterations = d.i32();
  f.gmm.converged = d.boolean("gmm converged");
  f.gmm.sample_count = static_cast<std::size_t>(d.u64());
  for (std::int32_t i : d.pod_vector<std::int32_t>("gmm organ components")) {
    check(i >= 0 && static_cast<std::size_t>(i) < f.gmm.components.size(), "gmm organ component " + std::to_string(i));
    f.gmm_organ.push_back(i);
  }
  f.gmm_organ_share = d.pod_vector<double>("gmm organ shares");
  f.gmm_posterior_min = d.f64();
  return f;
}

void put_labels(Encoder& e, const LabelCounts& c) {
  for (std::int64_t v : {c.free, c.solitary, c.flipping, c.mesh_intersecting, c.fixed}) e.i64(v);
}

LabelCounts get_labels(Decoder& d) {
  LabelCounts c;
  for (std::int64_t* v : {&c.free, &c.solitary, &c.flipping, &c.mesh_intersecting, &c.fixed}) *v = d.i64();
  return c;
}

constexpr std::size_t kRecordBytes = 4 + 6 * 8 + 5 * 8 + 6 * 8 + 4 + 8 * 8;

void put_record(Encoder& e, const IterationRecord& r) {
  e.i32(r.iteration);
  for (double v : {r.search_length_mm, r.mean_displacement_mm, r.max_displacement_mm, r.p99_displacement_mm, r.volume_ml,
                   r.volume_change_rel})
    e.f64(v);
  put_labels(e, r.labels);
  for (std::int64_t v : {r.border_hits, r.newly_static, r.guard_reverted, r.guard_static, r.guard_frozen, r.contact_moved})
    e.i64(v);
  e.i32(r.guard_rounds);
  for (double v : {r.contact_gap_mm, r.wall_s, r.mesh_steps_s, r.intermesh_s, r.guard_s, r.search_cpu_s, r.checks_cpu_s,
                   r.solve_cpu_s})
    e.f64(v);
}

IterationRecord get_record(Decoder& d) {
  IterationRecord r;
  r.iteration = d.i32();
  for (double* v : {&r.search_length_mm, &r.mean_displacement_mm, &r.max_displacement_mm, &r.p99_displacement_mm,
                    &r.volume_ml, &r.volume_change_rel})
    *v = d.f64();
  r.labels = get_labels(d);
  for (std::int64_t* v : {&r.border_hits, &r.newly_static, &r.guard_reverted, &r.guard_static, &r.guard_frozen, &r.contact_moved})
    *v = d.i64();
  r.guard_rounds = d.i32();
  for (double* v :
       {&r.contact_gap_mm, &r.wall_s, &r.mesh_steps_s, &r.intermesh_s, &r.guard_s, &r.search_cpu_s, &r.checks_cpu_s,
        &r.solve_cpu_s})
    *v = d.f64();
  return r;
}

void put_deform_result(Encoder& e, const DeformResult& r) {
  put_quad_sphere(e, r.sphere);
  e.u64(r.meshes.size());
  for (const DeformedMesh& m : r.meshes) put_mesh(e, m);
  e.u64(r.feature_models.size());
  for (const FeatureModel& f : r.feature_models) put_feature_model(e, f);
  e.u64(r.history.size());
  for (const IterationRecord& h : r.history) put_record(e, h);
  e.pod_vector(r.organ_contacts);
  e.boolean(r.converged);
  e.i32(r.iterations);
  e.u8(static_cast<std::uint8_t>(r.convergence_measure));
  e.f64(r.convergence_threshold);
  e.f64(r.wall_s);
}

DeformResult get_deform_result(Decoder& d) {
  DeformResult r;
  r.sphere = get_quad_sphere(d);
  r.meshes.resize(d.count(4 + 4 + 8 + 8 + 8, "deformed meshes"));
  for (DeformedMesh& m : r.meshes) m = get_mesh(d, r.sphere.unit_positions.size());
  r.feature_models.resize(d.count(8 + 1 + 8, "feature models"));
  for (FeatureModel& f : r.feature_models) f = get_feature_model(d);
  r.history.resize(d.count(kRecordBytes, "iteration records"));
  for (IterationRecord& h : r.history) h = get_record(d);
  r.organ_contacts = d.pod_vector<ContactPair>("organ contacts");
  const std::size_t n = r.sphere.unit_positions.size();
  for (const ContactPair& c : r.organ_contacts) {
    const bool ok = c.mesh_a >= 0 && c.mesh_b >= 0 && static_cast<std::size_t>(c.mesh_a) < r.meshes.size() &&
                    static_cast<std::size_t>(c.mesh_b) < r.meshes.size() && c.vertex_a >= 0 && c.vertex_b >= 0 &&
                    static_cast<std::size_t>(c.vertex_a) < n && static_cast<std::size_t>(c.vertex_b) < n;
    check(ok, "organ contact pair outside the meshes");
  }
  r.converged = d.boolean("converged");
  r.iterations = d.i32();
  const std::uint8_t measure = d.u8();
  check(measure <= static_cast<std::uint8_t>(ConvergenceMeasure::P99), "unknown convergence measure");
  r.convergence_measure = static_cast<ConvergenceMeasure>(measure);
  r.convergence_threshold = d.f64();
  r.wall_s = d.f64();
  return r;
}

void put_inflation(Encoder& e, const std::vector<InflationSnapshot>& snapshots) {
  e.u64(snapshots.size());
  for (const InflationSnapshot& s : snapshots) {
    e.i32(s.iteration);
    e.u64(s.positions_lps_mm.size());
    for (const std::vector<Vec3>& mesh : s.positions_lps_mm) e.pod_vector(mesh);
  }
}

//! Checked against the segmentation: one position array per deformed mesh, one position per quad-sphere vertex,
//! iterations increasing from 0.
std::vector<InflationSnapshot> get_inflation(Decoder& d, const std::optional<DeformResult>& segmentation) {
  std::vector<InflationSnapshot> snapshots(d.count(4 + 8, "inflation snapshots"));
  int previous = -1;
  for (InflationSnapshot& s : snapshots) {
    s.iteration = d.i32();
    check(s.iteration > previous,
          "inflation snapshot iteration " + std::to_string(s.iteration) + " after " + std::to_string(previous));
    previous = s.iteration;
    s.positions_lps_mm.resize(d.count(8, "inflation snapshot meshes"));
    for (std::vector<Vec3>& mesh : s.positions_lps_mm) mesh = d.pod_vector<Vec3>("inflation snapshot positions");
    check(segmentation.has_value(), "inflation snapshots without a segmentation");
    check(s.positions_lps_mm.size() == segmentation->meshes.size(),
          "inflation snapshot of " + std::to_string(s.positions_lps_mm.size()) + " meshes for " +
              std::to_string(segmentation->meshes.size()) + " deformed meshes");
    for (const std::vector<Vec3>& mesh : s.positions_lps_mm)
      check(mesh.size() == segmentation->sphere.unit_positions.size(),
            "inflation snapshot mesh of " + std::to_string(mesh.size()) + " vertices on a quad-sphere of " +
                std::to_string(segmentation->sphere.unit_positions.size()));
  }
  return snapshots;
}

// ----------------------------------------------------------------------------------------------- surfaces, tets

void put_surface(Encoder& e, const SurfaceMesh& s) {
  e.str(s.organ);
  e.pod_vector(s.vertices_lps_mm);
  e.pod_vector(s.triangles);
}

SurfaceMesh get_surface(Decoder& d) {
  SurfaceMesh s;
  s.organ = d.str("surface organ");
  s.vertices_lps_mm = d.pod_vector<Vec3>("surface vertices");
  s.triangles = d.pod_vector<std::array<std::int32_t, 3>>("surface triangles");
  check_indices(s.triangles, s.vertices_lps_mm.size(), "surface triangles");
  return s;
}

void put_tet_mesh(Encoder& e, const TetMesh& t) {
  e.pod_vector(t.vertices_lps_mm);
  e.pod_vector(t.tets);
  e.pod_vector(t.region);
  e.u64(t.organs.size());
  for (const std::string& o : t.organs) e.str(o);
}

TetMesh get_tet_mesh(Decoder& d) {
  TetMesh t;
  t.vertices_lps_mm = d.pod_vector<Vec3>("tet vertices");
  t.tets = d.pod_vector<std::array<std::int32_t, 4>>("tets");
  t.region = d.pod_vector<std::int32_t>("tet regions");
  t.organs.resize(d.count(8, "tet organs"));
  for (std::string& o : t.organs) o = d.str("tet organ");
  check_indices(t.tets, t.vertices_lps_mm.size(), "tets");
  return t;
}

// ------------------------------------------------------------------------------------------------------- stages

//! One stage's fields: how to write them, read them into scratch storage, and move them into the caller's data.
struct StageCodec {
  const char* name;
  void (*put)(Encoder&, const PipelineData&, bool shuffle);
  void (*get)(Decoder&, PipelineData&);
  void (*move)(PipelineData& from, PipelineData& to);
};

// Optional fields: a presence byte, then the value. Float arrays record whether they were shuffled.
const StageCodec kCodecs[] = {
    {"ingest",
     [](Encoder& e, const PipelineData& p, bool shuffle) {
       e.boolean(p.exam.has_value());
       if (p.exam) {
         e.boolean(shuffle);
         put_exam(e, *p.exam, shuffle);
       }
       put_seeds(e, p.seeds);
     },
     [](Decoder& d, PipelineData& p) {
       if (d.boolean("exam present")) {
         const bool shuffled = d.boolean("shuffled");
         p.exam = get_exam(d, shuffled);
       }
       p.seeds = get_seeds(d);
     },
     [](PipelineData& from, PipelineData& to) {
       to.exam = std::move(from.exam);
       to.seeds = std::move(from.seeds);
     }},
    {"preprocess",
     [](Encoder& e, const PipelineData& p, bool shuffle) {
       e.boolean(p.work_volume.has_value());
       if (p.work_volume) {
         e.boolean(shuffle);
         put_volume(e, *p.work_volume, shuffle);
       }
       e.pod(p.work_roi_in_exam.lo);
       e.pod(p.work_roi_in_exam.hi);
     },
     [](Decoder& d, PipelineData& p) {
       if (d.boolean("work volume present")) {
         const bool shuffled = d.boolean("shuffled");
         p.work_volume = get_volume(d, shuffled, "work volume voxels");
       }
       p.work_roi_in_exam.lo = d.pod<Index3>();
       p.work_roi_in_exam.hi = d.pod<Index3>();
     },
     [](PipelineData& from, PipelineData& to) {
       to.work_volume = std::move(from.work_volume);
       to.work_roi_in_exam = from.work_roi_in_exam;
     }},
    {"segment",
     [](Encoder& e, const PipelineData& p, bool) {
       e.u64(p.organs.size());
       for (const std::string& o : p.organs) e.str(o);
       e.boolean(p.segmentation.has_value());
       if (p.segmentation) put_deform_result(e, *p.segmentation);
       e.u64(p.organ_masks.size());
       for (const Mask& m : p.organ_masks) put_mask(e, m);
       put_inflation(e, p.inflation);
     },
     [](Decoder& d, PipelineData& p) {
       p.organs.resize(d.count(8, "organs"));
       for (std::string& o : p.organs) o = d.str("organ");
       if (d.boolean("segmentation present")) p.segmentation = get_deform_result(d);
       p.organ_masks.resize(d.count(sizeof(Grid) + 8, "organ masks"));
       for (Mask& m : p.organ_masks) m = get_mask(d);
       p.inflation = get_inflation(d, p.segmentation);
     },
     [](PipelineData& from, PipelineData& to) {
       to.organs = std::move(from.organs);
       to.segmentation = std::move(from.segmentation);
       to.organ_masks = std::move(from.organ_masks);
       to.inflation = std::move(from.inflation);
     }},
    {"assemble",
     [](Encoder& e, const PipelineData& p, bool) {
       e.u64(p.surfaces.size());
       for (const SurfaceMesh& s : p.surfaces) put_surface(e, s);
     },
     [](Decoder& d, PipelineData& p) {
       p.surfaces.resize(d.count(3 * 8, "surfaces"));
       for (SurfaceMesh& s : p.surfaces) s = get_surface(d);
     },
     [](PipelineData& from, PipelineData& to) { to.surfaces = std::move(from.surfaces); }},
    {"tetrahedralize",
     [](Encoder& e, const PipelineData& p, bool) {
       e.u64(p.tet_meshes.size());
       for (const TetMesh& t : p.tet_meshes) put_tet_mesh(e, t);
     },
     [](Decoder& d, PipelineData& p) {
       p.tet_meshes.resize(d.count(4 * 8, "tet meshes"));
       for (TetMesh& t : p.tet_meshes) t = get_tet_mesh(d);
     },
     [](PipelineData& from, PipelineData& to) { to.tet_meshes = std::move(from.tet_meshes); }},
    {"export", [](Encoder&, const PipelineData&, bool) {}, [](Decoder&, PipelineData&) {},
     [](PipelineData&, PipelineData&) {}},
};

const StageCodec& codec_of(const std::string& stage, const char* caller) {
  for (const StageCodec& c : kCodecs)
    if (stage == c.name) return c;
  throw InvalidInput(std::string(caller) + ": unknown stage '" + stage +
                     "' (ingest, preprocess, segment, assemble, tetrahedralize, export)");
}

}  // namespace

const std::vector<std::string>& stage_state_stages() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (const StageCodec& c : kCodecs) n.emplace_back(c.name);
    return n;
  }();
  return names;
}

void write_stage_state(const PipelineData& data, const std::string& stage, const std::filesystem::path& file,
                       const std::string& key, const StageStateWriteOptions& options) {
  const StageCodec& codec = codec_of(stage, "write_stage_state");
  stage_state_detail::write_state_file(file, stage, key, options.zlib_level,
                                       [&](Encoder& e) { codec.put(e, data, options.shuffle_floats); });
}

StageStateLoad read_stage_state(PipelineData& data, const std::string& stage, const std::filesystem::path& file,
                                const std::string& key) {
  const StageCodec& codec = codec_of(stage, "read_stage_state");
  PipelineData scratch;
  StageStateLoad r = stage_state_detail::read_state_file(file, stage, key, [&](Decoder& d) { codec.get(d, scratch); });
  if (r.loaded) codec.move(scratch, data);
  return r;
}

}  // namespace psm
