#include "export/preview.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace psm {
namespace {

struct Box {
  Vec3 lo{std::numeric_limits<double>::max(), std::numeric_limits<double>::max(), std::numeric_limits<double>::max()};
  Vec3 hi{std::numeric_limits<double>::lowest(), std::numeric_limits<double>::lowest(), std::numeric_limits<double>::lowest()};
};

Box world_box(const Grid& g) {
  Box b;
  for (int c = 0; c < 8; ++c) {
    const Vec3 ijk{(c & 1) ? g.size[0] - 1.0 : 0.0, (c & 2) ? g.size[1] - 1.0 : 0.0, (c & 4) ? g.size[2] - 1.0 : 0.0};
    const Vec3 p = g.index_to_lps(ijk);
    for (int a = 0; a < 3; ++a) b.lo[a] = std::min(b.lo[a], p[a]), b.hi[a] = std::max(b.hi[a], p[a]);
  }
  return b;
}

//! One panel: world axis `u` grows to the right (sign su), world axis `v` grows downwards (sign sv), fixed axis w.
struct Panel {
  int u, v, w;
  double su, sv;
};

}  // namespace

RgbImage render_preview(const Volume& volume, const SeedSet& seeds, const Vec3& centre, const PreviewOptions& o,
                        const std::vector<MaskOverlay>& overlays) {
  const Grid& g = volume.grid;
  const double px = o.pixel_mm > 0 ? o.pixel_mm : g.min_spacing_mm();
  const Box box = world_box(g);
  double lo = o.window_center - o.window_width / 2, hi = o.window_center + o.window_width / 2;
  if (o.auto_window && !volume.voxels.empty()) {
    std::vector<float> sample;
    for (std::size_t i = 0; i < volume.voxels.size(); i += std::max<std::size_t>(1, volume.voxels.size() / 200000))
      sample.push_back(volume.voxels[i]);
    std::sort(sample.begin(), sample.end());
    lo = sample[sample.size() / 100], hi = sample[sample.size() * 99 / 100];
    if (!(hi > lo)) hi = lo + 1;
  }
  // LPS: x = L, y = P, z = S. Axial: right-to-left across (x grows right), anterior up (y grows down).
  // Coronal: x grows right, superior up (z grows up -> sv = -1). Sagittal: anterior left (y grows right), z up.
  const Panel panels[3] = {{0, 1, 2, 1, 1}, {0, 2, 1, 1, -1}, {1, 2, 0, 1, -1}};
  std::vector<int> widths, heights;
  for (const auto& p : panels) {
    widths.push_back(static_cast<int>(std::ceil((box.hi[p.u] - box.lo[p.u]) / px)) + 1);
    heights.push_back(static_cast<int>(std::ceil((box.hi[p.v] - box.lo[p.v]) / px)) + 1);
  }
  const int gap = 6;
  const int height = *std::max_element(heights.begin(), heights.end());
  RgbImage img(widths[0] + widths[1] + widths[2] + 2 * gap, height);
  int x0 = 0;
  for (int n = 0; n < 3; ++n) {
    const Panel& p = panels[n];
    auto world_of = [&](int x, int y) {
      Vec3 q = centre;
      q[p.u] = p.su > 0 ? box.lo[p.u] + x * px : box.hi[p.u] - x * px;
      q[p.v] = p.sv > 0 ? box.lo[p.v] + y * px : box.hi[p.v] - y * px;
      return q;
    };
    for (int y = 0; y < heights[n]; ++y)
      for (int x = 0; x < widths[n]; ++x) {
        const Vec3 ijk = g.lps_to_index(world_of(x, y));
        if (!g.contains_index(ijk)) {
          img.set(x0 + x, y, 0, 0, 60);  // outside the volume: dark blue
          continue;
        }
        const double t = std::clamp((sample_trilinear(volume, ijk) - lo) / (hi - lo), 0.0, 1.0);
        const auto c = static_cast<std::uint8_t>(std::lround(255 * t));
        img.set(x0 + x, y, c, c, c);
      }
    for (const MaskOverlay& ov : overlays) {
      if (ov.mask == nullptr || ov.mask->empty()) continue;
      const Grid& mg = ov.mask->grid;
      std::vector<std::uint8_t> inside(static_cast<std::size_t>(widths[n]) * heights[n], 0);
      for (int y = 0; y < heights[n]; ++y)
        for (int x = 0; x < widths[n]; ++x) {
          const Vec3 ijk = mg.lps_to_index(world_of(x, y));
          std::array<std::int64_t, 3> v{};
          bool in = true;
          for (int a = 0; a < 3; ++a) {
            v[a] = std::llround(ijk[a]);
            in = in && v[a] >= 0 && v[a] < mg.size[a];
          }
          inside[static_cast<std::size_t>(y) * widths[n] + x] = in && ov.mask->at(v[0], v[1], v[2]) != 0;
        }
      for (int y = 0; y < heights[n]; ++y)
        for (int x = 0; x < widths[n]; ++x) {
          const std::uint8_t c = inside[static_cast<std::size_t>(y) * widths[n] + x];
          const bool edge = (x + 1 < widths[n] && inside[static_cast<std::size_t>(y) * widths[n] + x + 1] != c) ||
                            (y + 1 < heights[n] && inside[static_cast<std::size_t>(y + 1) * widths[n] + x] != c);
          if (edge) img.set(x0 + x, y, ov.rgb[0], ov.rgb[1], ov.rgb[2]);
        }
    }
    for (const auto& organ : seeds)
      for (const auto& s : organ.points) {
        const int x = static_cast<int>(std::lround(p.su > 0 ? (s.lps_mm[p.u] - box.lo[p.u]) / px : (box.hi[p.u] - s.lps_mm[p.u]) / px));
        const int y = static_cast<int>(std::lround(p.sv > 0 ? (s.lps_mm[p.v] - box.lo[p.v]) / px : (box.hi[p.v] - s.lps_mm[p.v]) / px));
        const bool near = std::abs(s.lps_mm[p.w] - centre[p.w]) <= 3.0;
        const int arm = near ? 6 : 2;
        for (int d = -arm; d <= arm; ++d) {
          if (x + d >= 0 && x + d < widths[n]) img.set(x0 + x + d, y, 255, near ? 0 : 150, 0);
          if (x >= 0 && x < widths[n]) img.set(x0 + x, y + d, 255, near ? 0 : 150, 0);
        }
      }
    x0 += widths[n] + gap;
  }
  return img;
}

}  // namespace psm
