// The QA report's pictures: slices with contours, the inflation strip, the 3-D view's data, the convergence curve.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>

#include "export/gltf.h"
#include "export/preview.h"
#include "export/qa_report_detail.h"
#include "export/qa_viewer_js.h"
#include "pipeline/errors.h"

namespace psm::qa_detail {
namespace {

struct Bounds {
  Vec3 lo{std::numeric_limits<double>::max(), std::numeric_limits<double>::max(), std::numeric_limits<double>::max()};
  Vec3 hi{std::numeric_limits<double>::lowest(), std::numeric_limits<double>::lowest(),
          std::numeric_limits<double>::lowest()};
  bool empty() const { return lo[0] > hi[0]; }
  void add(const Vec3& p) {
    for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]);
  }
  Vec3 centre() const { return 0.5 * (lo + hi); }
};

std::string base64(const std::string& bytes) {
  static const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  for (std::size_t i = 0; i < bytes.size(); i += 3) {
    const std::size_t n = std::min<std::size_t>(3, bytes.size() - i);
    std::uint32_t v = 0;
    for (std::size_t k = 0; k < 3; ++k) v = (v << 8) | (k < n ? static_cast<unsigned char>(bytes[i + k]) : 0u);
    for (std::size_t k = 0; k < 4; ++k) out += k <= n ? table[(v >> (18 - 6 * k)) & 63] : '=';
  }
  return out;
}

std::string png_img(const RgbImage& image, const std::string& alt) {
  return "<img src=\"data:image/png;base64," + base64(encode_png(image)) + "\" width=\"" + std::to_string(image.width) +
         "\" height=\"" + std::to_string(image.height) + "\" alt=\"" + escape(alt) + "\">";
}

const SurfaceMesh* surface_of(const PipelineData& data, const std::string& organ) {
  for (const SurfaceMesh& s : data.surfaces)
    if (s.organ == organ) return &s;
  return nullptr;
}

const OrganSeeds* seeds_of(const PipelineData& data, const std::string& organ) {
  for (const OrganSeeds& s : data.seeds)
    if (s.organ == organ) return &s;
  return nullptr;
}

//! A point inside the organ to slice through: the mask voxel nearest to the mask's centroid (a concave organ's
//! centroid may lie outside it); else the middle of `bounds`.
Vec3 slice_centre(const Mask* mask, const Bounds& bounds) {
  if (mask == nullptr || mask->empty()) return bounds.centre();
  const Grid& g = mask->grid;
  double sum[3] = {0, 0, 0};
  double n = 0;
  std::int64_t lo[3] = {g.size[0], g.size[1], g.size[2]}, hi[3] = {-1, -1, -1};
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i)
        if (mask->at(i, j, k) != 0) {
          sum[0] += static_cast<double>(i), sum[1] += static_cast<double>(j), sum[2] += static_cast<double>(k);
          n += 1;
          const std::int64_t v[3] = {i, j, k};
          for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], v[a]), hi[a] = std::max(hi[a], v[a]);
        }
  if (n == 0) return bounds.centre();
  const Vec3 c{sum[0] / n, sum[1] / n, sum[2] / n};
  double best = std::numeric_limits<double>::max();
  Vec3 at = c;
  for (std::int64_t k = lo[2]; k <= hi[2]; ++k)
    for (std::int64_t j = lo[1]; j <= hi[1]; ++j)
      for (std::int64_t i = lo[0]; i <= hi[0]; ++i) {
        if (mask->at(i, j, k) == 0) continue;
        const double di = (static_cast<double>(i) - c[0]) * g.spacing_mm[0],
                     dj = (static_cast<double>(j) - c[1]) * g.spacing_mm[1],
                     dk = (static_cast<double>(k) - c[2]) * g.spacing_mm[2];
        const double d = di * di + dj * dj + dk * dk;
        if (d < best) best = d, at = {static_cast<double>(i), static_cast<double>(j), static_cast<double>(k)};
      }
  return g.index_to_lps(at);
}

std::string legend_item(const std::array<std::uint8_t, 3>& rgb, const std::string& text) {
  return "<span class=\"legend\"><span class=\"swatch\" style=\"background:" + css_rgb(rgb) + "\"></span>" +
         escape(text) + "</span>";
}

std::string lps_text(const Vec3& p) {
  std::string s = "(";
  s += format("%.1f", p[0]) + ", " + format("%.1f", p[1]) + ", " + format("%.1f", p[2]) + ") mm LPS";
  return s;
}

}  // namespace

std::string organ_figures_html(const PipelineData& data, std::size_t o, const Mask* reference,
                               const QaReportOptions& options) {
  const std::string& organ = data.organs[o];
  if (!data.exam) return "<p class=\"missing\">No exam in the run data: no slices.</p>\n";
  const Volume& exam = data.exam->image;
  const SurfaceMesh* surface = surface_of(data, organ);
  const DeformResult* seg = data.segmentation ? &*data.segmentation : nullptr;

  // The region shown: the organ's final surface (else its deformed meshes) with a margin.
  Bounds b;
  if (surface != nullptr)
    for (const Vec3& p : surface->vertices_lps_mm) b.add(p);
  if (b.empty() && seg != nullptr)
    for (const DeformedMesh& m : seg->meshes)
      if (static_cast<std::size_t>(m.organ) == o)
        for (const Vec3& p : m.positions_lps_mm) b.add(p);
  const Mask* mask = o < data.organ_masks.size() ? &data.organ_masks[o] : nullptr;
  PreviewOptions view;
  view.auto_window = data.exam->info.modality != Modality::CT;
  double extent = 0;
  if (!b.empty()) {
    for (int a = 0; a < 3; ++a) extent = std::max(extent, b.hi[a] - b.lo[a]);
    const double margin = std::max(10.0, 0.15 * extent);
    view.region = PreviewRegion{b.lo - Vec3{margin, margin, margin}, b.hi + Vec3{margin, margin, margin}};
    extent += 2 * margin;
  } else {
    const Grid& g = exam.grid;
    for (int a = 0; a < 3; ++a) extent = std::max(extent, static_cast<double>(g.size[a]) * g.spacing_mm[a]);
    b.add(g.index_to_lps({0.5 * static_cast<double>(g.size[0] - 1), 0.5 * static_cast<double>(g.size[1] - 1),
                          0.5 * static_cast<double>(g.size[2] - 1)}));
  }
  view.pixel_mm = std::max(extent / options.panel_pixels, exam.grid.min_spacing_mm() / 4);

  SeedSet organ_seeds;
  if (const OrganSeeds* s = seeds_of(data, organ)) organ_seeds.push_back(*s);
  std::string html;

  // 1. The final surface on three slices through the organ.
  {
    const Vec3 centre = slice_centre(mask, b);
    std::vector<MaskOverlay> masks;
    if (reference != nullptr) masks.push_back({reference, kReferenceOutline});
    std::vector<MeshOverlay> meshes;
    for (const SurfaceMesh& s : data.surfaces)
      if (s.organ != organ) meshes.push_back({&s, organ_rgb8(s.organ)});
    if (surface != nullptr) meshes.push_back({surface, kOwnContour});
    const RgbImage image = render_preview(exam, organ_seeds, centre, view, masks, meshes);
    html +=
        "<h3>Final surface on the exam</h3>\n<figure class=\"slices\">" +
        png_img(image, organ + ": axial, coronal and sagittal slices through " + lps_text(centre)) +
        "\n<figcaption>Slices through " + escape(lps_text(centre)) +
        ". Left to right: axial (seen from the feet: patient's right on the left, anterior up), coronal (seen "
        "from the front: right on the left, superior up), sagittal (seen from the patient's left: anterior on "
        "the left, superior up).<br>" +
        (surface != nullptr ? legend_item(kOwnContour, organ + " final surface")
                            : std::string("<span class=\"missing\">no final surface (assemble did not run)</span>"));
    for (const SurfaceMesh& s : data.surfaces)
      if (s.organ != organ) html += legend_item(organ_rgb8(s.organ), s.organ);
    if (reference != nullptr) html += legend_item(kReferenceOutline, "ground truth");
    html += legend_item({255, 0, 0}, "seed within 3 mm of the plane") + legend_item({255, 150, 0}, "other seed") +
            "</figcaption></figure>\n";
  }

  // 2. The inflation: the deformed meshes at a few iterations on the axial slice through the first seed.
  const int stored = static_cast<int>(data.inflation.size());
  const int panels = std::min(options.inflation_panels, stored);
  if (options.inflation_panels > 0 && seg != nullptr && panels > 0) {
    const Vec3 centre = !organ_seeds.empty() && !organ_seeds[0].points.empty() ? organ_seeds[0].points[0].lps_mm
                                                                               : slice_centre(mask, b);
    PreviewOptions axial = view;
    axial.panels = PreviewPanels::Axial;
    html += "<h3>Inflation</h3>\n<div class=\"strip\">";
    for (int k = 0; k < panels; ++k) {
      const int index = panels == 1
                            ? stored - 1
                            : static_cast<int>(std::lround(static_cast<double>(k) * (stored - 1) / (panels - 1)));
      const InflationSnapshot& snap = data.inflation[static_cast<std::size_t>(index)];
      std::vector<SurfaceMesh> shapes;
      shapes.reserve(snap.positions_lps_mm.size());
      std::vector<MeshOverlay> meshes;
      for (std::size_t m = 0; m < snap.positions_lps_mm.size() && m < seg->meshes.size(); ++m)
        shapes.push_back({data.organs[static_cast<std::size_t>(seg->meshes[m].organ)], snap.positions_lps_mm[m],
                          seg->sphere.triangles});
      for (std::size_t m = 0; m < shapes.size(); ++m)  // this organ's meshes last, on top
        if (static_cast<std::size_t>(seg->meshes[m].organ) != o)
          meshes.push_back({&shapes[m], organ_rgb8(shapes[m].organ)});
      for (std::size_t m = 0; m < shapes.size(); ++m)
        if (static_cast<std::size_t>(seg->meshes[m].organ) == o) meshes.push_back({&shapes[m], kOwnContour});
      const std::string label = "iteration " + std::to_string(snap.iteration) +
                                (snap.iteration == 0   ? " (initial spheres)"
                                 : index == stored - 1 ? " (last)"
                                                       : "");
      html += "<figure>" + png_img(render_preview(exam, organ_seeds, centre, axial, {}, meshes), organ + ", " + label) +
              "<figcaption>" + escape(label) + "</figcaption></figure>";
    }
    html += "</div>\n<p class=\"note\">Axial slice through the first seed, " + escape(lps_text(centre)) + ". " +
            legend_item(kOwnContour, organ + "'s deformed meshes") + " and the other organs' in their colours.</p>\n";
  } else if (options.inflation_panels > 0) {
    html += "<p class=\"missing\">No inflation snapshots in the run data.</p>\n";
  }
  return html;
}

std::string viewer_html(const PipelineData& data) {
  if (data.surfaces.empty())
    return "<p class=\"missing\">No final surfaces in the run data (the assemble stage did not run).</p>\n";
  Bounds b;
  for (const SurfaceMesh& s : data.surfaces)
    for (const Vec3& p : s.vertices_lps_mm) b.add(p);
  const Vec3 centre = b.centre();
  const double radius = 0.5 * norm(b.hi - b.lo);
  nlohmann::json organs = nlohmann::json::array();
  std::string list;
  for (const SurfaceMesh& s : data.surfaces) {
    std::string positions(s.vertices_lps_mm.size() * 12, '\0'), indices(s.triangles.size() * 12, '\0');
    for (std::size_t i = 0; i < s.vertices_lps_mm.size(); ++i)
      for (int a = 0; a < 3; ++a) {
        const auto f = static_cast<float>(s.vertices_lps_mm[i][a] - centre[a]);
        std::memcpy(positions.data() + 12 * i + 4 * a, &f, 4);  // little-endian on every platform psmesh builds on
      }
    for (std::size_t t = 0; t < s.triangles.size(); ++t)
      for (int k = 0; k < 3; ++k) {
        const auto v = static_cast<std::uint32_t>(s.triangles[t][k]);
        std::memcpy(indices.data() + 12 * t + 4 * k, &v, 4);
      }
    const auto rgb = organ_rgb8(s.organ);
    organs.push_back({{"name", s.organ},
                      {"rgb", {rgb[0] / 255.0, rgb[1] / 255.0, rgb[2] / 255.0}},
                      {"vertices", s.vertices_lps_mm.size()},
                      {"triangles", s.triangles.size()},
                      {"positions", base64(positions)},
                      {"indices", base64(indices)}});
  }
  const nlohmann::json doc = {
      {"organs", organs}, {"centre_lps_mm", {centre[0], centre[1], centre[2]}}, {"radius_mm", radius}};
  std::string json;  // "</" written as "<\/" (the same JSON), so no string in it can close the <script> element
  for (char c : doc.dump(-1, ' ', true)) {
    if (c == '/' && !json.empty() && json.back() == '<') json += '\\';
    json += c;
  }
  const std::string_view js = qa_viewer_js();
  if (js.find("</script") != std::string_view::npos)
    throw InternalError("viewer_html: the viewer script holds </script");
  return std::string("<div class=\"viewer\"><canvas id=\"psm-viewer\" width=\"720\" height=\"540\"></canvas>\n") +
         "<div id=\"psm-viewer-organs\" class=\"organs\"></div></div>\n"
         "<p id=\"psm-viewer-note\" class=\"note\">Drag to rotate, wheel to zoom, shift-drag to pan, double-click for "
         "the front view (from anterior: the patient's right on the left, superior up). The surfaces as exported, "
         "every triangle.</p>\n<script type=\"application/json\" id=\"psm-mesh-data\">" +
         json + "</script>\n<script>\n" + std::string(js) + "</script>\n";
}

std::string convergence_svg(const DeformResult& r) {
  if (r.history.empty()) return "";
  const double W = 560, H = 220, left = 56, right = 12, top = 10, bottom = 34;
  // The convergence measure (blue; the volume change in percent) and, for the displacement measures, the other
  // displacement statistic (green).
  const bool volume = r.convergence_measure == ConvergenceMeasure::Volume;
  const double scale = volume ? 100.0 : 1.0;
  const double threshold = scale * r.convergence_threshold;
  auto measure = [&](const IterationRecord& it) { return scale * convergence_value(it, r.convergence_measure); };
  auto other = [&](const IterationRecord& it) {
    return r.convergence_measure == ConvergenceMeasure::Mean ? it.p99_displacement_mm : it.mean_displacement_mm;
  };
  double lo = threshold > 0 ? threshold : 1e-3, hi = lo;
  for (const IterationRecord& it : r.history)
    for (double v : {measure(it), volume ? measure(it) : other(it)})
      if (std::isfinite(v) && v > 0) lo = std::min(lo, v), hi = std::max(hi, v);
  const double l0 = std::floor(std::log10(lo)), l1 = std::max(l0 + 1, std::ceil(std::log10(hi)));
  const double n = std::max<double>(1, static_cast<double>(r.history.size()));
  auto X = [&](double i) { return left + (W - left - right) * (i + 1) / n; };
  auto Y = [&](double v) {
    const double l = std::log10(std::max(v, std::pow(10.0, l0)));
    return top + (H - top - bottom) * (l1 - l) / (l1 - l0);
  };
  std::string s = "<svg class=\"plot\" width=\"" + format("%.0f", W) + "\" height=\"" + format("%.0f", H) +
                  "\" viewBox=\"0 0 " + format("%.0f", W) + " " + format("%.0f", H) +
                  "\" role=\"img\" aria-label=\"displacement per iteration\">";
  for (double l = l0; l <= l1; l += 1) {
    const std::string y = format("%.2f", Y(std::pow(10.0, l)));
    s += "<line x1=\"" + format("%.0f", left) + "\" x2=\"" + format("%.0f", W - right) + "\" y1=\"" + y + "\" y2=\"" +
         y + "\" class=\"grid\"/><text x=\"" + format("%.0f", left - 4) + "\" y=\"" + y +
         "\" class=\"tick\" text-anchor=\"end\" dominant-baseline=\"middle\">" + format("%g", std::pow(10.0, l)) +
         "</text>";
  }
  const std::string yc = format("%.2f", Y(threshold));
  s += "<line x1=\"" + format("%.0f", left) + "\" x2=\"" + format("%.0f", W - right) + "\" y1=\"" + yc + "\" y2=\"" +
       yc + "\" class=\"threshold\"/>";
  for (int series = 0; series < (volume ? 1 : 2); ++series) {
    std::string points;
    for (std::size_t i = 0; i < r.history.size(); ++i) {
      const double v = series == 0 ? measure(r.history[i]) : other(r.history[i]);
      if (i > 0) points += ' ';
      points += format("%.2f", X(static_cast<double>(i))) + "," + format("%.2f", Y(v));
    }
    s += "<polyline points=\"" + points + "\" class=\"" + (series == 0 ? "p99" : "mean") + "\"/>";
  }
  s += "<text x=\"" + format("%.0f", (W + left) / 2) + "\" y=\"" + format("%.0f", H - 6) +
       "\" class=\"tick\" text-anchor=\"middle\">iteration (1 .. " + std::to_string(r.history.size()) +
       ")</text></svg>";
  return s;
}

}  // namespace psm::qa_detail
