// The procedural phantom: geometry, anatomy (volumes, contacts, inhomogeneities, concavity), seeds, determinism and
// the case folder it writes.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>

#include <nlohmann/json.hpp>

#include "pipeline/errors.h"
#include "samples/phantom.h"
#include "stages/ingest/read_exam.h"
#include "stages/ingest/read_seeds.h"
#include "support/test_support.h"

namespace {

using namespace psm;

//! The default phantom without noise (masks and seeds do not depend on the noise), built once.
const Phantom& clean_phantom() {
  static const Phantom p = make_phantom({.noise_sigma_hu = 0});
  return p;
}

//! A coarse grid: fast, same anatomy.
PhantomOptions small_options() { return {.size = {64, 56, 24}, .spacing_mm = {2.7, 2.6, 7.0}}; }

double voxel_ml(const Grid& g) { return g.spacing_mm[0] * g.spacing_mm[1] * g.spacing_mm[2] / 1000.0; }

double mean_in(const Volume& v, const Mask& m) {
  double sum = 0;
  std::int64_t n = 0;
  for (std::size_t i = 0; i < m.voxels.size(); ++i)
    if (m.voxels[i]) sum += v.voxels[i], ++n;
  return n ? sum / static_cast<double>(n) : NAN;
}

//! Calls f(neighbour linear index) for the 26-neighbours of (i, j, k) inside the grid.
template <class F>
void for_neighbours(const Grid& g, std::int64_t i, std::int64_t j, std::int64_t k, F&& f) {
  for (std::int64_t dk = -1; dk <= 1; ++dk)
    for (std::int64_t dj = -1; dj <= 1; ++dj)
      for (std::int64_t di = -1; di <= 1; ++di) {
        if (!di && !dj && !dk) continue;
        const std::int64_t a = i + di, b = j + dj, c = k + dk;
        if (a < 0 || b < 0 || c < 0 || a >= g.size[0] || b >= g.size[1] || c >= g.size[2]) continue;
        f(static_cast<std::size_t>(a + g.size[0] * (b + g.size[1] * c)));
      }
}

Index3 seed_voxel(const Grid& g, const Seed& s) {
  const Vec3 c = g.lps_to_index(s.lps_mm);
  for (int a = 0; a < 3; ++a) REQUIRE(std::abs(c[a] - std::round(c[a])) < 1e-6);  // at a voxel centre
  return {std::llround(c[0]), std::llround(c[1]), std::llround(c[2])};
}

}  // namespace

TEST_CASE("phantom grid: anisotropic, axial, float-exact, body inside the field of view", "[phantom]") {
  const Phantom& p = clean_phantom();
  const Grid& g = p.exam.image.grid;
  CHECK(g.size == Index3{192, 160, 64});
  CHECK(g.spacing_mm[0] == Approx(0.9));
  CHECK(g.spacing_mm[1] == Approx(0.9));
  CHECK(g.spacing_mm[2] == Approx(2.5));
  CHECK(g.spacing_mm[2] > 2 * g.spacing_mm[0]);
  CHECK(g.direction == identity3());
  for (int a = 0; a < 3; ++a) {  // what a NIfTI header (float32) can carry exactly
    CHECK(static_cast<double>(static_cast<float>(g.spacing_mm[a])) == g.spacing_mm[a]);
    CHECK(static_cast<double>(static_cast<float>(g.origin_mm[a])) == g.origin_mm[a]);
  }
  CHECK(g.origin_mm[0] < 0);
  CHECK(g.origin_mm[1] < 0);
  CHECK(g.origin_mm[2] == -200.0);
  CHECK(p.liver.grid.size == g.size);
  CHECK(p.kidney.grid.origin_mm == g.origin_mm);
  CHECK(p.exam.info.format == "phantom");
  CHECK(p.exam.info.modality == Modality::CT);
  CHECK(p.exam.info.stored_pixel_type == "int16");
  CHECK(p.exam.info.source_path == "psmesh phantom");
  CHECK(p.anatomy_scale == Approx(0.554).margin(0.001));

  std::int64_t non_air_border = 0, non_integer = 0;
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const float v = p.exam.image.at(i, j, k);
        non_integer += v != std::round(v);
        if (i == 0 || j == 0 || i == g.size[0] - 1 || j == g.size[1] - 1) non_air_border += v != phantom_hu::air;
      }
  CHECK(non_air_border == 0);
  CHECK(non_integer == 0);
}

TEST_CASE("phantom anatomy: organ volumes", "[phantom]") {
  const Phantom& p = clean_phantom();
  const double liver_ml = static_cast<double>(test::count_set(p.liver)) * voxel_ml(p.liver.grid);
  const double kidney_ml = static_cast<double>(test::count_set(p.kidney)) * voxel_ml(p.kidney.grid);
  INFO("liver " << liver_ml << " mL, kidney " << kidney_ml << " mL");
  // Adult design (about 1.45 L) at scale 0.554 on the default field of view.
  CHECK(liver_ml == Approx(245).epsilon(0.10));
  CHECK(kidney_ml == Approx(17.6).epsilon(0.15));

  // A field of view that holds the adult: full-size anatomy.
  const Phantom big = make_phantom({.size = {128, 128, 50}, .spacing_mm = {2.8, 2.8, 6.0}, .noise_sigma_hu = 0});
  CHECK(big.anatomy_scale == 1.0);
  const double big_ml = static_cast<double>(test::count_set(big.liver)) * voxel_ml(big.liver.grid);
  INFO("adult liver " << big_ml << " mL");
  CHECK(big_ml == Approx(1445).epsilon(0.10));
}

TEST_CASE("phantom anatomy: the liver touches kidney and muscle with little contrast, fat elsewhere", "[phantom]") {
  const Phantom& p = clean_phantom();
  const Grid& g = p.liver.grid;
  const auto& hu = p.exam.image.voxels;
  std::int64_t touching_kidney = 0, touching_muscle = 0, shell = 0, shell_fat = 0, shell_similar = 0;
  std::vector<std::uint8_t> in_shell(hu.size(), 0);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        if (!p.liver.at(i, j, k)) continue;
        bool kidney = false, muscle = false;
        for_neighbours(g, i, j, k, [&](std::size_t n) {
          if (p.liver.voxels[n]) return;
          in_shell[n] = 1;
          kidney = kidney || p.kidney.voxels[n];
          muscle = muscle || (!p.kidney.voxels[n] && hu[n] == phantom_hu::muscle);
        });
        touching_kidney += kidney;
        touching_muscle += muscle;
      }
  for (std::size_t n = 0; n < hu.size(); ++n) {
    if (!in_shell[n]) continue;
    ++shell;
    shell_fat += hu[n] <= -50;
    shell_similar += std::abs(hu[n] - phantom_hu::liver) <= 15;
  }
  const double liver_mean = mean_in(p.exam.image, p.liver), kidney_mean = mean_in(p.exam.image, p.kidney);
  INFO("liver voxels touching kidney " << touching_kidney << ", muscle " << touching_muscle << "; shell " << shell
                                       << " (fat " << shell_fat << ", similar " << shell_similar << "); mean HU liver "
                                       << liver_mean << ", kidney " << kidney_mean);
  CHECK(touching_kidney >= 100);
  CHECK(touching_muscle >= 300);
  CHECK(std::abs(liver_mean - kidney_mean) < 20);
  CHECK(liver_mean - phantom_hu::fat > 120);
  CHECK(shell_fat > shell / 4);        // mostly fat around it ...
  CHECK(shell_similar > shell / 10);   // ... but a good part of the boundary has nearly the liver's intensity
}

TEST_CASE("phantom anatomy: vessels and cyst are inside the liver mask with their own intensity", "[phantom]") {
  const Phantom& p = clean_phantom();
  const Grid& g = p.exam.image.grid;
  // A voxel is "pure" tissue when it and its 4 in-plane neighbours hold that tissue's exact noise-free value (a single
  // partial-volume voxel can average to any value).
  auto pure = [&](std::int64_t i, std::int64_t j, std::int64_t k, float value) {
    if (p.exam.image.at(i, j, k) != value) return false;
    for (int a = 0; a < 2; ++a)  // vessels are only a few voxels wide, and 2.5 mm slices are thick
      for (int s = -1; s <= 1; s += 2) {
        Index3 n{i, j, k};
        n[a] += s;
        if (n[a] < 0 || n[a] >= g.size[a] || p.exam.image.at(n[0], n[1], n[2]) != value) return false;
      }
    return true;
  };
  std::int64_t vessel = 0, vessel_out = 0, cyst = 0, cyst_out = 0, parenchyma = 0;
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const bool in = p.liver.at(i, j, k);
        if (pure(i, j, k, phantom_hu::liver_vessel)) ++vessel, vessel_out += !in;
        if (pure(i, j, k, phantom_hu::liver_cyst)) ++cyst, cyst_out += !in;
        if (pure(i, j, k, phantom_hu::liver)) parenchyma += in;
      }
  INFO("pure voxels: vessel " << vessel << ", cyst " << cyst << ", parenchyma " << parenchyma);
  CHECK(vessel >= 100);
  CHECK(vessel_out == 0);
  CHECK(cyst >= 100);
  CHECK(cyst_out == 0);
  CHECK(parenchyma > 10 * (vessel + cyst));
  CHECK(phantom_hu::liver_vessel - phantom_hu::liver > 50);
  CHECK(phantom_hu::liver - phantom_hu::liver_cyst > 40);
}

TEST_CASE("phantom anatomy: the liver is not convex", "[phantom]") {
  const Phantom& p = clean_phantom();
  const Grid& g = p.liver.grid;
  std::vector<Vec3> inside;
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i)
        if (p.liver.at(i, j, k)) inside.push_back({double(i), double(j), double(k)});
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<std::size_t> pick(0, inside.size() - 1);
  int outside_points = 0;
  for (int pair = 0; pair < 2000; ++pair) {
    const Vec3 a = inside[pick(rng)], b = inside[pick(rng)];
    for (int s = 1; s < 16; ++s) {
      const Vec3 c = a + (s / 16.0) * (b - a);
      outside_points += !p.liver.at(std::llround(c[0]), std::llround(c[1]), std::llround(c[2]));
    }
  }
  INFO(outside_points << " of 30000 segment points between liver voxels are outside");
  CHECK(outside_points > 300);
}

TEST_CASE("phantom seeds: deepest and spread, inside their organ, in parenchyma", "[phantom]") {
  const Phantom& p = clean_phantom();
  REQUIRE(p.seeds.size() == 2);
  CHECK(total_seed_count(p.seeds) == 6);
  for (const OrganSeeds& o : p.seeds) {
    const bool liver = o.organ == "liver";
    REQUIRE((liver || o.organ == "kidney_right"));
    const Mask& mask = liver ? p.liver : p.kidney;
    const Image<float> depth = organ_depth_mm(mask);
    const double max_depth = *std::max_element(depth.voxels.begin(), depth.voxels.end());
    REQUIRE(o.points.size() == (liver ? 4u : 2u));
    CHECK(o.points[0].label == "deepest");
    for (std::size_t s = 0; s < o.points.size(); ++s) {
      INFO(o.organ << " seed " << o.points[s].label);
      if (s > 0) CHECK(o.points[s].label == "spread_" + std::to_string(s));
      const Index3 v = seed_voxel(mask.grid, o.points[s]);
      CHECK(mask.at(v[0], v[1], v[2]));
      CHECK(p.exam.image.at(v[0], v[1], v[2]) == (liver ? phantom_hu::liver : phantom_hu::kidney));
      const double d = depth.at(v[0], v[1], v[2]);
      CHECK(d >= (s == 0 ? 0.95 : 0.4) * max_depth);
      for (std::size_t t = 0; t < s; ++t) CHECK(norm(o.points[s].lps_mm - o.points[t].lps_mm) >= (liver ? 30 : 15));
    }
    if (liver) CHECK(max_depth == Approx(29).margin(3));
  }
}

TEST_CASE("organ_depth_mm matches brute force on an anisotropic grid", "[phantom]") {
  Grid g;
  g.size = {13, 11, 7};
  g.spacing_mm = {0.8, 1.1, 2.5};
  Mask m(g, 0);
  for (std::int64_t k = 0; k < 7; ++k)
    for (std::int64_t j = 0; j < 11; ++j)
      for (std::int64_t i = 0; i < 13; ++i)
        m.at(i, j, k) = (std::pow((i - 6) * 0.8, 2) + std::pow((j - 5) * 1.1, 2) + std::pow((k - 3) * 2.5, 2) < 40) ||
                        (i >= 10 && k <= 1);  // a ball and a block touching the grid's edge
  const Image<float> d = organ_depth_mm(m);
  for (std::int64_t k = 0; k < 7; ++k)
    for (std::int64_t j = 0; j < 11; ++j)
      for (std::int64_t i = 0; i < 13; ++i) {
        if (!m.at(i, j, k)) {
          CHECK(d.at(i, j, k) == 0.0f);
          continue;
        }
        const std::int64_t idx[3] = {i, j, k};
        double best = 1e300;
        for (int a = 0; a < 3; ++a)  // beyond the grid counts as outside
          best = std::min({best, (idx[a] + 1) * g.spacing_mm[a], (g.size[a] - idx[a]) * g.spacing_mm[a]});
        for (std::int64_t c = 0; c < 7; ++c)
          for (std::int64_t b = 0; b < 11; ++b)
            for (std::int64_t a = 0; a < 13; ++a)
              if (!m.at(a, b, c))
                best = std::min(best, std::sqrt(std::pow((a - i) * 0.8, 2) + std::pow((b - j) * 1.1, 2) +
                                                std::pow((c - k) * 2.5, 2)));
        CHECK(d.at(i, j, k) == Approx(best).epsilon(1e-6));
      }
}

TEST_CASE("phantom determinism: same options same phantom, another seed other noise", "[phantom]") {
  const Phantom a = make_phantom(small_options());
  const Phantom b = make_phantom(small_options());
  PhantomOptions other = small_options();
  other.seed += 1;
  const Phantom c = make_phantom(other);
  CHECK(a.exam.image.voxels == b.exam.image.voxels);
  CHECK(a.liver.voxels == b.liver.voxels);
  CHECK(a.kidney.voxels == b.kidney.voxels);
  CHECK(a.exam.image.voxels != c.exam.image.voxels);
  CHECK(a.liver.voxels == c.liver.voxels);
  REQUIRE(a.seeds.size() == c.seeds.size());
  for (std::size_t o = 0; o < a.seeds.size(); ++o)
    for (std::size_t s = 0; s < a.seeds[o].points.size(); ++s)
      CHECK(a.seeds[o].points[s].lps_mm == c.seeds[o].points[s].lps_mm);

  // The noise has the requested spread: pure-liver voxels of the default phantom.
  const Phantom noisy = make_phantom();
  const Phantom& clean = clean_phantom();
  double sum = 0, sum2 = 0;
  std::int64_t n = 0;
  for (std::size_t v = 0; v < clean.exam.image.voxels.size(); ++v)
    if (clean.exam.image.voxels[v] == phantom_hu::liver) {
      const double e = noisy.exam.image.voxels[v] - phantom_hu::liver;
      sum += e, sum2 += e * e, ++n;
    }
  const double mean = sum / static_cast<double>(n), sigma = std::sqrt(sum2 / static_cast<double>(n) - mean * mean);
  CHECK(std::abs(mean) < 0.5);
  CHECK(sigma == Approx(12.0).epsilon(0.03));
}

TEST_CASE("phantom options are validated", "[phantom]") {
  CHECK_THROWS_AS(make_phantom({.size = {8, 64, 64}}), InvalidInput);
  CHECK_THROWS_AS(make_phantom({.spacing_mm = {0.9, 0.0, 2.5}}), InvalidInput);
  CHECK_THROWS_AS(make_phantom({.noise_sigma_hu = -1}), InvalidInput);
  CHECK_THROWS_AS(make_phantom({.supersampling = 0}), InvalidInput);
}

TEST_CASE("write_phantom writes a case folder that reads back exactly", "[phantom]") {
  const Phantom p = make_phantom(small_options());
  const auto dir = psm::test::fresh_dir("phantom_case") / "case";  // write_phantom creates it
  write_phantom(p, dir);
  for (const char* f : {"phantom.nii.gz", "liver.nii.gz", "kidney_right.nii.gz", "liver_seeds.mrk.json",
                        "kidney_right_seeds.mrk.json", "case.json"})
    CHECK(std::filesystem::exists(dir / f));

  const Exam exam = read_exam(dir / "phantom.nii.gz", IngestOptions{});
  const Grid& g = p.exam.image.grid;
  CHECK(exam.image.grid.size == g.size);
  CHECK(exam.image.grid.spacing_mm == g.spacing_mm);
  CHECK(exam.image.grid.origin_mm == g.origin_mm);
  CHECK(exam.image.grid.direction == g.direction);
  CHECK(exam.image.voxels == p.exam.image.voxels);
  CHECK(exam.info.modality == Modality::CT);
  const Mask liver = read_mask(dir / "liver.nii.gz"), kidney = read_mask(dir / "kidney_right.nii.gz");
  CHECK(liver.grid.origin_mm == g.origin_mm);
  CHECK(liver.voxels == p.liver.voxels);
  CHECK(kidney.voxels == p.kidney.voxels);

  const SeedSet seeds = read_markups_json(dir / "liver_seeds.mrk.json");
  REQUIRE(seeds.size() == 1);
  CHECK(seeds[0].organ == "liver");
  REQUIRE(seeds[0].points.size() == 4);
  for (std::size_t s = 0; s < 4; ++s) {
    CHECK(seeds[0].points[s].label == p.seeds[0].points[s].label);
    CHECK(norm(seeds[0].points[s].lps_mm - p.seeds[0].points[s].lps_mm) < 1e-9);
  }

  std::ifstream in(dir / "case.json");
  const nlohmann::json c = nlohmann::json::parse(in);
  CHECK(c.at("axcodes") == "LPS");
  CHECK(c.at("source") == "psmesh procedural phantom");
  CHECK(c.at("shape") == nlohmann::json({g.size[0], g.size[1], g.size[2]}));
  const auto& liver_entry = c.at("organs").at("liver");
  CHECK(liver_entry.at("mask") == "liver.nii.gz");
  CHECK(liver_entry.at("seeds") == "liver_seeds.mrk.json");
  CHECK(liver_entry.at("volume_ml").get<double>() ==
        Approx(static_cast<double>(test::count_set(p.liver)) * voxel_ml(g)).margin(0.1));
  CHECK(liver_entry.at("seed_points").size() == 4);
  const auto& first = liver_entry.at("seed_points").at(0);
  CHECK(first.at("label") == "deepest");
  CHECK(first.at("depth_mm").get<double>() == Approx(liver_entry.at("max_depth_mm").get<double>()).margin(2.0));
  const Vec3 ijk{first.at("ijk")[0].get<double>(), first.at("ijk")[1].get<double>(), first.at("ijk")[2].get<double>()};
  CHECK(norm(g.index_to_lps(ijk) - p.seeds[0].points[0].lps_mm) < 1e-9);
  CHECK(c.at("organs").at("kidney_right").at("seed_points").size() == 2);

  CHECK_THROWS_AS(write_phantom(p, dir / "case.json" / "sub"), OutputError);
}
