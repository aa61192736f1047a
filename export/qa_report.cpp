#include "export/qa_report.h"

#include <cmath>
#include <cstdio>
#include <functional>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <set>

#include "export/atomic_file.h"
#include "export/gltf.h"
#include "export/qa_report_detail.h"
#include "pipeline/errors.h"
#include "pipeline/text.h"

namespace psm {
namespace qa_detail {

std::string escape(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&#39;";
        break;
      default:
        out += c;
    }
  return out;
}

std::string format(const char* fmt, double value) {
  char text[64];
  std::snprintf(text, sizeof text, fmt, value);
  return text;
}

std::array<std::uint8_t, 3> organ_rgb8(const std::string& organ) {
  const std::array<float, 4> linear = default_organ_colour(organ);
  std::array<std::uint8_t, 3> out{};
  for (int c = 0; c < 3; ++c) {
    const double v = linear[c];
    const double s = v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1 / 2.4) - 0.055;
    out[c] = static_cast<std::uint8_t>(std::lround(255 * std::clamp(s, 0.0, 1.0)));
  }
  return out;
}

std::string css_rgb(const std::array<std::uint8_t, 3>& rgb) {
  return "rgb(" + std::to_string(rgb[0]) + "," + std::to_string(rgb[1]) + "," + std::to_string(rgb[2]) + ")";
}

}  // namespace qa_detail

namespace {

using nlohmann::json;
using qa_detail::escape;
using qa_detail::format;

const char* kStyle = R"css(
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0 auto;max-width:1400px;padding:0 16px 48px;color:#1b1b1b;background:#fff}
h1{font-size:22px;margin:18px 0 6px}h2{font-size:18px;margin:28px 0 8px;border-bottom:1px solid #ccc}h3{font-size:15px;margin:16px 0 6px}
nav a{margin-right:12px}table{border-collapse:collapse;margin:6px 0 12px}th,td{border:1px solid #ccc;padding:3px 8px;text-align:left;vertical-align:top;max-width:560px}
th{background:#f0f0f0}td.num{text-align:right;font-variant-numeric:tabular-nums}.ok{color:#176d2c}.bad{color:#b00020;font-weight:600}
figure{margin:6px 12px 6px 0;display:inline-block;vertical-align:top}figure img{max-width:100%;height:auto;image-rendering:auto;background:#000}
figcaption{font-size:12px;color:#444;max-width:1100px}.strip{display:flex;flex-wrap:wrap}.strip figure{margin-right:8px}
.legend{margin-right:12px;white-space:nowrap}.swatch{display:inline-block;width:12px;height:12px;margin-right:4px;vertical-align:-1px;border:1px solid #888}
.missing{color:#8a5a00}.note{font-size:12px;color:#444}.viewer{display:flex;flex-wrap:wrap;gap:12px;align-items:flex-start}
#psm-viewer{outline:1px solid #ccc;max-width:100%;cursor:grab;touch-action:none}.organs label{display:block;margin:2px 0}
svg.plot .grid{stroke:#ddd}svg.plot .threshold{stroke:#b00020;stroke-dasharray:4 3}svg.plot .p99{fill:none;stroke:#1f5fbf;stroke-width:1.5}
svg.plot .mean{fill:none;stroke:#2a9d3a;stroke-width:1.5}svg.plot .tick{font-size:11px;fill:#444}ul.warnings li{margin:2px 0}
)css";

//! The value at `path` (a range of keys) inside j, or null when a key is missing.
template <class Keys>
const json* at_path(const json& j, const Keys& path) {
  const json* v = &j;
  for (const char* key : path) {
    if (!v->is_object() || !v->contains(key)) return nullptr;
    v = &(*v)[key];
  }
  return v;
}

const json* at(const json& j, std::initializer_list<const char*> path) { return at_path(j, path); }

std::string text_of(const json* v) {
  if (v == nullptr || v->is_null()) return "&ndash;";
  if (v->is_boolean()) return v->get<bool>() ? "yes" : "no";
  if (v->is_number_integer()) return std::to_string(v->get<std::int64_t>());
  if (v->is_number_unsigned()) return std::to_string(v->get<std::uint64_t>());
  if (v->is_number()) {
    const double d = v->get<double>();
    return std::abs(d) >= 1e4 && std::abs(d) < 1e12 ? format("%.0f", d) : format("%.4g", d);
  }
  if (v->is_string()) return v->get<std::string>().empty() ? "&ndash;" : escape(v->get<std::string>());
  if (v->is_array()) {
    std::string s;
    for (const json& e : *v) s += (s.empty() ? "" : "; ") + text_of(&e);
    return s.empty() ? "&ndash;" : s;
  }
  return escape(v->dump());
}

//! What a good value is, for colouring a cell.
enum class Want { Any, True, False, Zero, One };

std::string cell(const json* v, Want want) {
  const std::string text = text_of(v);
  bool ok = true;
  if (v != nullptr && want != Want::Any) {
    if (want == Want::True || want == Want::False) ok = v->is_boolean() && v->get<bool>() == (want == Want::True);
    if (want == Want::Zero) ok = v->is_number() && v->get<double>() == 0;
    if (want == Want::One) ok = v->is_number() && v->get<double>() == 1;
  }
  const bool numeric = v != nullptr && v->is_number();
  std::string cls = numeric ? "num" : "";
  if (v != nullptr && want != Want::Any) cls += std::string(cls.empty() ? "" : " ") + (ok ? "ok" : "bad");
  return "<td" + (cls.empty() ? std::string() : " class=\"" + cls + "\"") + ">" + text + "</td>";
}

//! "a / b / c" of several values.
std::string cells_joined(const json& j, std::initializer_list<std::initializer_list<const char*>> paths) {
  std::string s;
  for (const auto& p : paths) s += (s.empty() ? "" : " / ") + text_of(at(j, p));
  return "<td class=\"num\">" + s + "</td>";
}

const StageReport* stage_named(const RunReport& run, const std::string& name) {
  for (const StageReport& s : run.stages)
    if (s.name == name) return &s;
  return nullptr;
}

//! One row of a transposed table: a measure, then one cell per column object.
struct Row {
  const char* label;
  //! Owned: an initializer_list member would point into the braced list's temporary array, gone once the vector of
  //! rows is built (AddressSanitizer: stack-use-after-scope).
  std::vector<const char*> path;
  Want want = Want::Any;
};

std::string transposed_table(const std::vector<const json*>& columns, const std::vector<std::string>& headers,
                             const std::vector<Row>& rows, const char* id) {
  std::string s = std::string("<table id=\"") + id + "\"><tr><th></th>";
  for (const std::string& h : headers) s += "<th>" + escape(h) + "</th>";
  s += "</tr>\n";
  for (const Row& r : rows) {
    s += std::string("<tr><th>") + r.label + "</th>";
    for (const json* c : columns) s += cell(at_path(*c, r.path), r.want);
    s += "</tr>\n";
  }
  return s + "</table>\n";
}

std::string validation_section(const RunReport& run) {
  const StageReport* st = stage_named(run, "assemble");
  const json* organs = st != nullptr ? at(st->metrics, {"organs"}) : nullptr;
  if (organs == nullptr || !organs->is_array() || organs->empty())
    return "<p class=\"missing\">No assemble metrics in the run report.</p>\n";
  std::vector<const json*> cols;
  std::vector<std::string> heads;
  for (const json& o : *organs) cols.push_back(&o), heads.push_back(o.value("organ", std::string("?")));
  const std::vector<Row> rows = {
      {"assembly path", {"path"}},
      {"triangles", {"validation", "triangles"}},
      {"vertices", {"validation", "vertices"}},
      {"volume (mL)", {"volume_ml"}},
      {"area (mm&sup2;)", {"validation", "area_mm2"}},
      {"valid organ surface", {"validation", "valid_organ_surface"}, Want::True},
      {"watertight", {"validation", "watertight"}, Want::True},
      {"closed", {"validation", "closed"}, Want::True},
      {"manifold", {"validation", "manifold"}, Want::True},
      {"outward (positive volume)", {"validation", "outward"}, Want::True},
      {"components", {"validation", "components"}, Want::One},
      {"genus", {"validation", "genus"}, Want::Zero},
      {"self-intersections checked", {"validation", "self_intersections_checked"}, Want::True},
      {"self-intersecting triangle pairs", {"validation", "self_intersecting_pairs"}, Want::Zero},
      {"boundary edges", {"validation", "boundary_edges"}, Want::Zero},
      {"non-manifold edges", {"validation", "non_manifold_edges"}, Want::Zero},
      {"non-manifold vertices", {"validation", "non_manifold_vertices"}, Want::Zero},
      {"degenerate faces", {"validation", "degenerate_faces"}, Want::Zero},
      {"duplicate faces", {"validation", "duplicate_faces"}, Want::Zero},
      {"unreferenced vertices", {"validation", "unreferenced_vertices"}, Want::Zero},
      {"min angle (&deg;)", {"validation", "min_angle_deg"}},
      {"max angle (&deg;)", {"validation", "max_angle_deg"}},
      {"shortest edge (mm)", {"validation", "min_edge_mm"}},
      {"mean edge (mm)", {"validation", "mean_edge_mm"}},
      {"longest edge (mm)", {"validation", "max_edge_mm"}},
      {"volume of the partial meshes (mL)", {"partial_meshes_volume_ml"}},
      {"contact gap between them (mL)", {"contact_gap", "volume_ml"}},
      {"volume vs partial meshes + gap (%)", {"volume_vs_parts_and_gap_pct"}},
      {"max distance to the partial meshes (mm)", {"distance_to_partial_meshes_mm", "max"}},
      {"max distance from the partial meshes (mm)", {"distance_from_partial_meshes_max_mm"}},
      {"problems", {"validation", "problems"}},
      {"why the assembly fell back to this path", {"fallback_reason"}},
  };
  return transposed_table(cols, heads, rows, "psm-validation");
}

std::string tet_section(const RunReport& run) {
  const StageReport* st = stage_named(run, "tetrahedralize");
  const json* parts = st != nullptr ? at(st->metrics, {"parts"}) : nullptr;
  if (parts == nullptr || !parts->is_array() || parts->empty())
    return "<p class=\"missing\">No tetrahedralize metrics in the run report.</p>\n";
  std::string s = "<p>Tetrahedra: " + text_of(at(st->metrics, {"tets"})) + " in " + std::to_string(parts->size()) +
                  " mesh(es), " + text_of(at(st->metrics, {"multi_organ"})) +
                  "; quality target met: " + text_of(at(st->metrics, {"quality_target_met"})) +
                  "; TetGen runs: " + text_of(at(st->metrics, {"tetgen_runs"})) + ".</p>\n";
  s += "<table id=\"psm-tets\"><tr><th></th>";
  for (const json& p : *parts) s += "<th>" + escape(p.value("name", std::string("?"))) + "</th>";
  s += "</tr>\n";
  auto row = [&](const char* label, const std::function<std::string(const json&)>& f) {
    s += std::string("<tr><th>") + label + "</th>";
    for (const json& p : *parts) s += f(p);
    s += "</tr>\n";
  };
  auto plain = [&](std::initializer_list<const char*> path, Want want = Want::Any) {
    return [path, want](const json& p) { return cell(at(p, path), want); };
  };
  row("organs", plain({"organs"}));
  row("vertices", plain({"vertices"}));
  row("tetrahedra", plain({"tets"}));
  row("inverted", plain({"quality", "inverted_count"}, Want::Zero));
  row("zero volume", plain({"quality", "zero_volume_count"}, Want::Zero));
  row("boundary conforming", plain({"boundary", "conforming"}, Want::True));
  row("volume (mm&sup3;)", plain({"quality", "total_volume_mm3"}));
  row("min dihedral (&deg;): min / p01 / median", [](const json& p) {
    return cells_joined(p, {{"quality", "min_dihedral_deg", "min"},
                            {"quality", "min_dihedral_deg", "p01"},
                            {"quality", "min_dihedral_deg", "p50"}});
  });
  row("max dihedral (&deg;): median / p99 / max", [](const json& p) {
    return cells_joined(p, {{"quality", "max_dihedral_deg", "p50"},
                            {"quality", "max_dihedral_deg", "p99"},
                            {"quality", "max_dihedral_deg", "max"}});
  });
  row("radius-edge ratio: median / p99 / max", [](const json& p) {
    return cells_joined(p, {{"quality", "radius_edge_ratio", "p50"},
                            {"quality", "radius_edge_ratio", "p99"},
                            {"quality", "radius_edge_ratio", "max"}});
  });
  row("radius ratio: min / p01 / median", [](const json& p) {
    return cells_joined(
        p,
        {{"quality", "radius_ratio", "min"}, {"quality", "radius_ratio", "p01"}, {"quality", "radius_ratio", "p50"}});
  });
  row("scaled Jacobian: min / p01 / median", [](const json& p) {
    return cells_joined(p, {{"quality", "scaled_jacobian", "min"},
                            {"quality", "scaled_jacobian", "p01"},
                            {"quality", "scaled_jacobian", "p50"}});
  });
  row("tets below the min dihedral target", plain({"tets_below_min_dihedral"}));
  row("contact faces", plain({"contact_faces"}));
  return s + "</table>\n";
}

std::string segment_section(const PipelineData& data, const RunReport& run) {
  const StageReport* st = stage_named(run, "segment");
  std::string s;
  const json* organs = st != nullptr ? at(st->metrics, {"organs"}) : nullptr;
  if (st != nullptr) {
    const json* converged = at(st->metrics, {"converged"});
    const bool ok = converged != nullptr && converged->is_boolean() && converged->get<bool>();
    s += "<p>Iterations: " + text_of(at(st->metrics, {"iterations"})) + "; converged: <span class=\"" +
         (ok ? "ok" : "bad") + "\">" + text_of(converged) + "</span></p>\n";
  }
  if (organs != nullptr && organs->is_array() && !organs->empty()) {
    std::vector<const json*> cols;
    std::vector<std::string> heads;
    for (const json& o : *organs) cols.push_back(&o), heads.push_back(o.value("organ", std::string("?")));
    s += transposed_table(cols, heads,
                          {{"spheres (seeds)", {"spheres"}},
                           {"initial radii (mm)", {"initial_radii_mm"}},
                           {"features", {"features"}},
                           {"mask volume (mL)", {"mask_volume_ml"}},
                           {"deformed meshes' volume (mL)", {"mesh_volume_ml"}},
                           {"free vertices at the end", {"final_labels", "free"}},
                           {"static vertices at the end", {"final_labels", "static"}}},
                          "psm-segment");
  }
  if (data.segmentation && !data.segmentation->history.empty()) {
    const DeformResult& r = *data.segmentation;
    std::string caption;
    switch (r.convergence_measure) {
      case ConvergenceMeasure::Volume:
        caption = "Convergence measure per iteration (log scale): <span style=\"color:#1f5fbf\">the largest relative "
                  "change of an organ's volume</span>, %; dashed: the threshold " +
                  format("%.3g", 100.0 * r.convergence_threshold) + " %.";
        break;
      case ConvergenceMeasure::Mean:
      case ConvergenceMeasure::P99: {
        const bool mean = r.convergence_measure == ConvergenceMeasure::Mean;
        caption = std::string("Vertex displacement per iteration (mm, log scale): <span style=\"color:#1f5fbf\">") +
                  (mean ? "mean" : "99th percentile") + "</span> (the convergence measure), <span "
                  "style=\"color:#2a9d3a\">" + (mean ? "99th percentile" : "mean") + "</span>; dashed: the threshold " +
                  format("%.3g", r.convergence_threshold) + " mm.";
        break;
      }
    }
    s += "<figure>" + qa_detail::convergence_svg(r) + "<figcaption>" + caption + "</figcaption></figure>\n";
  }
  if (s.empty()) s = "<p class=\"missing\">The segment stage did not run.</p>\n";
  return s;
}

std::string stages_section(const RunReport& run) {
  if (run.stages.empty()) return "<p class=\"missing\">No stage ran.</p>\n";
  std::string s =
      "<table id=\"psm-stages\"><tr><th>stage</th><th>status</th><th>restored from the last run</th>"
      "<th>warnings</th><th>outputs</th><th>error</th></tr>\n";
  for (const StageReport& st : run.stages) {
    const bool ok = st.status == "ok";
    s += "<tr><td>" + escape(st.name) + "</td><td class=\"" + (ok ? "ok" : "bad") + "\">" + escape(st.status) +
         "</td><td>" + (st.restored ? "yes" : "no") + "</td><td class=\"num\">" + std::to_string(st.warnings.size()) +
         "</td><td class=\"num\">" + std::to_string(st.outputs.size()) + "</td><td>" +
         (st.error.empty() ? "&ndash;" : escape(st.error)) + "</td></tr>\n";
  }
  return s + "</table>\n";
}

std::string warnings_section(const RunReport& run) {
  if (run.warnings.empty()) return "<p class=\"ok\">No warnings.</p>\n";
  std::string s = "<ul class=\"warnings\" id=\"psm-warnings\">";
  for (const std::string& w : run.warnings) s += "<li>" + escape(w) + "</li>";
  return s + "</ul>\n";
}

std::string summary_section(const PipelineData& data, const RunReport& run) {
  std::string s = "<table id=\"psm-summary\">";
  auto row = [&](const char* label, const std::string& value_html) {
    s += std::string("<tr><th>") + label + "</th><td>" + value_html + "</td></tr>\n";
  };
  row("run status", std::string("<span class=\"") + (run.status == "ok" ? "ok" : "bad") + "\">" + escape(run.status) +
                        "</span>" + (run.error.empty() ? "" : ": " + escape(run.error)));
  if (data.exam) {
    const Exam& x = *data.exam;
    const Grid& g = x.image.grid;
    row("exam", escape(x.info.source_path.empty() ? data.inputs.exam.string() : x.info.source_path) + " (" +
                    escape(x.info.format) + ", " + modality_name(x.info.modality) + ")");
    row("grid", std::to_string(g.size[0]) + " &times; " + std::to_string(g.size[1]) + " &times; " +
                    std::to_string(g.size[2]) + " voxels of " + format("%.4g", g.spacing_mm[0]) + " &times; " +
                    format("%.4g", g.spacing_mm[1]) + " &times; " + format("%.4g", g.spacing_mm[2]) + " mm");
  }
  if (!data.inputs.exam_sha256.empty()) row("exam SHA-256", "<code>" + escape(data.inputs.exam_sha256) + "</code>");
  std::string organs;
  for (const std::string& o : data.organs) organs += (organs.empty() ? "" : ", ") + escape(o);
  row("organs", organs.empty() ? "&ndash;" : organs);
  row("seeds", std::to_string(total_seed_count(data.seeds)));
  row("warnings", std::to_string(run.warnings.size()));
  return s + "</table>\n";
}

void check_options(const PipelineData& data, const QaReportOptions& o) {
  if (o.inflation_panels < 0)
    throw InvalidInput("render_qa_report: inflation_panels " + std::to_string(o.inflation_panels) + " < 0");
  if (o.panel_pixels < 16)
    throw InvalidInput("render_qa_report: panel_pixels " + std::to_string(o.panel_pixels) + " < 16");
  std::set<std::string> seen;
  for (const auto& [organ, mask] : o.references) {
    bool known = false;
    for (const std::string& n : data.organs) known = known || n == organ;
    if (!known) {
      std::string list;
      for (const std::string& n : data.organs) list += (list.empty() ? "" : ", ") + n;
      throw InvalidInput("render_qa_report: reference for organ '" + organ +
                         "', which is not one of the run's organs (" + (list.empty() ? "none" : list) + ")");
    }
    if (!seen.insert(organ).second) throw InvalidInput("render_qa_report: two references for organ '" + organ + "'");
    if (mask == nullptr || mask->empty())
      throw InvalidInput("render_qa_report: the reference for organ '" + organ + "' has no mask");
  }
}

}  // namespace

std::string render_qa_report(const PipelineData& data, const RunReport& run, const QaReportOptions& options) {
  check_options(data, options);
  std::string html =
      "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
      "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>psmesh QA report</title>\n"
      "<style>" +
      std::string(kStyle) + "</style>\n</head>\n<body>\n<h1>psmesh QA report</h1>\n<nav>";
  std::vector<std::pair<std::string, std::string>> nav = {{"summary", "Summary"}, {"warnings", "Warnings"}};
  for (std::size_t o = 0; o < data.organs.size(); ++o)  // the index keeps ids unique ("a b" and "a_b" share a stem)
    nav.push_back({"organ-" + std::to_string(o) + "-" + file_stem(data.organs[o]), data.organs[o]});
  for (const auto& item : std::vector<std::pair<std::string, std::string>>{{"view3d", "3-D view"},
                                                                           {"validation", "Surface validation"},
                                                                           {"tets", "Tet quality"},
                                                                           {"segmentation", "Segmentation"},
                                                                           {"stages", "Stages"}})
    nav.push_back(item);
  for (const auto& [id, label] : nav) html += "<a href=\"#" + escape(id) + "\">" + escape(label) + "</a>";
  html += "</nav>\n<section id=\"summary\"><h2>Summary</h2>\n" + summary_section(data, run) + "</section>\n";
  html += "<section id=\"warnings\"><h2>Warnings (" + std::to_string(run.warnings.size()) + ")</h2>\n" +
          warnings_section(run) + "</section>\n";
  for (std::size_t o = 0; o < data.organs.size(); ++o) {
    const Mask* reference = nullptr;
    for (const auto& [organ, mask] : options.references)
      if (organ == data.organs[o]) reference = mask;
    html += "<section id=\"organ-" + std::to_string(o) + "-" + escape(file_stem(data.organs[o])) +
            "\" class=\"organ\"><h2>" + escape(data.organs[o]) + "</h2>\n" +
            qa_detail::organ_figures_html(data, o, reference, options) + "</section>\n";
  }
  html += "<section id=\"view3d\"><h2>3-D view</h2>\n" + qa_detail::viewer_html(data) + "</section>\n";
  html += "<section id=\"validation\"><h2>Surface validation</h2>\n" + validation_section(run) + "</section>\n";
  html += "<section id=\"tets\"><h2>Tetrahedral mesh quality</h2>\n" + tet_section(run) + "</section>\n";
  html += "<section id=\"segmentation\"><h2>Segmentation</h2>\n" + segment_section(data, run) + "</section>\n";
  html += "<section id=\"stages\"><h2>Stages</h2>\n" + stages_section(run) +
          "<p class=\"note\">Timings are in report.json only, so that the same inputs give the same page.</p>\n"
          "</section>\n</body>\n</html>\n";
  return html;
}

void write_qa_report(const PipelineData& data, const RunReport& run, const QaReportOptions& options,
                     const std::filesystem::path& html_file) {
  write_file_atomically(render_qa_report(data, run, options), html_file);
}

}  // namespace psm
