#include "support/synthetic_volumes.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <sstream>

#include "pipeline/errors.h"

namespace psm::test {
namespace {

namespace sv = synthetic;
constexpr double kPi = 3.14159265358979323846;

//! What the scene holds at one point.
struct Sample {
  float intensity = 0;
  bool truth = false;
};

//! An analytic scene: its sampling function, a lower bound on the distance (mm) from a point to the nearest boundary
//! of any of its shapes (so both outputs of sample() are constant within that distance), its grid and seeds.
struct Scene {
  Grid grid;
  std::function<Sample(const Vec3&)> sample;
  std::function<double(const Vec3&)> clearance;
  std::vector<Vec3> seeds;
};

Mat3 rotation_deg(const Vec3& axis, double degrees) {
  const Vec3 u = (1.0 / norm(axis)) * axis;
  const double a = degrees * kPi / 180.0, c = std::cos(a), s = std::sin(a), t = 1 - c;
  return {{{c + u[0] * u[0] * t, u[0] * u[1] * t - u[2] * s, u[0] * u[2] * t + u[1] * s},
           {u[1] * u[0] * t + u[2] * s, c + u[1] * u[1] * t, u[1] * u[2] * t - u[0] * s},
           {u[2] * u[0] * t - u[1] * s, u[2] * u[1] * t + u[0] * s, c + u[2] * u[2] * t}}};
}

Mat3 product(const Mat3& A, const Mat3& B) {
  Mat3 C{};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      for (int k = 0; k < 3; ++k) C[r][c] += A[r][k] * B[k][c];
  return C;
}

//! Grid of voxel size h whose voxel-centre hull is centred on `centre` (LPS) and spans at least extent_mm.
Grid centred_grid(const Vec3& centre, const Vec3& extent_mm, double h, const Mat3& direction = identity3()) {
  Grid g;
  g.spacing_mm = {h, h, h};
  g.direction = direction;
  for (int a = 0; a < 3; ++a)
    g.size[a] = std::max<std::int64_t>(8, static_cast<std::int64_t>(std::ceil(extent_mm[a] / h)));
  const Vec3 half{0.5 * static_cast<double>(g.size[0] - 1) * h, 0.5 * static_cast<double>(g.size[1] - 1) * h,
                  0.5 * static_cast<double>(g.size[2] - 1) * h};
  g.origin_mm = centre - mul(direction, half);
  return g;
}

double sphere_sdf(const Vec3& p, const Vec3& c, double r) { return norm(p - c) - r; }

//! Exact signed distance to the rounded box core [lo, hi] + ball(rho).
double rounded_box_sdf(const Vec3& q, const double (&core)[2][3], double rho) {
  double outside2 = 0, inside = -1e300;
  for (int a = 0; a < 3; ++a) {
    const double centre = 0.5 * (core[0][a] + core[1][a]), half = 0.5 * (core[1][a] - core[0][a]);
    const double d = std::abs(q[a] - centre) - half;
    outside2 += d > 0 ? d * d : 0.0;
    inside = std::max(inside, d);
  }
  return std::sqrt(outside2) + std::min(inside, 0.0) - rho;
}

//! Exact signed distance to the cylinder of radius a around the segment c + t u, t in [0, length] (flat ends).
double capped_cylinder_sdf(const Vec3& p, const Vec3& c, const Vec3& u, double length, double a) {
  const Vec3 q = p - c;
  const double t = dot(q, u);
  const double radial = norm(q - t * u) - a, axial = std::abs(t - 0.5 * length) - 0.5 * length;
  const double ox = std::max(radial, 0.0), oy = std::max(axial, 0.0);
  return std::sqrt(ox * ox + oy * oy) + std::min(std::max(radial, axial), 0.0);
}

// ------------------------------------------------------------------------------------------------------ scenes

Scene sphere_scene(double h) {
  const Vec3 c{-31.7, 18.4, -122.3};
  const double r = sv::sphere_radius_mm;
  Scene s;
  s.grid = centred_grid(c, {2 * r + 24, 2 * r + 24, 2 * r + 24}, h);
  s.sample = [=](const Vec3& p) {
    const bool in = sphere_sdf(p, c, r) <= 0;
    return Sample{in ? sv::organ : sv::background, in};
  };
  s.clearance = [=](const Vec3& p) { return std::abs(sphere_sdf(p, c, r)); };
  s.seeds = {c};
  return s;
}

Scene ellipsoid_scene(double h) {
  const Vec3 c{12.6, -40.2, 57.9};
  const Mat3 R =
      product(rotation_deg({0, 0, 1}, 30), product(rotation_deg({0, 1, 0}, 20), rotation_deg({1, 0, 0}, 10)));
  const Mat3 Rt = transpose(R);
  const double* ax = sv::ellipsoid_axes_mm;
  const double min_axis = std::min({ax[0], ax[1], ax[2]});
  // |D^-1 q| is Lipschitz with constant 1 / min axis, so (|D^-1 q| - 1) min_axis bounds the distance to the surface.
  auto g = [=](const Vec3& p) {
    const Vec3 q = mul(Rt, p - c);
    return norm(Vec3{q[0] / ax[0], q[1] / ax[1], q[2] / ax[2]});
  };
  Scene s;
  const double e = 2 * ax[0] + 16;  // a cube around the longest axis holds every rotation
  s.grid = centred_grid(c, {e, e, e}, h, product(rotation_deg({0, 0, 1}, 15), rotation_deg({1, 0, 0}, -10)));
  s.sample = [=](const Vec3& p) {
    const bool in = g(p) <= 1.0;
    return Sample{in ? sv::organ : sv::background, in};
  };
  s.clearance = [=](const Vec3& p) { return std::abs(g(p) - 1.0) * min_axis; };
  s.seeds = {c};
  return s;
}

Scene c_shape_scene(double h) {
  const Vec3 c{-8.1, 25.8, -71.3};
  const double R = sv::c_arc_radius_mm, r = sv::c_tube_radius_mm;
  const double gap = (360.0 - sv::c_arc_degrees) * kPi / 180.0;  // centred on +x
  const double phi0 = 0.5 * gap, phi1 = 2 * kPi - 0.5 * gap;
  const Vec3 e0{R * std::cos(phi0), R * std::sin(phi0), 0}, e1{R * std::cos(phi1), R * std::sin(phi1), 0};
  auto arc_distance = [=](const Vec3& p) {
    const Vec3 q = p - c;
    double phi = std::atan2(q[1], q[0]);
    if (phi < 0) phi += 2 * kPi;
    if (phi >= phi0 && phi <= phi1) return std::hypot(std::hypot(q[0], q[1]) - R, q[2]);
    return std::min(norm(q - e0), norm(q - e1));
  };
  Scene s;
  s.grid = centred_grid(c, {2 * (R + r) + 16, 2 * (R + r) + 16, 2 * r + 16}, h);
  s.sample = [=](const Vec3& p) {
    const bool in = arc_distance(p) <= r;
    return Sample{in ? sv::organ : sv::background, in};
  };
  s.clearance = [=](const Vec3& p) { return std::abs(arc_distance(p) - r); };
  for (double deg : {90.0, 180.0, 270.0})
    s.seeds.push_back(c + Vec3{R * std::cos(deg * kPi / 180), R * std::sin(deg * kPi / 180), 0});
  return s;
}

Scene l_shape_scene(double h) {
  const Vec3 o{-52.0, -11.3, 33.6};  // LPS position of the local frame's origin
  const double rho = sv::l_round_mm;
  auto sdf = [=](const Vec3& p) {
    const Vec3 q = p - o;
    return std::min(rounded_box_sdf(q, sv::l_arm_a_core_mm, rho), rounded_box_sdf(q, sv::l_arm_b_core_mm, rho));
  };
  Scene s;
  // local bounding box [-4, 44] x [-4, 44] x [-4, 16]
  s.grid = centred_grid(o + Vec3{20, 20, 6}, {48 + 16, 48 + 16, 20 + 16}, h);
  s.sample = [=](const Vec3& p) {
    const bool in = sdf(p) <= 0;
    return Sample{in ? sv::organ : sv::background, in};
  };
  s.clearance = [=](const Vec3& p) {
    const Vec3 q = p - o;
    return std::min(std::abs(rounded_box_sdf(q, sv::l_arm_a_core_mm, rho)),
                    std::abs(rounded_box_sdf(q, sv::l_arm_b_core_mm, rho)));
  };
  s.seeds = {o + Vec3{32, 6, 6}, o + Vec3{8, 32, 6}};
  return s;
}

Scene touching_balls_scene(double h) {
  const double r = sv::touching_radius_mm, d = sv::touching_distance_mm, slab = sv::touching_slab_mm;
  const Vec3 c1{20.4, 3.3, -95.8}, c2 = c1 + Vec3{d, 0, 0};
  const double mid = c1[0] + 0.5 * d;
  Scene s;
  s.grid = centred_grid(c1 + Vec3{0.5 * d, 0, 0}, {d + 2 * r + 16, 2 * r + 16, 2 * r + 16}, h);
  s.sample = [=](const Vec3& p) {
    const bool in1 = sphere_sdf(p, c1, r) <= 0, in2 = sphere_sdf(p, c2, r) <= 0;
    Sample out;
    if (in1 || in2) out.intensity = std::abs(p[0] - mid) <= 0.5 * slab ? sv::faint_boundary : sv::organ;
    out.truth = in1 && p[0] <= mid;
    return out;
  };
  s.clearance = [=](const Vec3& p) {
    return std::min({std::abs(sphere_sdf(p, c1, r)), std::abs(sphere_sdf(p, c2, r)),
                     std::abs(std::abs(p[0] - mid) - 0.5 * slab), std::abs(p[0] - mid)});
  };
  s.seeds = {c1, c1 + Vec3{-6, 3, -2}};
  return s;
}

Scene protrusion_scene(double h) {
  const double r = sv::protrusion_ball_mm, a = sv::protrusion_radius_mm, len = r + sv::protrusion_length_mm;
  const Vec3 c{-3.9, -27.2, -150.4};
  const Vec3 u = (1.0 / norm(Vec3{1, 0.35, -0.2})) * Vec3{1, 0.35, -0.2};
  auto ball = [=](const Vec3& p) { return sphere_sdf(p, c, r); };
  auto tube = [=](const Vec3& p) { return capped_cylinder_sdf(p, c, u, len, a); };
  Scene s;
  s.grid = centred_grid(c + 7.5 * u, {72, 60, 60}, h);
  s.sample = [=](const Vec3& p) {
    const bool in = std::min(ball(p), tube(p)) <= 0;
    return Sample{in ? sv::organ : sv::background, in};
  };
  s.clearance = [=](const Vec3& p) { return std::min(std::abs(ball(p)), std::abs(tube(p))); };
  s.seeds = {c};
  return s;
}

Scene border_cut_scene(double h) {
  const double r = sv::border_ball_mm, depth = sv::border_centre_depth_mm;
  const Vec3 c{-20.3, 41.7, -88.2};
  Scene s;
  s.grid = centred_grid(c, {48, 2 * r + 16, 2 * r + 16}, h);
  s.grid.origin_mm[0] = c[0] - depth + 0.5 * h;  // the first voxel layer's outer face is `depth` from the centre
  s.sample = [=](const Vec3& p) {
    const bool in = sphere_sdf(p, c, r) <= 0;
    return Sample{in ? sv::organ : sv::background, in};
  };
  s.clearance = [=](const Vec3& p) { return std::abs(sphere_sdf(p, c, r)); };
  s.seeds = {c + Vec3{6, 0, 0}};
  return s;
}

Scene vessels_cyst_scene(double h) {
  const double r = sv::vc_ball_mm, rv = sv::vc_vessel_radius_mm, rc = sv::vc_cyst_radius_mm;
  const Vec3 c{9.8, -14.6, -60.1};
  const Vec3 vessel_point = c + Vec3{6, 0, 0};
  const Vec3 v = (1.0 / norm(Vec3{0.25, 1, 0.15})) * Vec3{0.25, 1, 0.15};
  const Vec3 cyst_centre = c + Vec3{-10, 4, -7};
  auto line_distance = [=](const Vec3& p) {
    const Vec3 q = p - vessel_point;
    return norm(q - dot(q, v) * v);
  };
  Scene s;
  s.grid = centred_grid(c, {2 * r + 16, 2 * r + 16, 2 * r + 16}, h);
  s.sample = [=](const Vec3& p) {
    Sample out;
    out.truth = sphere_sdf(p, c, r) <= 0;
    if (out.truth)
      out.intensity =
          sphere_sdf(p, cyst_centre, rc) <= 0 ? sv::cyst : (line_distance(p) <= rv ? sv::vessel : sv::organ);
    return out;
  };
  s.clearance = [=](const Vec3& p) {
    return std::min(
        {std::abs(sphere_sdf(p, c, r)), std::abs(sphere_sdf(p, cyst_centre, rc)), std::abs(line_distance(p) - rv)});
  };
  s.seeds = {c + Vec3{-4, -10, 8}, c + Vec3{10, 8, -8}};
  return s;
}

// ------------------------------------------------------------------------------------------------------ render

//! Standard normal pairs by Box-Muller from raw mt19937 words (portable, unlike std::normal_distribution).
class Normal {
 public:
  explicit Normal(std::uint32_t seed) : rng_(seed) {}
  double operator()() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = (static_cast<double>(rng_()) + 1.0) / 4294967297.0;  // (0, 1): log is finite
    const double u2 = static_cast<double>(rng_()) / 4294967296.0;
    const double m = std::sqrt(-2.0 * std::log(u1));
    spare_ = m * std::sin(2.0 * kPi * u2);
    has_spare_ = true;
    return m * std::cos(2.0 * kPi * u2);
  }

 private:
  std::mt19937 rng_;
  double spare_ = 0;
  bool has_spare_ = false;
};

SyntheticVolume render(const std::string& name, const Scene& scene, const SyntheticOptions& o, std::uint32_t salt) {
  const Grid& g = scene.grid;
  SyntheticVolume out;
  out.name = name;
  out.voxel_mm = o.voxel_mm;
  out.volume = Volume(g, 0.0f);
  out.truth = Mask(g, 0);
  out.seeds_lps_mm = scene.seeds;
  const int n = o.supersampling;
  const double pure_clearance = 0.5 * std::sqrt(3.0) * o.voxel_mm * (1.0 + 1e-9);
  const int sub_count = n * n * n;
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 ijk{static_cast<double>(i), static_cast<double>(j), static_cast<double>(k)};
        const Vec3 p = g.index_to_lps(ijk);
        const std::size_t v = out.volume.linear(i, j, k);
        if (scene.clearance(p) > pure_clearance) {
          const Sample s = scene.sample(p);
          out.volume.voxels[v] = s.intensity;
          out.truth.voxels[v] = s.truth ? 1 : 0;
          continue;
        }
        double sum = 0;
        int inside = 0;
        for (int c = 0; c < n; ++c)
          for (int b = 0; b < n; ++b)
            for (int a = 0; a < n; ++a) {
              const Vec3 sub{ijk[0] + (a + 0.5) / n - 0.5, ijk[1] + (b + 0.5) / n - 0.5, ijk[2] + (c + 0.5) / n - 0.5};
              const Sample s = scene.sample(g.index_to_lps(sub));
              sum += s.intensity;
              inside += s.truth ? 1 : 0;
            }
        out.volume.voxels[v] = static_cast<float>(sum / sub_count);
        out.truth.voxels[v] = 2 * inside >= sub_count ? 1 : 0;
      }
  if (o.noise_sigma > 0) {
    Normal normal(o.seed ^ (0x9E3779B9u * (salt + 1)));
    for (float& x : out.volume.voxels) x = static_cast<float>(x + o.noise_sigma * normal());
  }
  return out;
}

void check_options(const SyntheticOptions& o) {
  std::ostringstream s;
  if (!(o.voxel_mm >= 0.25 && o.voxel_mm <= 4.0)) s << "voxel_mm is " << o.voxel_mm << " (must be 0.25..4); ";
  if (!std::isfinite(o.noise_sigma) || o.noise_sigma < 0)
    s << "noise_sigma is " << o.noise_sigma << " (must be >= 0); ";
  if (o.supersampling < 1 || o.supersampling > 8) s << "supersampling is " << o.supersampling << " (must be 1..8); ";
  if (!s.str().empty()) throw InvalidInput("make_synthetic_volume: " + s.str().substr(0, s.str().size() - 2));
}

struct Entry {
  const char* name;
  Scene (*scene)(double h);
};
constexpr Entry kFixtures[] = {
    {"sphere", sphere_scene},         {"ellipsoid", ellipsoid_scene},           {"c_shape", c_shape_scene},
    {"l_shape", l_shape_scene},       {"touching_balls", touching_balls_scene}, {"protrusion", protrusion_scene},
    {"border_cut", border_cut_scene}, {"vessels_cyst", vessels_cyst_scene}};

}  // namespace

std::vector<std::string> synthetic_volume_names() {
  std::vector<std::string> names;
  for (const Entry& e : kFixtures) names.emplace_back(e.name);
  return names;
}

SyntheticVolume make_synthetic_volume(const std::string& name, const SyntheticOptions& options) {
  check_options(options);
  for (std::uint32_t f = 0; f < std::size(kFixtures); ++f)
    if (name == kFixtures[f].name) return render(name, kFixtures[f].scene(options.voxel_mm), options, f);
  std::string known;
  for (const Entry& e : kFixtures) known += std::string(known.empty() ? "" : ", ") + e.name;
  throw InvalidInput("make_synthetic_volume: unknown fixture '" + name + "' (known: " + known + ")");
}

std::vector<SyntheticVolume> make_all_synthetic_volumes(const SyntheticOptions& options) {
  std::vector<SyntheticVolume> all;
  for (const std::string& n : synthetic_volume_names()) all.push_back(make_synthetic_volume(n, options));
  return all;
}

}  // namespace psm::test
