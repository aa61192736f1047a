// Thinning a closed union mask back to what its topology needs (stages/assemble/voxel_topology.h thin_closing_fill):
// a ring whose hole and an outer groove a closing filled, and random closed masks, checked by their voxel genus,
// their cavities and the voxels the closing added.
#include <array>
#include <catch2/catch.hpp>
#include <cstdint>
#include <random>
#include <vector>

#include "pipeline/errors.h"
#include "stages/assemble/voxel_topology.h"

namespace psm::thinning_tests {

using Box = std::array<int, 6>;  // i0, i1, j0, j1, k0, k1 (half-open)

Mask boxes(const Grid& g, const std::vector<Box>& solid, const std::vector<Box>& holes) {
  Mask m(g, 0);
  auto in = [](const Box& b, std::int64_t i, std::int64_t j, std::int64_t k) {
    return i >= b[0] && i < b[1] && j >= b[2] && j < b[3] && k >= b[4] && k < b[5];
  };
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        bool v = false;
        for (const Box& b : solid) v = v || in(b, i, j, k);
        for (const Box& b : holes) v = v && !in(b, i, j, k);
        m.at(i, j, k) = v ? 1 : 0;
      }
  return m;
}

std::int64_t count(const Mask& m) {
  std::int64_t n = 0;
  for (auto v : m.voxels) n += v != 0;
  return n;
}

bool contains(const Mask& outer, const Mask& inner) {
  for (std::size_t l = 0; l < inner.voxels.size(); ++l)
    if (inner.voxels[l] && !outer.voxels[l]) return false;
  return true;
}

Grid grid(std::int64_t nx, std::int64_t ny, std::int64_t nz) {
  Grid g;
  g.size = {nx, ny, nz};
  g.spacing_mm = {1.0, 1.0, 1.0};
  return g;
}

}  // namespace psm::thinning_tests

namespace psm {

TEST_CASE("thinning: a closed ring keeps one sheet across its hole and gives back its groove", "[assemble]") {
  using namespace thinning_tests;
  const Grid g = grid(40, 40, 24);
  const Box block{6, 34, 6, 34, 6, 18}, hole{16, 24, 16, 24, 0, 24}, groove{6, 11, 18, 22, 6, 18};
  const Mask ring = boxes(g, {block}, {hole, groove});  // genus 1, a dead-end groove in its outer wall
  REQUIRE(voxel_genus(ring) == 1);
  const Mask closed = boxes(g, {block}, {});  // what a wide closing gives: hole and groove filled
  REQUIRE(voxel_genus(closed) == 0);
  VoxelScratch scratch;
  for (const int grow : {0, 1, 2}) {
    INFO("grown by " << grow);
    Mask m = closed;
    const std::int64_t left = thin_closing_fill(m, ring, grow, scratch);
    CHECK(left == count(m) - count(ring));
    CHECK(contains(m, ring));
    CHECK(voxel_genus(m) == 0);  // the hole stays closed
    // Every column along k through the hole meets the sheet: no background path goes through.
    bool blocked = true;
    std::int64_t in_hole = 0;
    for (std::int64_t j = hole[2]; j < hole[3]; ++j)
      for (std::int64_t i = hole[0]; i < hole[1]; ++i) {
        std::int64_t column = 0;
        for (std::int64_t k = block[4]; k < block[5]; ++k) column += m.at(i, j, k) != 0;
        blocked = blocked && column > 0;
        in_hole += column;
      }
    CHECK(blocked);
    // A sheet 1 + 2 grow voxels thick, not the 12-voxel plug the closing put there.
    CHECK(in_hole <= 8 * 8 * (1 + 2 * grow) + 8 * 4 * 2);
    CHECK(in_hole >= 8 * 8);
    // The groove has no role in the topology: all of it is given back.
    std::int64_t in_groove = 0;
    for (std::int64_t k = groove[4]; k < groove[5]; ++k)
      for (std::int64_t j = groove[2]; j < groove[3]; ++j)
        for (std::int64_t i = groove[0]; i < groove[1]; ++i) in_groove += m.at(i, j, k) != 0;
    CHECK(in_groove == 0);
    // No cavity was made: filling cavities changes nothing.
    Mask filled = m;
    close_and_fill(filled, 0.0, nullptr, scratch);
    CHECK(filled.voxels == m.voxels);
  }
  // Nothing to thin back to a genus-0 mask: the closing's fill all goes.
  Mask pit = boxes(g, {block}, {groove});
  Mask m = closed;
  CHECK(thin_closing_fill(m, pit, 1, scratch) == 0);
  CHECK(m.voxels == pit.voxels);
}

TEST_CASE("thinning: random closed masks keep their genus and cavities, grown or not, and the unclosed mask",
          "[assemble]") {
  using namespace thinning_tests;
  const Grid g = grid(28, 24, 20);
  std::mt19937 rng(20261225);
  std::uniform_int_distribution<int> pick(0, 99);
  for (int trial = 0; trial < 12; ++trial) {
    INFO("trial " << trial);
    // Random voxels with a 2-voxel empty border, denser in some trials (more handles).
    const int density = 30 + 3 * trial;
    Mask raw(g, 0);
    for (std::int64_t k = 2; k < g.size[2] - 2; ++k)
      for (std::int64_t j = 2; j < g.size[1] - 2; ++j)
        for (std::int64_t i = 2; i < g.size[0] - 2; ++i) raw.at(i, j, k) = pick(rng) < density ? 1 : 0;
    VoxelScratch scratch;
    Mask keep = raw;
    close_and_fill(keep, 0.0, nullptr, scratch);
    Mask closed = raw;
    close_and_fill(closed, 1.5, nullptr, scratch);
    const std::int64_t genus = voxel_genus(closed);
    // Thinned, then thinned and grown by a layer of simple voxels: the topology is kept either way, and the growth
    // adds only voxels beside the sheets.
    Mask thinned;
    for (const int grow : {0, 1}) {
      INFO("grown by " << grow);
      Mask m = closed;
      const std::int64_t left = thin_closing_fill(m, keep, grow, scratch);
      CHECK(contains(m, keep));
      CHECK(contains(closed, m));
      CHECK(left == count(m) - count(keep));
      CHECK(voxel_genus(m) == genus);
      Mask filled = m;
      close_and_fill(filled, 0.0, nullptr, scratch);
      CHECK(filled.voxels == m.voxels);
      if (grow == 0) {
        if (trial % 3 == 0) CHECK(left < count(closed) - count(keep));  // some of the closing always goes back
        thinned = std::move(m);
        continue;
      }
      CHECK(contains(m, thinned));
      bool beside_sheet = true;
      for (std::int64_t k = 1; k + 1 < g.size[2]; ++k)
        for (std::int64_t j = 1; j + 1 < g.size[1]; ++j)
          for (std::int64_t i = 1; i + 1 < g.size[0]; ++i) {
            if (!m.at(i, j, k) || thinned.at(i, j, k)) continue;
            bool near = false;
            for (int dk = -1; dk <= 1; ++dk)
              for (int dj = -1; dj <= 1; ++dj)
                for (int di = -1; di <= 1; ++di)
                  near = near || (thinned.at(i + di, j + dj, k + dk) && !keep.at(i + di, j + dj, k + dk));
            beside_sheet = beside_sheet && near;
          }
      CHECK(beside_sheet);
    }
  }
}

TEST_CASE("thinning: a kept mask outside the closed one, another grid or a negative growth is refused", "[assemble]") {
  using namespace thinning_tests;
  const Grid g = grid(12, 12, 12);
  const Mask small = boxes(g, {{3, 6, 3, 6, 3, 6}}, {});
  const Mask big = boxes(g, {{2, 9, 2, 9, 2, 9}}, {});
  VoxelScratch scratch;
  Mask m = small;
  CHECK_THROWS_WITH(thin_closing_fill(m, big, 0, scratch), Catch::Contains("not inside the closed mask"));
  m = big;
  CHECK_THROWS_WITH(thin_closing_fill(m, small, -1, scratch), Catch::Contains("thicken -1"));
  const Mask other(grid(12, 12, 13), 0);
  CHECK_THROWS_AS(thin_closing_fill(m, other, 0, scratch), InvalidInput);
}

}  // namespace psm
