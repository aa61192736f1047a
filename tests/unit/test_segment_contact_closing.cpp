// Contact closing (stages/segment/contact_closing.h): the closest point on a triangle by hand, the nearest point of
// the other meshes against brute force over all their faces, the proposed moves on two facing spheres, and the effect
// inside the deformation loop on a two-seed fixture (with the CGAL invariants after every iteration).
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>

#include "pipeline/errors.h"
#include "stages/preprocess/preprocess.h"
#include "stages/segment/contact_closing.h"
#include "stages/segment/deform.h"
#include "stages/segment/quad_sphere.h"
#include "stages/segment/segment_stage.h"
#include "support/cgal_oracle.h"
#include "support/synthetic_volumes.h"

using namespace psm;

namespace {

struct Ball {
  std::vector<Vec3> pos;
  std::vector<std::uint8_t> is_static;
};

Ball ball(const QuadSphere& s, const Vec3& centre, double radius) {
  Ball b{place_sphere(s, centre, radius), {}};
  b.is_static.assign(b.pos.size(), 0);
  return b;
}

std::vector<ClosingMesh> views(const QuadSphere& s, const std::vector<Ball>& balls, const std::vector<int>& organs) {
  std::vector<ClosingMesh> v;
  for (std::size_t m = 0; m < balls.size(); ++m)
    v.push_back({organs[m], s.triangles, balls[m].pos, balls[m].is_static});
  return v;
}

//! Distance from p to the nearest face of `pos` (all faces).
double brute_distance(const QuadSphere& s, const std::vector<Vec3>& pos, const Vec3& p) {
  double best = std::numeric_limits<double>::infinity();
  for (const auto& t : s.triangles)
    best = std::min(
        best, norm(closest_point_on_triangle(p, pos[static_cast<std::size_t>(t[0])],
                                             pos[static_cast<std::size_t>(t[1])], pos[static_cast<std::size_t>(t[2])]) -
                   p));
  return best;
}

}  // namespace

TEST_CASE("contact closing: closest point on a triangle in each Voronoi region", "[segment][contact]") {
  const Vec3 a{0, 0, 0}, b{4, 0, 0}, c{0, 4, 0};
  CHECK(closest_point_on_triangle({1, 1, 3}, a, b, c) == Vec3{1, 1, 0});  // face: straight down
  CHECK(closest_point_on_triangle({-2, -1, 5}, a, b, c) == a);            // vertex regions
  CHECK(closest_point_on_triangle({6, -1, 0}, a, b, c) == b);
  CHECK(closest_point_on_triangle({-1, 7, 2}, a, b, c) == c);
  CHECK(closest_point_on_triangle({2, -3, 1}, a, b, c) == Vec3{2, 0, 0});      // edge ab
  CHECK(closest_point_on_triangle({-5, 1.5, 0}, a, b, c) == Vec3{0, 1.5, 0});  // edge ca
  const Vec3 e = closest_point_on_triangle({3, 3, 0}, a, b, c);                // edge bc: (2, 2, 0)
  CHECK(e[0] == Approx(2.0));
  CHECK(e[1] == Approx(2.0));
  CHECK(e[2] == Approx(0.0).margin(1e-12));
}

TEST_CASE("contact closing: nearest point of the other meshes matches brute force", "[segment][contact]") {
  const QuadSphere s = make_quad_sphere(8);
  // Two balls of organ 0, 6 mm apart at the closest; a third ball of organ 1 touching the first.
  std::vector<Ball> balls{ball(s, {0, 0, 0}, 10), ball(s, {26, 0, 0}, 10), ball(s, {0, 0, -21}, 10)};
  const std::vector<int> organs{0, 0, 1};
  const auto nearest = nearest_on_other_meshes(views(s, balls, organs), 9.0, false, 1);
  REQUIRE(nearest.size() == 3);
  int found = 0;
  for (std::size_t i = 0; i < balls[0].pos.size(); ++i) {
    const Vec3& p = balls[0].pos[i];
    const double brute = brute_distance(s, balls[1].pos, p);
    const NearestOnOther& n = nearest[0][i];
    if (brute > 9.0) {
      CHECK(n.mesh == -1);  // out of reach (the third ball is another organ, never an answer)
      continue;
    }
    if (n.mesh < 0) continue;  // within reach of a face but not of a vertex
    ++found;
    CHECK(n.mesh == 1);
    CHECK(n.distance_mm >= brute - 1e-9);
    CHECK(n.distance_mm <= brute + 0.05);
    CHECK(norm(n.point_lps_mm - p) == Approx(n.distance_mm));
    CHECK(brute_distance(s, balls[1].pos, n.point_lps_mm) == Approx(0.0).margin(1e-9));  // on ball 1's surface
  }
  CHECK(found > 10);
  // The third ball is alone in its organ: no answers at all.
  CHECK(std::all_of(nearest[2].begin(), nearest[2].end(), [](const NearestOnOther& n) { return n.mesh == -1; }));
  // Thread count does not change anything.
  const auto threaded = nearest_on_other_meshes(views(s, balls, organs), 9.0, false, 4);
  for (std::size_t m = 0; m < 3; ++m)
    for (std::size_t i = 0; i < nearest[m].size(); ++i) {
      CHECK(threaded[m][i].mesh == nearest[m][i].mesh);
      CHECK(threaded[m][i].point_lps_mm == nearest[m][i].point_lps_mm);
    }
}

TEST_CASE("contact closing: facing static caps close to the gap in steps", "[segment][contact]") {
  const QuadSphere s = make_quad_sphere(8);
  std::vector<Ball> balls{ball(s, {0, 0, 0}, 10), ball(s, {26, 0, 0}, 10)};
  std::int64_t statics = 0;
  for (std::size_t i = 0; i < balls[0].pos.size(); ++i) {
    if (balls[0].pos[i][0] > 9.0) balls[0].is_static[i] = 1, ++statics;
    if (balls[1].pos[i][0] < 17.0) balls[1].is_static[i] = 1, ++statics;
  }
  REQUIRE(statics > 4);
  const ContactClosingOptions o{.gap_mm = 0.5, .max_step_mm = 1.0, .reach_mm = 10.0, .threads = 2};
  double first_gap = 0.0;
  for (int call = 0; call < 12; ++call) {
    const ContactClosingResult r = close_contact_gaps(views(s, balls, {0, 0}), o);
    CHECK(r.static_vertices == statics);
    CHECK(r.out_of_reach == 0);
    if (call == 0) {
      first_gap = r.mean_gap_mm;
      CHECK(r.moved == statics);
    }
    for (std::size_t m = 0; m < 2; ++m) {
      CHECK(std::is_sorted(r.moves[m].begin(), r.moves[m].end(),
                           [](const ClosingMove& a, const ClosingMove& b) { return a.vertex < b.vertex; }));
      for (const ClosingMove& mv : r.moves[m]) {
        const auto v = static_cast<std::size_t>(mv.vertex);
        REQUIRE(balls[m].is_static[v]);
        CHECK(norm(mv.position_lps_mm - balls[m].pos[v]) <= o.max_step_mm + 1e-12);
        balls[m].pos[v] = mv.position_lps_mm;
      }
    }
  }
  CHECK(first_gap > 6.0);
  // Every static vertex now lies within the gap (plus the nearest-vertex approximation) of the other ball, never
  // closer than a third of it.
  for (std::size_t m = 0; m < 2; ++m)
    for (std::size_t i = 0; i < balls[m].pos.size(); ++i)
      if (balls[m].is_static[i]) {
        const double d = brute_distance(s, balls[1 - m].pos, balls[m].pos[i]);
        CHECK(d <= o.gap_mm + 0.1);
        CHECK(d >= o.gap_mm / 3.0);
      }
  // Out of reach: nothing moves.
  std::vector<Ball> apart{ball(s, {0, 0, 0}, 10), ball(s, {40, 0, 0}, 10)};
  apart[0].is_static.assign(apart[0].pos.size(), 1);
  const ContactClosingResult far = close_contact_gaps(views(s, apart, {0, 0}), o);
  CHECK(far.moved == 0);
  CHECK(far.out_of_reach == static_cast<std::int64_t>(apart[0].pos.size()));
}

TEST_CASE("contact closing: bad options and inputs are named", "[segment][contact]") {
  const QuadSphere s = make_quad_sphere(4);
  std::vector<Ball> balls{ball(s, {0, 0, 0}, 10), ball(s, {26, 0, 0}, 10)};
  CHECK_THROWS_WITH(close_contact_gaps(views(s, balls, {0, 0}), {.gap_mm = -1, .max_step_mm = 1, .reach_mm = 1}),
                    Catch::Contains("gap_mm"));
  CHECK_THROWS_WITH(close_contact_gaps(views(s, balls, {0, 0}), {.gap_mm = 0, .max_step_mm = 0, .reach_mm = 1}),
                    Catch::Contains("max_step_mm"));
  CHECK_THROWS_WITH(close_contact_gaps(views(s, balls, {0, 0}), {.gap_mm = 0, .max_step_mm = 1, .reach_mm = 0}),
                    Catch::Contains("reach_mm"));
  CHECK_THROWS_WITH(
      close_contact_gaps(views(s, balls, {0, 0}), {.gap_mm = 0, .max_step_mm = 1, .share = 0.6, .reach_mm = 1}),
      Catch::Contains("share"));
  balls[1].is_static.pop_back();
  CHECK_THROWS_AS(nearest_on_other_meshes(views(s, balls, {0, 0}), 5.0, false), InvalidInput);
  balls[1].is_static.push_back(0);
  balls[1].pos[3][1] = std::nan("");
  CHECK_THROWS_WITH(nearest_on_other_meshes(views(s, balls, {0, 0}), 5.0, false), Catch::Contains("non-finite"));
}

TEST_CASE("contact closing: in the deformation the L-shape's two meshes end touching", "[segment][contact]") {
  test::SyntheticVolume f = test::make_synthetic_volume("l_shape");
  smooth_anisotropic(f.volume, SmoothOptions{});
  std::vector<SphereSeed> seeds;
  for (const Vec3& p : f.seeds_lps_mm) seeds.push_back({0, p});
  REQUIRE(seeds.size() == 2);
  DeformOptions o;
  o.features = feature_options_for(FeatureProfile::Auto, Modality::Unknown, o.features);
  o.sphere.side = 16;
  o.iteration.contact_closing = true;
  const double h = f.volume.grid.min_spacing_mm();
  // Static vertices' distance to the other mesh at the end: {median, 90th percentile}.
  auto gaps = [&](const DeformResult& r) {
    std::vector<ClosingMesh> v;
    std::vector<std::vector<std::uint8_t>> flags(r.meshes.size());
    for (std::size_t m = 0; m < r.meshes.size(); ++m) {
      for (const VertexLabel l : r.meshes[m].labels) flags[m].push_back(l == VertexLabel::Static ? 1 : 0);
      v.push_back({0, r.sphere.triangles, r.meshes[m].positions_lps_mm, flags[m]});
    }
    std::vector<double> d;
    for (const auto& mesh : nearest_on_other_meshes(v, 100.0, true))
      for (const NearestOnOther& n : mesh)
        if (n.mesh >= 0) d.push_back(n.distance_mm);
    REQUIRE(d.size() > 20);
    std::sort(d.begin(), d.end());
    return std::pair{d[d.size() / 2], d[d.size() * 9 / 10]};
  };
  int violations = 0;
  auto check = [&](const IterationRecord&, const std::vector<DeformedMesh>& meshes) {
    static const QuadSphere sphere = make_quad_sphere(16);
    if (test::cgal_self_intersects(meshes[0].positions_lps_mm, sphere.triangles) ||
        test::cgal_self_intersects(meshes[1].positions_lps_mm, sphere.triangles) ||
        test::cgal_meshes_intersect(meshes[0].positions_lps_mm, sphere.triangles, meshes[1].positions_lps_mm,
                                    sphere.triangles))
      ++violations;
  };
  const DeformResult closed = deform(f.volume, seeds, 1, o, {}, check);
  o.iteration.contact_closing = false;
  const DeformResult open = deform(f.volume, seeds, 1, o);
  const auto [closed_median, closed_p90] = gaps(closed);
  const auto [open_median, open_p90] = gaps(open);
  INFO("voxel " << h << " mm; static gaps with closing: median " << closed_median << ", p90 " << closed_p90
                << "; without: median " << open_median << ", p90 " << open_p90);
  CHECK(violations == 0);
  // Most contacts close to the gap left (0.25 voxel); some stay open where the guard keeps setting the moves back.
  CHECK(closed_median <= 0.5 * h);
  CHECK(closed_median <= 0.5 * open_median);
  CHECK(closed_p90 <= open_p90);
  std::int64_t moved = 0;
  for (const IterationRecord& rec : closed.history) moved += rec.contact_moved;
  CHECK(moved > 0);
  for (const IterationRecord& rec : open.history) CHECK(rec.contact_moved == 0);
}
