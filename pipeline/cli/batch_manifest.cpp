#include "pipeline/cli/batch_manifest.h"

#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "pipeline/config.h"
#include "pipeline/errors.h"
#include "stages/ingest/read_seeds.h"

namespace psm {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

//! Deepest nesting of arrays and objects a manifest may have (it needs 3). nlohmann's dump() and the checks recurse
//! once per level, so a document of 100 000 nested brackets would overflow the stack (fuzz/regressions/batch_manifest/).
constexpr int kMaxJsonDepth = 64;

//! A JSON value for a message: its dump, cut to 100 characters.
std::string shown(const json& v) {
  std::string s = v.dump(-1, ' ', false, json::error_handler_t::replace);
  if (s.size() > 100) s = s.substr(0, 100) + "... (" + std::to_string(s.size()) + " characters)";
  return s;
}

//! Builds the messages: "read_batch_manifest: FILE: exams[2] (\"case03\"): ...".
struct Where {
  std::string file;
  std::string context;  //!< "the top level", "defaults", "exams[2] (\"case03\")"
  [[noreturn]] void fail(const std::string& what) const {
    throw ConfigError("read_batch_manifest: " + file + ": " + context + ": " + what);
  }
};

void reject_unknown_keys(const json& object, const std::set<std::string>& allowed, const Where& where) {
  for (auto it = object.begin(); it != object.end(); ++it)
    if (!allowed.count(it.key())) {
      std::string list;
      for (const auto& k : allowed) list += (list.empty() ? "" : ", ") + k;
      where.fail("unknown key \"" + it.key() + "\" (allowed: " + list + ")");
    }
}

std::string get_string(const json& object, const std::string& key, const Where& where, bool required) {
  if (!object.contains(key)) {
    if (required) where.fail("missing required key \"" + key + "\"");
    return {};
  }
  const json& v = object.at(key);
  if (!v.is_string()) where.fail("\"" + key + "\" must be a string, got " + shown(v));
  if (v.get<std::string>().empty()) where.fail("\"" + key + "\" must not be empty");
  return v.get<std::string>();
}

std::vector<std::string> get_strings(const json& object, const std::string& key, const Where& where) {
  std::vector<std::string> out;
  if (!object.contains(key)) return out;
  const json& v = object.at(key);
  if (!v.is_array()) where.fail("\"" + key + "\" must be an array of strings, got " + shown(v));
  for (const auto& item : v) {
    if (!item.is_string() || item.get<std::string>().empty())
      where.fail("\"" + key + "\" must hold non-empty strings, got " + shown(item));
    out.push_back(item.get<std::string>());
  }
  return out;
}

fs::path resolve(const fs::path& base, const std::string& p) {
  return (fs::path(p).is_absolute() ? fs::path(p) : base / p).lexically_normal();
}

//! Normalised path without a trailing separator, so "a/b/" and "a/b" compare equal.
fs::path tidy(fs::path p) {
  p = p.lexically_normal();
  if (!p.has_filename() && p.has_parent_path() && p != p.root_path()) p = p.parent_path();
  return p;
}

//! True when `inner` is `outer` or lies below it (lexically).
bool within(const fs::path& inner, const fs::path& outer) {
  const fs::path a = tidy(inner), b = tidy(outer);
  auto ai = a.begin();
  for (auto bi = b.begin(); bi != b.end(); ++bi, ++ai)
    if (ai == a.end() || *ai != *bi) return false;
  return true;
}

//! Longest exam name: it names the exam's output folder and its log files, which must stay under NAME_MAX (255).
constexpr std::size_t kMaxNameLength = 200;

//! [A-Za-z0-9][A-Za-z0-9_.-]*. A loop, not std::regex: libstdc++'s regex executor recurses once per character and
//! overflows the stack on names of about 50 000 characters (fuzz/regressions/batch_manifest/).
bool valid_name(const std::string& name) {
  auto alnum = [](char c) { return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9'); };
  if (name.empty() || !alnum(name[0])) return false;
  for (char c : name)
    if (!alnum(c) && c != '_' && c != '.' && c != '-') return false;
  return true;
}

void check_overrides(const std::vector<std::string>& overrides, const Where& where) {
  for (const auto& o : overrides) {
    Config scratch;
    try {
      apply_override(scratch, o);
    } catch (const Error& e) {
      where.fail("\"set\" entry \"" + o + "\": " + e.what());
    }
  }
}

}  // namespace

BatchManifest read_batch_manifest(const fs::path& manifest) {
  BatchManifest out;
  out.file = fs::absolute(manifest).lexically_normal();
  const fs::path base = out.file.parent_path();
  std::error_code ec;
  if (!fs::is_regular_file(out.file, ec))
    throw InputNotFound("read_batch_manifest: manifest not found: " + out.file.string());
  std::ifstream in(out.file);
  if (!in) throw IoError("read_batch_manifest: cannot open " + out.file.string());
  json doc;
  try {
    doc = json::parse(in, [&](int depth, json::parse_event_t, json&) {
      if (depth > kMaxJsonDepth)
        throw ConfigError("read_batch_manifest: " + out.file.string() + ": JSON nested deeper than " +
                          std::to_string(kMaxJsonDepth) + " levels");
      return true;
    });
  } catch (const json::exception& e) {
    throw ConfigError("read_batch_manifest: " + out.file.string() + " is not valid JSON: " + e.what());
  }
  Where top{out.file.string(), "the top level"};
  if (!doc.is_object()) top.fail("the manifest must be a JSON object");
  reject_unknown_keys(doc, {"psmesh_manifest_version", "output_root", "defaults", "exams"}, top);
  if (!doc.contains("psmesh_manifest_version")) top.fail("missing required key \"psmesh_manifest_version\"");
  const json& version = doc.at("psmesh_manifest_version");
  if (!version.is_number_integer() || version.get<std::int64_t>() != 1)
    top.fail("unsupported psmesh_manifest_version " + shown(version) + " (this psmesh reads version 1)");
  const std::string root = get_string(doc, "output_root", top, false);
  out.output_root = resolve(base, root.empty() ? "assets" : root);

  std::vector<std::string> default_config, default_set;
  Frame frame = Frame::LPS;
  if (doc.contains("defaults")) {
    Where where{top.file, "defaults"};
    const json& d = doc.at("defaults");
    if (!d.is_object()) where.fail("\"defaults\" must be an object, got " + shown(d));
    reject_unknown_keys(d, {"config", "set", "seed_frame"}, where);
    default_config = get_strings(d, "config", where);
    default_set = get_strings(d, "set", where);
    check_overrides(default_set, where);
    const std::string f = get_string(d, "seed_frame", where, false);
    if (!f.empty() && f != "LPS" && f != "RAS")
      where.fail("\"seed_frame\" must be \"LPS\" or \"RAS\", got \"" + f + "\"");
    frame = f == "RAS" ? Frame::RAS : Frame::LPS;
  }

  if (!doc.contains("exams")) top.fail("missing required key \"exams\"");
  const json& exams = doc.at("exams");
  if (!exams.is_array() || exams.empty()) top.fail("\"exams\" must be a non-empty array, got " + shown(exams));
  std::map<std::string, std::size_t> names;
  std::vector<Where> wheres;
  for (std::size_t i = 0; i < exams.size(); ++i) {
    const json& e = exams[i];
    Where where{top.file, "exams[" + std::to_string(i) + "]"};
    if (!e.is_object()) where.fail("each exam must be an object, got " + shown(e));
    if (e.contains("name") && e.at("name").is_string()) {
      const std::string& name = e.at("name").get_ref<const std::string&>();
      where.context += " (\"" + (name.size() <= 64 ? name : name.substr(0, 64) + "...") + "\")";
    }
    reject_unknown_keys(e, {"name", "exam", "seeds", "seed", "organ", "series", "config", "set", "output"}, where);
    BatchExam x;
    x.name = get_string(e, "name", where, true);
    if (x.name.size() > kMaxNameLength)
      where.fail("\"name\" of " + std::to_string(x.name.size()) + " characters is too long (at most " +
                 std::to_string(kMaxNameLength) + ": it names files and folders)");
    if (!valid_name(x.name))
      where.fail("\"name\" \"" + x.name + "\" must match [A-Za-z0-9][A-Za-z0-9_.-]* (it names files and folders)");
    if (auto [it, fresh] = names.emplace(x.name, i); !fresh)
      where.fail("duplicate name \"" + x.name + "\" (also exams[" + std::to_string(it->second) + "])");
    x.exam = resolve(base, get_string(e, "exam", where, true));
    for (const auto& s : get_strings(e, "seeds", where)) x.seed_files.push_back(resolve(base, s));
    x.seed_args = get_strings(e, "seed", where);
    if (e.contains("seeds") && x.seed_files.empty()) where.fail("\"seeds\" must name at least one file");
    if (e.contains("seed") && x.seed_args.empty()) where.fail("\"seed\" must hold at least one organ:x,y,z string");
    if (x.seed_files.empty() && x.seed_args.empty())
      where.fail("missing required key \"seeds\" (seed files) or \"seed\" (organ:x,y,z strings)");
    x.seed_frame = frame;
    for (const auto& s : x.seed_args) {
      try {
        parse_seed_arg(s, frame);
      } catch (const Error& err) {
        where.fail("\"seed\" entry \"" + s + "\": " + err.what());
      }
    }
    x.organ = get_string(e, "organ", where, false);
    x.series = get_string(e, "series", where, false);
    for (const auto& c : default_config) x.config_files.push_back(resolve(base, c));
    for (const auto& c : get_strings(e, "config", where)) x.config_files.push_back(resolve(base, c));
    const auto own_set = get_strings(e, "set", where);
    check_overrides(own_set, where);
    x.overrides = default_set;
    x.overrides.insert(x.overrides.end(), own_set.begin(), own_set.end());
    const std::string o = get_string(e, "output", where, false);
    x.output = tidy(o.empty() ? out.output_root / x.name : resolve(base, o));
    out.exams.push_back(std::move(x));
    wheres.push_back(where);
  }

  // A psmesh run replaces its output folder as a whole: refuse outputs that would swallow other outputs, the logs and
  // summaries, the manifest's folder or any exam's inputs.
  for (std::size_t i = 0; i < out.exams.size(); ++i) {
    const BatchExam& a = out.exams[i];
    const Where& where = wheres[i];
    if (within(out.output_root, a.output))
      where.fail("\"output\" " + a.output.string() + " would hold output_root " + out.output_root.string());
    if (within(base, a.output))
      where.fail("\"output\" " + a.output.string() + " would hold the manifest's folder " + base.string());
    if (within(a.output, out.output_root / "logs"))
      where.fail("\"output\" " + a.output.string() + " lies in the batch's logs folder");
    for (std::size_t j = 0; j < out.exams.size(); ++j) {
      const BatchExam& b = out.exams[j];
      if (j != i && within(b.output, a.output))
        where.fail(tidy(b.output) == tidy(a.output)
                       ? "duplicate output " + a.output.string() + " (also exams[" + std::to_string(j) + "])"
                       : "\"output\" " + a.output.string() + " holds the output of exams[" + std::to_string(j) + "]");
      std::vector<fs::path> inputs{b.exam};
      inputs.insert(inputs.end(), b.seed_files.begin(), b.seed_files.end());
      inputs.insert(inputs.end(), b.config_files.begin(), b.config_files.end());
      for (const auto& p : inputs)
        if (within(p, a.output))
          where.fail("\"output\" " + a.output.string() + " holds " + p.string() + ", an input of exams[" +
                     std::to_string(j) + "] (the run replaces its output folder)");
    }
  }
  return out;
}

std::vector<std::string> psmesh_run_arguments(const BatchExam& exam) {
  std::vector<std::string> a{"run", exam.exam.string()};
  for (const auto& f : exam.seed_files) a.insert(a.end(), {"--seeds", f.string()});
  for (const auto& s : exam.seed_args) a.insert(a.end(), {"--seed", s});
  if (exam.seed_frame == Frame::RAS) a.insert(a.end(), {"--seed-frame", "RAS"});
  if (!exam.organ.empty()) a.insert(a.end(), {"--organ", exam.organ});
  if (!exam.series.empty()) a.insert(a.end(), {"--series", exam.series});
  a.insert(a.end(), {"-o", exam.output.string()});
  for (const auto& c : exam.config_files) a.insert(a.end(), {"--config", c.string()});
  for (const auto& s : exam.overrides) a.insert(a.end(), {"--set", s});
  a.insert(a.end(), {"--progress", "lines"});  // the log then shows each stage, its time and its warnings
  return a;
}

}  // namespace psm
