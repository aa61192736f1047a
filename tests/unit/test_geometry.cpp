#include <catch2/catch.hpp>

#include <cmath>

#include "pipeline/errors.h"
#include "pipeline/geometry.h"
#include "pipeline/volume.h"

using namespace psm;

namespace {

Mat3 rotation(double ax, double ay, double az) {
  const Mat3 X{{{1, 0, 0}, {0, std::cos(ax), -std::sin(ax)}, {0, std::sin(ax), std::cos(ax)}}};
  const Mat3 Y{{{std::cos(ay), 0, std::sin(ay)}, {0, 1, 0}, {-std::sin(ay), 0, std::cos(ay)}}};
  const Mat3 Z{{{std::cos(az), -std::sin(az), 0}, {std::sin(az), std::cos(az), 0}, {0, 0, 1}}};
  auto mm = [](const Mat3& A, const Mat3& B) {
    Mat3 C{};
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c)
        for (int k = 0; k < 3; ++k) C[r][c] += A[r][k] * B[k][c];
    return C;
  };
  return mm(Z, mm(Y, X));
}

}  // namespace

TEST_CASE("grid maps indices to LPS and back on an oblique anisotropic grid", "[geometry]") {
  Grid g;
  g.size = {20, 30, 12};
  g.spacing_mm = {0.8, 0.9, 2.5};
  g.origin_mm = {-120.5, 33.25, -400.0};
  g.direction = rotation(0.3, -0.2, 0.5);
  REQUIRE_NOTHROW(validate_grid(g, "test"));
  for (const Vec3 ijk : {Vec3{0, 0, 0}, Vec3{19, 29, 11}, Vec3{3.25, 7.5, 1.75}}) {
    const Vec3 p = g.index_to_lps(ijk);
    const Vec3 back = g.lps_to_index(p);
    for (int a = 0; a < 3; ++a) REQUIRE(back[a] == Approx(ijk[a]).margin(1e-9));
  }
  // one step along k moves spacing_k mm along the third direction column
  const Vec3 d = g.index_to_lps({0, 0, 1}) - g.index_to_lps({0, 0, 0});
  REQUIRE(norm(d) == Approx(2.5));
  REQUIRE(d[0] / 2.5 == Approx(g.direction[0][2]));
}

TEST_CASE("validate_grid rejects zero, negative and NaN spacing and non-orthonormal directions", "[geometry]") {
  Grid g;
  g.size = {4, 4, 4};
  for (double bad : {0.0, -1.0, std::nan("")}) {
    g.spacing_mm = {1, bad, 1};
    REQUIRE_THROWS_AS(validate_grid(g, "t"), InvalidExam);
    REQUIRE_THROWS_WITH(validate_grid(g, "t"), Catch::Contains("spacing along axis 1"));
  }
  g.spacing_mm = {1, 1, 1};
  g.direction = {{{1, 0, 0}, {0.5, 1, 0}, {0, 0, 1}}};
  REQUIRE_THROWS_AS(validate_grid(g, "t"), InvalidExam);
}

TEST_CASE("trilinear sampling is exact on linear fields and clamps outside", "[geometry]") {
  Grid g;
  g.size = {5, 6, 7};
  Volume v(g);
  for (int k = 0; k < 7; ++k)
    for (int j = 0; j < 6; ++j)
      for (int i = 0; i < 5; ++i) v.at(i, j, k) = static_cast<float>(2 * i - 3 * j + 0.5 * k + 1);
  REQUIRE(sample_trilinear(v, {1.5, 2.25, 3.75}) == Approx(2 * 1.5 - 3 * 2.25 + 0.5 * 3.75 + 1));
  REQUIRE(sample_trilinear(v, {4.0, 5.0, 6.0}) == Approx(8 - 15 + 3 + 1));
  REQUIRE(sample_trilinear(v, {-3.0, 0.0, 0.0}) == Approx(1.0));  // clamped to i = 0
}
