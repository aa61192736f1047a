#include "pipeline/config.h"

#include <algorithm>
#include <fstream>

#include "pipeline/errors.h"

namespace psm {
namespace {

std::size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j)
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1)});
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

//! Deepest nesting of objects flatten() follows: parameter keys have at most four parts ("segment.sphere.side"), and
//! the recursion would overflow the stack on a document of 100 000 nested objects (fuzz/regressions/config/).
constexpr int kMaxConfigDepth = 16;

void flatten(const nlohmann::json& node, const std::string& prefix,
             std::vector<std::pair<std::string, nlohmann::json>>& out, int depth = 0) {
  if (depth > kMaxConfigDepth)
    throw ConfigError("objects nested deeper than " + std::to_string(kMaxConfigDepth) + " levels at '" +
                      prefix.substr(0, 80) + "...' (parameter keys have at most 4 parts)");
  for (auto it = node.begin(); it != node.end(); ++it) {
    const std::string key = prefix.empty() ? it.key() : prefix + "." + it.key();
    if (it->is_object())
      flatten(*it, key, out, depth + 1);
    else
      out.emplace_back(key, *it);
  }
}

}  // namespace

std::vector<ParamGroup> Config::groups() {
  return {
      {"ingest", "exam and seed input", ingest.params()},
      {"preprocess.crop", "region of interest around the seeds", preprocess.crop.params()},
      {"preprocess.resample", "isotropic resampling (trilinear)", preprocess.resample.params()},
      {"preprocess.smooth", "edge-preserving smoothing", preprocess.smooth.params()},
      {"segment", "deformable-sphere segmentation", segment.params()},
      {"segment.sphere", "initial quad-spheres", segment.deform.sphere.params()},
      {"segment.features", "feature predicates (used with segment.features_profile=custom)",
       segment.deform.features.params()},
      {"segment.search", "correspondence search along vertex normals", segment.deform.search.params()},
      {"segment.schedule", "search length schedule", segment.deform.schedule.params()},
      {"segment.flip", "eq. 3.2 flip test", segment.deform.flip.params()},
      {"segment.self_intersection", "global self-intersection avoidance", segment.deform.self_intersection.params()},
      {"segment.laplacian", "least-squares Laplacian deformation (step 5)", segment.deform.laplacian.params()},
      {"segment.iteration", "time step, convergence, inter-mesh test, threads", segment.deform.iteration.params()},
      {"assemble", "one watertight surface per organ: stitching, seam relaxation, union fallback", assemble.params()},
      {"tetrahedralize", "TetGen volumetric meshes: quality bounds, size, multi-organ mode", tetrahedralize.params()},
      {"export", "the asset folder: glTF/Draco, surfaces, volume formats, SOFA scene, manifest", export_.params()},
      {"output", "intermediate files written into the output folder", output.params()},
      {"limits", "memory budget and wall-time limit of the run", limits.params()},
  };
}

Param find_param(Config& config, const std::string& full_key) {
  std::vector<std::string> all;
  for (auto& g : config.groups())
    for (auto& p : g.params) {
      const std::string key = g.name + "." + p.key;
      if (key == full_key) return p;
      all.push_back(key);
    }
  // One edit distance per known key (the sort's comparator computed two per comparison: seconds of CPU for a key of
  // a few kB, fuzz_config), and none for keys far longer than any parameter's.
  std::string hint;
  if (full_key.size() <= 128) {
    std::size_t best = std::string::npos, best_distance = 0;
    for (std::size_t i = 0; i < all.size(); ++i) {
      const std::size_t d = edit_distance(all[i], full_key);
      if (best == std::string::npos || d < best_distance) best = i, best_distance = d;
    }
    if (best != std::string::npos && best_distance <= std::max<std::size_t>(3, full_key.size() / 3))
      hint = "; did you mean '" + all[best] + "'?";
  }
  const std::string shown = full_key.size() <= 200 ? full_key : full_key.substr(0, 200) + "...";
  throw ConfigError("unknown parameter '" + shown + "'" + hint + " (psmesh params lists them all)");
}

void apply_config_json(Config& config, const nlohmann::json& doc, const std::string& source) {
  if (!doc.is_object()) throw ConfigError(source + ": the configuration must be a JSON object");
  std::vector<std::pair<std::string, nlohmann::json>> items;
  try {
    flatten(doc, "", items);
  } catch (const ConfigError& e) {
    throw ConfigError(source + ": " + e.what());
  }
  for (const auto& [key, value] : items) {
    try {
      find_param(config, key).set(value, key);
    } catch (const ConfigError& e) {
      throw ConfigError(source + ": " + e.what());
    }
  }
}

void load_config_file(Config& config, const std::filesystem::path& file) {
  std::error_code ec;
  if (!std::filesystem::exists(file, ec)) throw InputNotFound("config file not found: " + file.string());
  std::ifstream in(file);
  if (!in) throw IoError("cannot open config file: " + file.string());
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(in, nullptr, true, /*ignore_comments=*/true);
  } catch (const nlohmann::json::exception& e) {
    throw ConfigError("config file " + file.string() + " is not valid JSON: " + e.what());
  }
  apply_config_json(config, doc, "config file " + file.string());
}

void apply_override(Config& config, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw ConfigError("--set '" + assignment + "': expected group.key=value, e.g. preprocess.smooth.iterations=3");
  const std::string key = assignment.substr(0, eq);
  find_param(config, key).set_from_string(assignment.substr(eq + 1), key);
}

nlohmann::json config_to_json(const Config& config) {
  Config copy = config;
  // "preprocess.smooth" nests as {"preprocess": {"smooth": {...}}}, the shape config files use.
  nlohmann::json nested = nlohmann::json::object();
  for (auto& g : copy.groups()) {
    std::string pointer;
    std::string part;
    for (char c : g.name + ".") {
      if (c == '.') {
        pointer += "/" + part;
        part.clear();
      } else {
        part += c;
      }
    }
    for (auto& p : g.params) nested[nlohmann::json::json_pointer(pointer + "/" + p.key)] = p.get();
  }
  return nested;
}

}  // namespace psm
