// Contact fixtures for the assemble tests; see contact_fixtures.h.
#include "support/contact_fixtures.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <random>

#include "pipeline/errors.h"
#include "stages/segment/segment_stage.h"

namespace psm::test {
namespace {

struct Spec {
  Vec3 half_mm;                 //!< half extents of the rounded box's outer surface
  double round_mm;              //!< corner rounding radius
  std::vector<Vec3> seeds_mm;   //!< relative to the box centre
};

Spec spec_of(const std::string& name) {
  if (name == "one") return {{12, 10, 9}, 4, {{0, 0, 0}}};
  if (name == "two") return {{22, 10, 10}, 4, {{-11, 0, 0}, {11, 0, 0}}};
  if (name == "three_row") return {{30, 9, 9}, 4, {{-20, 0, 0}, {0, 0, 0}, {20, 0, 0}}};
  if (name == "three_junction")
    return {{20, 20, 9}, 6, {{0, 11, 0}, {-9.5, -5.5, 0}, {9.5, -5.5, 0}}};
  if (name == "four") return {{20, 20, 9}, 4, {{-10, -10, 0}, {10, -10, 0}, {-10, 10, 0}, {10, 10, 0}}};
  if (name == "eight") {
    Spec s{{18, 18, 18}, 4, {}};
    for (int k = 0; k < 8; ++k) s.seeds_mm.push_back({k & 1 ? 9.0 : -9.0, k & 2 ? 9.0 : -9.0, k & 4 ? 9.0 : -9.0});
    return s;
  }
  throw InvalidInput("contact_fixture: unknown fixture '" + name + "'");
}

double rounded_box_sdf(const Vec3& p, const Vec3& half, double r) {
  Vec3 q{};
  for (int a = 0; a < 3; ++a) q[a] = std::abs(p[a]) - (half[a] - r);
  Vec3 qp{std::max(q[0], 0.0), std::max(q[1], 0.0), std::max(q[2], 0.0)};
  return norm(qp) + std::min(std::max({q[0], q[1], q[2]}), 0.0) - r;
}

ContactFixture build(const std::string& name) {
  const Spec s = spec_of(name);
  ContactFixture f;
  f.name = name;
  const double h = f.voxel_mm;
  const Vec3 centre{12.3, -7.1, 40.6};
  Grid g;
  for (int a = 0; a < 3; ++a) g.size[a] = static_cast<std::int64_t>(std::ceil((2 * s.half_mm[a] + 12) / h));
  g.spacing_mm = {h, h, h};
  for (int a = 0; a < 3; ++a) g.origin_mm[a] = centre[a] - 0.5 * h * static_cast<double>(g.size[a] - 1);
  Volume v(g, 0.0f);
  std::mt19937 rng(77);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const int ss = 3;
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3 p = g.index_to_lps({double(i), double(j), double(k)}) - centre;
        double cover = 0;
        const double d = rounded_box_sdf(p, s.half_mm, s.round_mm);
        if (d < -h) cover = 1;
        else if (d <= h) {
          for (int a = 0; a < ss; ++a)
            for (int b = 0; b < ss; ++b)
              for (int c = 0; c < ss; ++c) {
                const Vec3 q = p + Vec3{h * ((a + 0.5) / ss - 0.5), h * ((b + 0.5) / ss - 0.5), h * ((c + 0.5) / ss - 0.5)};
                cover += rounded_box_sdf(q, s.half_mm, s.round_mm) <= 0 ? 1.0 / (ss * ss * ss) : 0.0;
              }
        }
        // Box-Muller normal, sigma 2.
        const double u1 = std::max(u(rng), 1e-12), u2 = u(rng);
        const double noise = 2.0 * std::sqrt(-2 * std::log(u1)) * std::cos(2 * M_PI * u2);
        v.at(i, j, k) = static_cast<float>(100.0 * cover + noise);
      }
  std::vector<SphereSeed> seeds;
  for (const Vec3& p : s.seeds_mm) seeds.push_back({0, centre + p});
  DeformOptions o;
  o.features = feature_options_for(FeatureProfile::Auto, Modality::Unknown, o.features);
  o.sphere.side = 16;
  f.deformed = deform(v, seeds, 1, o);
  return f;
}

}  // namespace

std::vector<std::string> contact_fixture_names() {
  return {"one", "two", "three_junction", "three_row", "four", "eight"};
}

const ContactFixture& contact_fixture(const std::string& name) {
  static std::map<std::string, std::unique_ptr<ContactFixture>> cache;
  auto& slot = cache[name];
  if (!slot) slot = std::make_unique<ContactFixture>(build(name));
  return *slot;
}

}  // namespace psm::test
