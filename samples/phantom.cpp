#include "samples/phantom.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <sstream>
#include <thread>
#include <vector>

#include "pipeline/errors.h"

namespace psm {
namespace {

// ---------------------------------------------------------------------------------------------------------------
// Anatomy, in "design" millimetres: LPS axes (+x patient left, +y posterior, +z superior), origin at the body axis in
// the middle of the field of view, adult size. The world point p maps to the design point (p - centre) / scale.

enum Tissue : std::uint8_t {
  Air, Lung, Fat, Skin, Muscle, Liver, LiverVessel, LiverCyst, KidneyRight, KidneyLeft, Spleen, Bile, GutWall,
  GutFluid, GutGas, Heart, Aorta, Csf, CorticalBone, Marrow, TissueCount
};

constexpr std::array<float, TissueCount> kHu{
    phantom_hu::air,        phantom_hu::lung,          phantom_hu::fat,         phantom_hu::skin,
    phantom_hu::muscle,     phantom_hu::liver,         phantom_hu::liver_vessel, phantom_hu::liver_cyst,
    phantom_hu::kidney,     phantom_hu::kidney,        phantom_hu::spleen,      phantom_hu::bile,
    phantom_hu::stomach_wall, phantom_hu::stomach_fluid, phantom_hu::air,       phantom_hu::heart,
    phantom_hu::aorta,      phantom_hu::csf,           phantom_hu::cortical_bone, phantom_hu::marrow};

constexpr bool is_liver(Tissue t) { return t == Liver || t == LiverVessel || t == LiverCyst; }

struct Ellipsoid {
  Vec3 c, r;
};
struct Tube {  //!< capsule: segment a-b, radius r
  Vec3 a, b;
  double r;
};
struct Rib {
  double z_posterior;  //!< height where the rib leaves the spine
  double max_angle;    //!< how far it reaches round towards the front (rad from posterior)
};

// Body: elliptic cylinder with skin, subcutaneous fat and the muscle wall as inward offsets of the outline.
constexpr double kBodyA = 150, kBodyB = 110, kSkin = 2, kSubcutFat = 14, kWall = 12;
constexpr double kCavityA = kBodyA - kSkin - kSubcutFat - kWall, kCavityB = kBodyB - kSkin - kSubcutFat - kWall;
constexpr double kDesignMargin = 6;                     //!< air around the body, per side
constexpr Vec3 kDesignExtent{2 * (kBodyA + kDesignMargin), 2 * (kBodyB + kDesignMargin), 240};
constexpr double kRibHalfThickness = 4, kRibHalfHeight = 5.5, kRibDrop = 80, kRibSpineGap = 0.22;
constexpr std::array<Rib, 7> kRibs{
    {{140, 2.6}, {115, 2.6}, {90, 2.5}, {65, 2.4}, {40, 2.2}, {15, 1.8}, {-10, 1.3}}};
constexpr double kDiaphragm = 5;  //!< thickness below the dome surface

// Liver: smooth union of three lobes, a smooth-subtracted gallbladder fossa, the kidney impression (hard subtraction:
// the kidney wins), and clipped by the body wall and the diaphragm, so it touches all three without a fat gap.
constexpr Ellipsoid kRightLobe{{-66, -2, 12}, {64, 68, 70}};
constexpr Ellipsoid kLeftLobe{{8, -38, 40}, {58, 28, 32}};
constexpr Ellipsoid kInferiorLobe{{-75, -10, -45}, {40, 45, 35}};
constexpr Ellipsoid kFossa{{-38, -42, -30}, {16, 18, 32}};
constexpr Ellipsoid kGallbladder{{-38, -42, -30}, {14.5, 16.5, 30.5}};
constexpr double kLobeBlend = 20, kInferiorBlend = 16, kFossaBlend = 5;
constexpr Vec3 kLiverLo{-136, -76, -86}, kLiverHi{72, 72, 88};  //!< bounding box of the lobes, with blend margin
constexpr std::array<Tube, 7> kVessels{{
    {{-25, 12, -12}, {-55, 8, 2}, 6},    // right portal vein
    {{-55, 8, 2}, {-95, -25, 0}, 4},     // anterior branch
    {{-55, 8, 2}, {-100, 30, -10}, 4},   // posterior branch
    {{-25, 12, -12}, {10, -30, 30}, 4.5},  // left portal vein
    {{-35, 40, 62}, {-105, 5, 35}, 5},   // right hepatic vein
    {{-30, 35, 62}, {-50, -45, 20}, 4},  // middle hepatic vein
    {{-25, 38, 62}, {15, -20, 50}, 3.5}  // left hepatic vein
}};
constexpr Ellipsoid kCyst{{-85, -30, 35}, {12, 12, 12}};

constexpr Ellipsoid kKidneyRight{{-68, 58, -55}, {30, 25, 58}};
constexpr Ellipsoid kKidneyLeft{{66, 58, -58}, {27, 24, 52}};
constexpr Ellipsoid kSpleen{{88, 40, 35}, {30, 42, 48}};
constexpr Ellipsoid kStomach{{60, -20, 30}, {42, 40, 50}};
constexpr Ellipsoid kStomachLumen{{60, -20, 30}, {38, 36, 46}};
constexpr double kStomachGasLevel = 55;
constexpr Ellipsoid kHeart{{15, -25, 100}, {55, 50, 45}};
// Bowel below the liver: colon (gas-filled) and small-bowel loops (fluid), as capsules with a wall.
constexpr double kBowelTop = -15;  //!< nothing of the bowel lies above this height
constexpr std::array<Tube, 3> kColon{{{{-95, -5, -150}, {-92, -20, -62}, 17},
                                      {{-92, -20, -62}, {70, -45, -40}, 16},
                                      {{70, -45, -40}, {95, 0, -150}, 16}}};
constexpr std::array<Tube, 6> kSmallBowel{{{{-50, -50, -80}, {40, -55, -75}, 11},
                                           {{40, -55, -75}, {-45, -30, -100}, 11},
                                           {{-45, -30, -100}, {45, -20, -110}, 11},
                                           {{45, -20, -110}, {-40, -55, -125}, 11},
                                           {{-40, -55, -125}, {40, -40, -145}, 11},
                                           {{-20, -10, -70}, {25, 0, -140}, 10}}};
constexpr double kColonWall = 3, kSmallBowelWall = 2.5;
constexpr double kPsoasX = 45, kPsoasY = 50;  //!< psoas muscles below z = 0, widening downwards
// Spine and great vessels: cylinders along z (centre x, centre y, radius).
constexpr double kVertebraY = 48, kVertebraR = 17, kCortex = 2, kCanalY = 74, kCanalR = 8, kArchR = 13;
constexpr double kParaspinalX = 30, kParaspinalY = 80, kParaspinalA = 22, kParaspinalB = 16;
constexpr double kAortaX = 14, kAortaY = 24, kAortaR = 11;

double sq(double v) { return v * v; }

double ellipse2(double x, double y, double a, double b) { return sq(x / a) + sq(y / b); }

double ellipsoid2(const Vec3& q, const Ellipsoid& e) {
  return sq((q[0] - e.c[0]) / e.r[0]) + sq((q[1] - e.c[1]) / e.r[1]) + sq((q[2] - e.c[2]) / e.r[2]);
}

//! Approximate signed distance to an ellipsoid (exact sign, good near the surface; Quilez's bound).
double sd_ellipsoid(const Vec3& q, const Ellipsoid& e) {
  const double a = (q[0] - e.c[0]) / e.r[0], b = (q[1] - e.c[1]) / e.r[1], c = (q[2] - e.c[2]) / e.r[2];
  const double k0 = std::sqrt(a * a + b * b + c * c);
  const double k1 = std::sqrt(sq(a / e.r[0]) + sq(b / e.r[1]) + sq(c / e.r[2]));
  if (k1 < 1e-12) return -std::min({e.r[0], e.r[1], e.r[2]});
  return k0 * (k0 - 1.0) / k1;
}

double smooth_min(double a, double b, double k) {
  const double h = std::max(k - std::abs(a - b), 0.0) / k;
  return std::min(a, b) - h * h * k * 0.25;
}

double segment_distance2(const Vec3& q, const Tube& t) {
  const Vec3 ab = t.b - t.a, aq = q - t.a;
  const double u = std::clamp(dot(aq, ab) / dot(ab, ab), 0.0, 1.0);
  const Vec3 d = aq - u * ab;
  return dot(d, d);
}

double liver_sdf(const Vec3& q) {
  double d = smooth_min(sd_ellipsoid(q, kRightLobe), sd_ellipsoid(q, kLeftLobe), kLobeBlend);
  d = smooth_min(d, sd_ellipsoid(q, kInferiorLobe), kInferiorBlend);
  return -smooth_min(-d, sd_ellipsoid(q, kFossa), kFossaBlend);  // smooth subtraction of the fossa
}

//! Dome of the diaphragm: the right dome higher than the left, dropping towards the front and the back.
double diaphragm_z(double x, double y) {
  const double right = 84 - sq(x + 62) / 220, left = 76 - sq(x - 60) / 220;
  return std::max(right, left) - sq(y - 5) / 260;
}

Tissue wall_tissue(double x, double y, double z) {
  const double am = kCavityA + kWall / 2, bm = kCavityB + kWall / 2;
  const double rn = std::sqrt(ellipse2(x, y, am, bm)), rr = std::hypot(x, y);
  const double radial = rr * (1.0 - 1.0 / rn);  // signed distance from the wall's mid-line, along the ray from the axis
  if (std::abs(radial) >= kRibHalfThickness) return Muscle;
  const double alpha = std::atan2(x, y);  // 0 = posterior, +-pi = anterior
  const double a = std::abs(alpha);
  if (a < kRibSpineGap) return Muscle;
  const double drop = kRibDrop * 0.5 * (1.0 - std::cos(alpha));  // ribs slope down towards the front
  for (const Rib& rib : kRibs) {
    if (a > rib.max_angle) continue;
    const double dz = z - (rib.z_posterior - drop);
    if (std::abs(dz) >= kRibHalfHeight) continue;
    const double r2 = sq(radial / kRibHalfThickness) + sq(dz / kRibHalfHeight);
    if (r2 < 1.0) return r2 > 0.45 ? CorticalBone : Marrow;
  }
  return Muscle;
}

//! The tissue at design point q (mm).
Tissue classify(const Vec3& q) {
  const double x = q[0], y = q[1], z = q[2];
  if (ellipse2(x, y, kBodyA, kBodyB) >= 1) return Air;
  if (ellipse2(x, y, kBodyA - kSkin, kBodyB - kSkin) >= 1) return Skin;
  if (ellipse2(x, y, kBodyA - kSkin - kSubcutFat, kBodyB - kSkin - kSubcutFat) >= 1) return Fat;
  if (ellipse2(x, y, kCavityA, kCavityB) >= 1) return wall_tissue(x, y, z);

  // Spine, back muscles and aorta run through every slice.
  const double canal2 = sq(x) + sq(y - kCanalY);
  if (canal2 < sq(kCanalR)) return Csf;
  if (canal2 < sq(kArchR)) return CorticalBone;
  const double body2 = sq(x) + sq(y - kVertebraY);
  if (body2 < sq(kVertebraR)) return body2 > sq(kVertebraR - kCortex) ? CorticalBone : Marrow;
  if (ellipse2(std::abs(x) - kParaspinalX, y - kParaspinalY, kParaspinalA, kParaspinalB) < 1) return Muscle;
  if (z < 0 && sq(std::abs(x) - kPsoasX) + sq(y - kPsoasY) < sq(8 - 0.1 * z)) return Muscle;
  if (sq(x - kAortaX) + sq(y - kAortaY) < sq(kAortaR)) return Aorta;

  const double dome = diaphragm_z(x, y);
  if (z > dome) return ellipsoid2(q, kHeart) < 1 ? Heart : Lung;
  if (z > dome - kDiaphragm) return Muscle;

  if (ellipsoid2(q, kKidneyRight) < 1) return KidneyRight;
  if (ellipsoid2(q, kKidneyLeft) < 1) return KidneyLeft;
  if (ellipsoid2(q, kGallbladder) < 1) return Bile;
  if (x > kLiverLo[0] && x < kLiverHi[0] && y > kLiverLo[1] && y < kLiverHi[1] && z > kLiverLo[2] &&
      z < kLiverHi[2] && liver_sdf(q) < 0) {
    if (ellipsoid2(q, kCyst) < 1) return LiverCyst;
    for (const Tube& t : kVessels)
      if (segment_distance2(q, t) < sq(t.r)) return LiverVessel;
    return Liver;
  }
  if (ellipsoid2(q, kStomach) < 1) {
    if (ellipsoid2(q, kStomachLumen) >= 1) return GutWall;
    return z > kStomachGasLevel ? GutGas : GutFluid;
  }
  if (z < kBowelTop) {
    for (const Tube& t : kColon) {
      const double d2 = segment_distance2(q, t);
      if (d2 < sq(t.r)) return d2 < sq(t.r - kColonWall) ? GutGas : GutWall;
    }
    for (const Tube& t : kSmallBowel) {
      const double d2 = segment_distance2(q, t);
      if (d2 < sq(t.r)) return d2 < sq(t.r - kSmallBowelWall) ? GutFluid : GutWall;
    }
  }
  if (ellipsoid2(q, kSpleen) < 1) return Spleen;
  return Fat;
}

// ---------------------------------------------------------------------------------------------------------------
// Rendering: tissue at every voxel corner and centre; a voxel whose nine points agree is pure, the others are
// supersampled (n^3 points inside the voxel), averaging HU and voting the masks.

enum Purity : std::uint8_t { Mixed = 0, PureLiverParenchyma = 1, PureKidney = 2 };

struct Placement {
  Grid grid;
  Vec3 centre;  //!< world position of the design origin
  double scale = 1;
  Vec3 to_design(double i, double j, double k) const {
    return {(grid.origin_mm[0] + i * grid.spacing_mm[0] - centre[0]) / scale,
            (grid.origin_mm[1] + j * grid.spacing_mm[1] - centre[1]) / scale,
            (grid.origin_mm[2] + k * grid.spacing_mm[2] - centre[2]) / scale};
  }
};

struct Rendered {
  std::vector<float> hu;
  std::vector<std::uint8_t> liver, kidney, purity;
};

std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

//! Adds Gaussian noise (own Box-Muller over mt19937_64, one stream per slice), rounds and clips to the CT range.
void finish_slice(float* hu, std::size_t n, std::int64_t k, const PhantomOptions& options) {
  std::mt19937_64 rng(splitmix64(options.seed ^ splitmix64(static_cast<std::uint64_t>(k) + 1)));
  const double sigma = options.noise_sigma_hu;
  double spare = 0;
  bool have_spare = false;
  for (std::size_t v = 0; v < n; ++v) {
    double value = hu[v];
    if (sigma > 0) {
      double g;
      if (have_spare) {
        g = spare;
        have_spare = false;
      } else {
        const double u1 = (static_cast<double>(rng() >> 11) + 1.0) * 0x1p-53;  // (0, 1]
        const double u2 = static_cast<double>(rng() >> 11) * 0x1p-53;
        const double r = std::sqrt(-2.0 * std::log(u1)), t = 2.0 * std::numbers::pi * u2;
        g = r * std::cos(t);
        spare = r * std::sin(t);
        have_spare = true;
      }
      value += sigma * g;
    }
    hu[v] = static_cast<float>(std::clamp(std::nearbyint(value), -1024.0, 3071.0));
  }
}

void render_slabs(const Placement& f, const PhantomOptions& options, std::int64_t k0, std::int64_t k1, Rendered& out) {
  const std::int64_t nx = f.grid.size[0], ny = f.grid.size[1];
  const std::int64_t cx = nx + 1, cy = ny + 1;
  std::vector<Tissue> below(static_cast<std::size_t>(cx * cy)), above(below.size());
  auto corner_plane = [&](std::int64_t k, std::vector<Tissue>& plane) {
    for (std::int64_t j = 0; j < cy; ++j)
      for (std::int64_t i = 0; i < cx; ++i)
        plane[static_cast<std::size_t>(i + cx * j)] = classify(f.to_design(i - 0.5, j - 0.5, k - 0.5));
  };
  const int n = options.supersampling;
  std::vector<double> offsets(static_cast<std::size_t>(n));
  for (int a = 0; a < n; ++a) offsets[static_cast<std::size_t>(a)] = (a + 0.5) / n - 0.5;
  const double n3 = static_cast<double>(n) * n * n;

  corner_plane(k0, below);
  for (std::int64_t k = k0; k < k1; ++k) {
    corner_plane(k + 1, above);
    for (std::int64_t j = 0; j < ny; ++j) {
      for (std::int64_t i = 0; i < nx; ++i) {
        const std::size_t v = static_cast<std::size_t>(i + nx * (j + ny * k));
        const Tissue centre = classify(f.to_design(static_cast<double>(i), static_cast<double>(j),
                                                   static_cast<double>(k)));
        bool pure = true;
        for (std::int64_t dj = 0; dj < 2 && pure; ++dj)
          for (std::int64_t di = 0; di < 2 && pure; ++di) {
            const std::size_t c = static_cast<std::size_t>(i + di + cx * (j + dj));
            pure = below[c] == centre && above[c] == centre;
          }
        if (pure) {
          out.hu[v] = kHu[centre];
          out.liver[v] = is_liver(centre);
          out.kidney[v] = centre == KidneyRight;
          out.purity[v] = centre == Liver ? PureLiverParenchyma : centre == KidneyRight ? PureKidney : Mixed;
          continue;
        }
        double sum = 0;
        int liver = 0, kidney = 0;
        for (double ok : offsets)
          for (double oj : offsets)
            for (double oi : offsets) {
              const Tissue t = classify(f.to_design(i + oi, j + oj, k + ok));
              sum += kHu[t];
              liver += is_liver(t);
              kidney += t == KidneyRight;
            }
        out.hu[v] = static_cast<float>(sum / n3);
        out.liver[v] = 2 * liver >= n3;
        out.kidney[v] = 2 * kidney >= n3;
        out.purity[v] = Mixed;
      }
    }
    finish_slice(out.hu.data() + nx * ny * k, static_cast<std::size_t>(nx * ny), k, options);
    std::swap(below, above);
  }
}

Rendered render(const Placement& f, const PhantomOptions& options) {
  const std::size_t count = static_cast<std::size_t>(f.grid.voxel_count());
  Rendered out{std::vector<float>(count), std::vector<std::uint8_t>(count), std::vector<std::uint8_t>(count),
               std::vector<std::uint8_t>(count)};
  const std::int64_t nz = f.grid.size[2];
  const std::int64_t threads =
      std::clamp<std::int64_t>(static_cast<std::int64_t>(std::thread::hardware_concurrency()), 1, std::min<std::int64_t>(nz, 16));
  std::vector<std::thread> pool;
  for (std::int64_t t = 1; t < threads; ++t)
    pool.emplace_back([&, t] { render_slabs(f, options, nz * t / threads, nz * (t + 1) / threads, out); });
  render_slabs(f, options, 0, nz / threads, out);
  for (auto& th : pool) th.join();
  return out;
}

// ---------------------------------------------------------------------------------------------------------------
// Seeds: "deepest" is the pure-parenchyma voxel farthest from the organ surface, "spread_i" are picked by farthest-point
// sampling among pure voxels at least 40 % of the organ's maximum depth inside.

OrganSeeds pick_seeds(const std::string& organ, const Mask& mask, const std::vector<std::uint8_t>& purity,
                      std::uint8_t pure_kind, int spread_count) {
  const Image<float> depth = organ_depth_mm(mask);
  const Grid& g = mask.grid;
  double max_depth = 0;
  for (float d : depth.voxels) max_depth = std::max(max_depth, static_cast<double>(d));
  if (max_depth <= 0) throw InternalError("make_phantom: the " + organ + " mask is empty on this grid");

  std::vector<std::size_t> deep_candidates;
  for (std::size_t v = 0; v < depth.voxels.size(); ++v)
    if (depth.voxels[v] > 0 && purity[v] == pure_kind) deep_candidates.push_back(v);
  if (deep_candidates.empty())  // a grid too coarse for pure voxels: any organ voxel
    for (std::size_t v = 0; v < depth.voxels.size(); ++v)
      if (depth.voxels[v] > 0) deep_candidates.push_back(v);

  auto lps_of = [&](std::size_t v) {
    const std::int64_t nx = g.size[0], ny = g.size[1], s = static_cast<std::int64_t>(v);
    return g.index_to_lps({static_cast<double>(s % nx), static_cast<double>((s / nx) % ny),
                           static_cast<double>(s / (nx * ny))});
  };
  std::size_t deepest = deep_candidates.front();
  for (std::size_t v : deep_candidates)
    if (depth.voxels[v] > depth.voxels[deepest]) deepest = v;

  OrganSeeds seeds;
  seeds.organ = organ;
  seeds.source = "psmesh phantom";
  seeds.points.push_back({"deepest", lps_of(deepest)});

  std::vector<std::size_t> spread;
  for (std::size_t v : deep_candidates)
    if (depth.voxels[v] >= 0.4 * max_depth) spread.push_back(v);
  std::vector<Vec3> where(spread.size());
  std::vector<double> nearest2(spread.size());
  for (std::size_t c = 0; c < spread.size(); ++c) {
    where[c] = lps_of(spread[c]);
    const Vec3 d = where[c] - seeds.points.front().lps_mm;
    nearest2[c] = dot(d, d);
  }
  for (int s = 1; s <= spread_count && !spread.empty(); ++s) {
    const std::size_t best =
        static_cast<std::size_t>(std::max_element(nearest2.begin(), nearest2.end()) - nearest2.begin());
    const Vec3 chosen = where[best];
    seeds.points.push_back({"spread_" + std::to_string(s), chosen});
    for (std::size_t c = 0; c < spread.size(); ++c) {
      const Vec3 d = where[c] - chosen;
      nearest2[c] = std::min(nearest2[c], dot(d, d));
    }
  }
  return seeds;
}

//! Squared-distance transform along one line (Felzenszwalb & Huttenlocher), with background sites just beyond both
//! ends. f: input squared distances (infinity = no site), w2: squared spacing. Result written back into f.
void distance_line(double* f, std::int64_t n, std::int64_t stride, double w2, std::vector<double>& site_f,
                   std::vector<double>& site_q, std::vector<double>& env_q, std::vector<double>& env_f,
                   std::vector<double>& bound) {
  site_f.clear();
  site_q.clear();
  site_q.push_back(-1.0);
  site_f.push_back(0.0);
  for (std::int64_t q = 0; q < n; ++q) {
    const double v = f[q * stride];
    if (std::isfinite(v)) {
      site_q.push_back(static_cast<double>(q));
      site_f.push_back(v);
    }
  }
  site_q.push_back(static_cast<double>(n));
  site_f.push_back(0.0);

  env_q.assign(site_q.size(), 0.0);
  env_f.assign(site_q.size(), 0.0);
  bound.assign(site_q.size() + 1, 0.0);
  std::size_t k = 0;
  env_q[0] = site_q[0];
  env_f[0] = site_f[0];
  bound[0] = -std::numeric_limits<double>::infinity();
  bound[1] = std::numeric_limits<double>::infinity();
  for (std::size_t s = 1; s < site_q.size(); ++s) {
    const double q = site_q[s], fq = site_f[s];
    double cut;
    for (;;) {  // bound[0] is -infinity, so this stops at k == 0 at the latest
      cut = ((fq + w2 * q * q) - (env_f[k] + w2 * env_q[k] * env_q[k])) / (2.0 * w2 * (q - env_q[k]));
      if (cut > bound[k]) break;
      --k;
    }
    ++k;
    env_q[k] = q;
    env_f[k] = fq;
    bound[k] = cut;
    bound[k + 1] = std::numeric_limits<double>::infinity();
  }
  k = 0;
  for (std::int64_t p = 0; p < n; ++p) {
    const double x = static_cast<double>(p);
    while (bound[k + 1] < x) ++k;
    f[p * stride] = w2 * (x - env_q[k]) * (x - env_q[k]) + env_f[k];
  }
}

void check_options(const PhantomOptions& o) {
  std::ostringstream s;
  for (int a = 0; a < 3; ++a) {
    if (o.size[a] < 16) s << "size along axis " << a << " is " << o.size[a] << " (must be >= 16); ";
    if (!std::isfinite(o.spacing_mm[a]) || !(o.spacing_mm[a] > 0))
      s << "spacing along axis " << a << " is " << o.spacing_mm[a] << " mm (must be finite and > 0); ";
  }
  if (!std::isfinite(o.noise_sigma_hu) || o.noise_sigma_hu < 0)
    s << "noise_sigma_hu is " << o.noise_sigma_hu << " (must be >= 0); ";
  if (o.supersampling < 1 || o.supersampling > 8) s << "supersampling is " << o.supersampling << " (must be 1..8); ";
  if (!s.str().empty()) throw InvalidInput("make_phantom: " + s.str().substr(0, s.str().size() - 2));
}

// noinline: GCC 12.2 at -O2 (SLP vectoriser) drops this double -> float -> double round trip when it is inlined into
// the grid set-up below (reproduced in isolation); the phantom test checks the result.
[[gnu::noinline]] double to_float_precision(double v) { return static_cast<double>(static_cast<float>(v)); }

}  // namespace

Image<float> organ_depth_mm(const Mask& mask) {
  const Grid& g = mask.grid;
  Image<float> depth(g, 0.0f);
  // Work on the mask's bounding box: whatever lies beyond it is background, which the virtual end sites stand for.
  Index3 lo{g.size[0], g.size[1], g.size[2]}, hi{-1, -1, -1};
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i)
        if (mask.at(i, j, k)) {
          lo = {std::min(lo[0], i), std::min(lo[1], j), std::min(lo[2], k)};
          hi = {std::max(hi[0], i), std::max(hi[1], j), std::max(hi[2], k)};
        }
  if (hi[0] < 0) return depth;
  const Index3 n{hi[0] - lo[0] + 1, hi[1] - lo[1] + 1, hi[2] - lo[2] + 1};
  std::vector<double> d(static_cast<std::size_t>(n[0] * n[1] * n[2]));
  for (std::int64_t k = 0; k < n[2]; ++k)
    for (std::int64_t j = 0; j < n[1]; ++j)
      for (std::int64_t i = 0; i < n[0]; ++i)
        d[static_cast<std::size_t>(i + n[0] * (j + n[1] * k))] =
            mask.at(lo[0] + i, lo[1] + j, lo[2] + k) ? std::numeric_limits<double>::infinity() : 0.0;
  std::vector<double> a, b, c, e, h;
  const std::int64_t stride[3] = {1, n[0], n[0] * n[1]};
  for (int axis = 0; axis < 3; ++axis) {
    const int u = axis == 0 ? 1 : 0, w = axis == 2 ? 1 : 2;  // the two other axes
    const double w2 = g.spacing_mm[axis] * g.spacing_mm[axis];
    for (std::int64_t y = 0; y < n[w]; ++y)
      for (std::int64_t x = 0; x < n[u]; ++x)
        distance_line(d.data() + x * stride[u] + y * stride[w], n[axis], stride[axis], w2, a, b, c, e, h);
  }
  for (std::int64_t k = 0; k < n[2]; ++k)
    for (std::int64_t j = 0; j < n[1]; ++j)
      for (std::int64_t i = 0; i < n[0]; ++i)
        if (mask.at(lo[0] + i, lo[1] + j, lo[2] + k))
          depth.at(lo[0] + i, lo[1] + j, lo[2] + k) =
              static_cast<float>(std::sqrt(d[static_cast<std::size_t>(i + n[0] * (j + n[1] * k))]));
  return depth;
}

Phantom make_phantom(const PhantomOptions& options) {
  check_options(options);
  Placement f;
  f.grid.size = options.size;
  // Scanner-like placement: isocentre in the middle of the slice (negative x/y origin), table position z = -200 mm.
  for (int a = 0; a < 3; ++a) {
    f.grid.spacing_mm[a] = to_float_precision(options.spacing_mm[a]);
    f.grid.origin_mm[a] =
        a == 2 ? -200.0 : to_float_precision(-0.5 * static_cast<double>(options.size[a] - 1) * f.grid.spacing_mm[a]);
  }
  f.grid.direction = identity3();
  f.centre = f.grid.index_to_lps({0.5 * static_cast<double>(options.size[0] - 1),
                                  0.5 * static_cast<double>(options.size[1] - 1),
                                  0.5 * static_cast<double>(options.size[2] - 1)});
  const Vec3 fov = f.grid.extent_mm();
  f.scale = std::min({1.0, fov[0] / kDesignExtent[0], fov[1] / kDesignExtent[1], fov[2] / kDesignExtent[2]});

  Rendered r = render(f, options);

  Phantom p;
  p.options = options;
  p.anatomy_scale = f.scale;
  p.exam.image.grid = f.grid;
  p.exam.image.voxels = std::move(r.hu);
  p.exam.info.source_path = "psmesh phantom";
  p.exam.info.format = "phantom";
  p.exam.info.modality = Modality::CT;
  p.exam.info.stored_pixel_type = "int16";
  p.exam.info.series_description = "psmesh procedural abdominal phantom";
  p.liver.grid = f.grid;
  p.liver.voxels = std::move(r.liver);
  p.kidney.grid = f.grid;
  p.kidney.voxels = std::move(r.kidney);
  p.seeds.push_back(pick_seeds("liver", p.liver, r.purity, PureLiverParenchyma, 3));
  p.seeds.push_back(pick_seeds("kidney_right", p.kidney, r.purity, PureKidney, 1));
  return p;
}

}  // namespace psm
