#include "stages/ingest/read_seeds.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "pipeline/errors.h"
#include "pipeline/sys_error.h"
#include "pipeline/text.h"

namespace psm {
namespace {

using nlohmann::json;

std::string organ_from_node_name(std::string name) {
  const std::string suffix = "_seeds";
  if (name.size() > suffix.size() && name.ends_with(suffix)) name.resize(name.size() - suffix.size());
  return name;
}

Vec3 to_lps(const Vec3& p, Frame frame) { return frame == Frame::RAS ? Vec3{-p[0], -p[1], p[2]} : p; }

Frame parse_frame(const std::string& text, const std::string& where) {
  std::string t = text;
  std::transform(t.begin(), t.end(), t.begin(), [](unsigned char c) { return std::toupper(c); });
  if (t == "LPS") return Frame::LPS;
  if (t == "RAS") return Frame::RAS;
  throw InvalidSeeds(where + ": unknown coordinate system '" + text + "' (expected LPS or RAS)");
}

void check_file(const std::filesystem::path& file) {
  std::error_code ec;
  if (!std::filesystem::exists(file, ec)) throw InputNotFound("seed file not found: " + file.string());
  if (std::filesystem::is_directory(file, ec)) throw IoError("seed file is a folder: " + file.string());
}

double parse_number(const std::string& t, const std::string& where) {
  const auto v = parse_double(t);
  if (!v) throw InvalidSeeds(where + ": '" + t + "' is not a number");
  if (!std::isfinite(*v)) throw InvalidSeeds(where + ": coordinate '" + t + "' is not finite");
  return *v;
}

//! node[key] as a string, `fallback` when absent. \throw InvalidSeeds when present but not a string (nlohmann's
//! value() would throw its own type_error, which is not a psm::Error).
std::string string_field(const json& node, const char* key, const std::string& fallback, const std::string& where) {
  const auto it = node.find(key);
  if (it == node.end()) return fallback;
  if (!it->is_string())
    throw InvalidSeeds(where + ": '" + key + "' must be a string, got " + std::string(it->type_name()));
  return it->get<std::string>();
}

OrganSeeds& organ_entry(SeedSet& set, const std::string& organ, const std::string& source) {
  for (auto& o : set)
    if (o.organ == organ) return o;
  set.push_back(OrganSeeds{organ, {}, source});
  return set.back();
}

}  // namespace

SeedSet read_markups_json(const std::filesystem::path& file, const std::optional<std::string>& organ) {
  check_file(file);
  std::ifstream in(file);
  if (!in) throw IoError("cannot open seed file: " + file.string());
  json doc;
  try {
    doc = json::parse(in);
  } catch (const json::exception& e) {
    throw IoError("seed file is not valid JSON: " + file.string() + ": " + e.what());
  }
  const std::string where = "seed file " + file.string();
  if (!doc.is_object() || !doc.contains("markups") || !doc["markups"].is_array())
    throw InvalidSeeds(where + ": not a 3D Slicer Markups file (no 'markups' array)");
  SeedSet out;
  for (const auto& node : doc["markups"]) {
    if (!node.is_object()) continue;
    const Frame frame = parse_frame(string_field(node, "coordinateSystem", "LPS", where), where);
    const std::string units = string_field(node, "coordinateUnits", "mm", where);
    if (units != "mm") throw InvalidSeeds(where + ": coordinateUnits '" + units + "' (only mm is supported)");
    const std::string name = organ ? *organ : organ_from_node_name(string_field(node, "name", "organ", where));
    if (name.empty()) throw InvalidSeeds(where + ": markups node has an empty name; pass --organ");
    if (!node.contains("controlPoints") || !node["controlPoints"].is_array()) continue;
    OrganSeeds& entry = organ_entry(out, name, file.string());
    int index = 0;
    for (const auto& cp : node["controlPoints"]) {
      ++index;
      if (!cp.is_object())
        throw InvalidSeeds(where + ": control point " + std::to_string(index) + " is not an object (got " +
                           std::string(cp.type_name()) + ")");
      const std::string status = string_field(cp, "positionStatus", "defined", where);
      if (status != "defined") continue;
      const std::string label = cp.contains("label") && cp["label"].is_string() ? cp["label"].get<std::string>()
                                                                                  : std::to_string(index);
      const std::string at = where + ", point '" + label + "'";
      if (!cp.contains("position") || !cp["position"].is_array() || cp["position"].size() != 3)
        throw InvalidSeeds(at + ": 'position' must be an array of 3 numbers");
      Vec3 p{};
      for (int a = 0; a < 3; ++a) {
        const auto& v = cp["position"][a];
        if (!v.is_number()) throw InvalidSeeds(at + ": position[" + std::to_string(a) + "] is not a number");
        p[a] = v.get<double>();
      }
      if (!all_finite(p)) throw InvalidSeeds(at + ": position is NaN or infinite");
      entry.points.push_back(Seed{label, to_lps(p, frame)});
    }
  }
  std::erase_if(out, [](const OrganSeeds& o) { return o.points.empty(); });
  if (out.empty()) throw InvalidSeeds(where + ": no defined control points");
  return out;
}

SeedSet read_seed_csv(const std::filesystem::path& file, const std::optional<std::string>& organ) {
  check_file(file);
  std::ifstream in(file);
  if (!in) throw IoError("cannot open seed file: " + file.string());
  const std::string where = "seed file " + file.string();
  Frame default_frame = Frame::LPS;
  std::vector<std::string> header;
  SeedSet out;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const std::string t = trim(line);
    if (t.empty()) continue;
    if (t[0] == '#') {
      const std::string body = trim(t.substr(1));
      const auto colon = body.find(':');
      if (colon != std::string::npos && trim(body.substr(0, colon)) == "frame")
        default_frame = parse_frame(trim(body.substr(colon + 1)), where);
      continue;
    }
    const auto cells = split(t, ',');
    if (header.empty()) {
      header = cells;
      for (const char* need : {"x", "y", "z"})
        if (std::find(header.begin(), header.end(), need) == header.end())
          throw InvalidSeeds(where + ": header line must name columns x, y, z (and organ unless --organ)");
      if (!organ && std::find(header.begin(), header.end(), "organ") == header.end())
        throw InvalidSeeds(where + ": header has no 'organ' column; add one or pass --organ");
      continue;
    }
    const std::string at = where + ":" + std::to_string(line_no);
    if (cells.size() != header.size())
      throw InvalidSeeds(at + ": " + std::to_string(cells.size()) + " cells, header has " +
                         std::to_string(header.size()));
    auto cell = [&](const std::string& name) -> std::optional<std::string> {
      const auto it = std::find(header.begin(), header.end(), name);
      if (it == header.end()) return std::nullopt;
      return cells[static_cast<std::size_t>(it - header.begin())];
    };
    const Vec3 p{parse_number(*cell("x"), at), parse_number(*cell("y"), at), parse_number(*cell("z"), at)};
    const Frame frame = cell("frame") && !cell("frame")->empty() ? parse_frame(*cell("frame"), at) : default_frame;
    const std::string name = organ ? *organ : *cell("organ");
    if (name.empty()) throw InvalidSeeds(at + ": empty organ name");
    OrganSeeds& entry = organ_entry(out, name, file.string());
    const std::string label = cell("label") ? *cell("label") : std::to_string(entry.points.size() + 1);
    entry.points.push_back(Seed{label, to_lps(p, frame)});
  }
  if (out.empty()) throw InvalidSeeds(where + ": no seed rows");
  return out;
}

OrganSeeds parse_seed_arg(const std::string& text, Frame frame) {
  const std::string where = "--seed '" + text + "'";
  const auto colon = text.find(':');
  if (colon == std::string::npos || colon == 0)
    throw InvalidSeeds(where + ": expected organ:x,y,z (mm), e.g. liver:-95.0,-167.3,394.3");
  const auto coords = split(text.substr(colon + 1), ',');
  if (coords.size() != 3) throw InvalidSeeds(where + ": expected three comma-separated coordinates");
  const Vec3 p{parse_number(coords[0], where), parse_number(coords[1], where), parse_number(coords[2], where)};
  return OrganSeeds{trim(text.substr(0, colon)), {Seed{"cli", to_lps(p, frame)}}, "--seed"};
}

SeedSet read_seed_file(const std::filesystem::path& file, const std::optional<std::string>& organ) {
  std::string name = file.filename().string();
  std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return std::tolower(c); });
  if (name.ends_with(".json")) return read_markups_json(file, organ);
  if (name.ends_with(".csv")) return read_seed_csv(file, organ);
  check_file(file);
  throw IoError("seed file " + file.string() + ": unknown format (expected .mrk.json or .csv)");
}

void merge_seeds(SeedSet& into, const SeedSet& more) {
  for (const auto& o : more) {
    OrganSeeds& entry = organ_entry(into, o.organ, o.source);
    for (const auto& p : o.points) {
      Seed s = p;
      if (s.label == "cli") s.label = "cli_" + std::to_string(entry.points.size() + 1);
      entry.points.push_back(s);
    }
  }
}

void write_markups_json(const OrganSeeds& seeds, const std::filesystem::path& file) {
  json points = json::array();
  int id = 0;
  for (const auto& p : seeds.points)
    points.push_back({{"id", std::to_string(++id)},
                      {"label", p.label},
                      {"position", {p.lps_mm[0], p.lps_mm[1], p.lps_mm[2]}},
                      {"positionStatus", "defined"}});
  const json doc = {
      {"@schema",
       "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/Schema/"
       "markups-schema-v1.0.3.json#"},
      {"markups",
       {{{"type", "Fiducial"},
         {"coordinateSystem", "LPS"},
         {"coordinateUnits", "mm"},
         {"name", seeds.organ + "_seeds"},
         {"controlPoints", points}}}}};
  errno = 0;
  std::ofstream out(file);
  if (!out) throw OutputError("cannot write seed file " + file.string() + ": " + system_reason());
  out << doc.dump(1) << '\n';
  out.flush();
  if (!out) throw OutputError("cannot write seed file " + file.string() + ": " + system_reason());
}

}  // namespace psm
