#include "pipeline/cli/slicer_module.h"

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <optional>
#include <random>
#include <sstream>

#include "pipeline/cli/commands.h"
#include "pipeline/config.h"
#include "pipeline/errors.h"
#include "pipeline/text.h"
#include "psmesh/version.h"
#include "stages/ingest/read_exam.h"
#include "stages/registry.h"

namespace psm::cli {
namespace fs = std::filesystem;
namespace {

//! A psmesh parameter shown on Slicer's GUI. The range comes from psmesh's parameter table; `gui_max` narrows the
//! slider where psmesh's bound is only a sanity limit (larger values still work through --slicer_set).
struct KeyParameter {
  const char* key;
  const char* label;
  double step;
  std::optional<double> gui_max;
};

const std::vector<KeyParameter>& key_parameters() {
  static const std::vector<KeyParameter> list{
      {"ingest.modality", "Modality", 0, {}},
      {"segment.sphere.side", "Sphere resolution (cells per cube face)", 1, 128},
      {"segment.iteration.max_iterations", "Maximum iterations", 1, 1000},
      {"tetrahedralize.target_edge_mm", "Target tetrahedron edge (mm, 0 = none)", 0.5, 50},
      {"tetrahedralize.min_dihedral_deg", "Minimum dihedral angle (deg)", 0.5, {}},
  };
  return list;
}

//! "tetrahedralize.target_edge_mm" -> "slicer_tetrahedralize_target_edge_mm" (no dashes: Slicer forbids them).
std::string flag_name(const std::string& key) {
  std::string name = std::string(kSlicerFlagPrefix + 2) + key;
  for (char& c : name)
    if (c == '.') c = '_';
  return name;
}

std::string xml_text(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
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
      default:
        out += c;
    }
  }
  return out;
}

std::string number_text(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.15g", v);
  return buf;
}

std::string value_text(const nlohmann::json& v) { return v.is_string() ? v.get<std::string>() : v.dump(); }

//! One parameter element. `attributes` is pre-formatted (leading space included); `extra` goes before the closing tag.
void element(std::ostringstream& s, const std::string& tag, const std::string& attributes, const std::string& name,
             const std::string& label, const std::string& description, const std::string& channel,
             const std::string& default_value = {}, const std::string& extra = {}) {
  s << "    <" << tag << attributes << ">\n"
    << "      <name>" << name << "</name>\n"
    << "      <longflag>" << name << "</longflag>\n"
    << "      <label>" << xml_text(label) << "</label>\n"
    << "      <description>" << xml_text(description) << "</description>\n";
  if (!channel.empty()) s << "      <channel>" << channel << "</channel>\n";
  if (!default_value.empty()) s << "      <default>" << xml_text(default_value) << "</default>\n";
  s << extra << "    </" << tag << ">\n";
}

void key_parameter_element(std::ostringstream& s, const KeyParameter& k) {
  Config config;
  const Param p = find_param(config, k.key);
  const std::string def = value_text(p.get());
  const std::string description = p.doc + (p.unit.empty() ? "" : " [" + p.unit + "]") + ". psmesh parameter " + k.key +
                                  ", default " + def + "; passed only when changed from the default, so a " +
                                  "configuration file can set it too.";
  std::string tag, extra;
  switch (p.kind) {
    case ParamKind::Real:
    case ParamKind::Integer: {
      tag = p.kind == ParamKind::Real ? "double" : "integer";
      extra = "      <constraints>\n";
      const double min = p.zero_allowed ? std::min(0.0, p.min) : p.min;  // the GUI cannot say "0 or [min, max]"
      if (std::isfinite(min)) extra += "        <minimum>" + number_text(min) + "</minimum>\n";
      const double max = k.gui_max ? std::min(*k.gui_max, p.max) : p.max;
      if (std::isfinite(max)) extra += "        <maximum>" + number_text(max) + "</maximum>\n";
      extra += "        <step>" + number_text(k.step) + "</step>\n      </constraints>\n";
      break;
    }
    case ParamKind::Choice:
      tag = "string-enumeration";
      // Enumeration values come after the other children (the order Slicer's examples use).
      for (const auto& c : p.choices) extra += "      <element>" + xml_text(c) + "</element>\n";
      break;
    case ParamKind::Text:
      tag = "string";
      break;
    case ParamKind::Boolean:
      tag = "boolean";
      break;
  }
  if (p.kind == ParamKind::Choice) {
    s << "    <" << tag << ">\n"
      << "      <name>" << flag_name(k.key) << "</name>\n"
      << "      <longflag>" << flag_name(k.key) << "</longflag>\n"
      << "      <label>" << xml_text(k.label) << "</label>\n"
      << "      <description>" << xml_text(description) << "</description>\n"
      << "      <default>" << xml_text(def) << "</default>\n"
      << extra << "    </" << tag << ">\n";
    return;
  }
  element(s, tag, "", flag_name(k.key), k.label, description, "", def, extra);
}

const std::vector<std::string> kLabelMapExtensions{".nrrd", ".nii.gz", ".nii", ".mha"};
const std::vector<std::string> kModelExtensions{".stl", ".ply", ".obj"};

std::string joined(const std::vector<std::string>& items) {
  std::string out;
  for (const auto& i : items) out += (out.empty() ? "" : ",") + i;
  return out;
}

//! The file's extension among `allowed` (".nii.gz" counts as one), lower case; empty when none matches.
std::string extension_of(const fs::path& file, const std::vector<std::string>& allowed) {
  std::string name = file.filename().string();
  for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  for (const auto& e : allowed)
    if (name.size() > e.size() && name.ends_with(e)) return e;
  return {};
}

//! Writes `target` through a sibling temporary file (same extension, so writers that go by it still work) renamed
//! into place. \throw OutputError
template <class Write>
void write_atomically(const fs::path& target, Write&& write) {
  const fs::path parent = target.parent_path().empty() ? fs::path(".") : target.parent_path();
  std::error_code ec;
  fs::create_directories(parent, ec);
  if (ec) throw OutputError("psmesh slicer: cannot create folder " + parent.string() + ": " + ec.message());
  const fs::path tmp = parent / (".psmesh-tmp-" + std::to_string(::getpid()) + "-" + target.filename().string());
  try {
    write(tmp);
  } catch (...) {
    fs::remove(tmp, ec);
    throw;
  }
  fs::rename(tmp, target, ec);
  if (ec) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw OutputError("psmesh slicer: cannot write " + target.string() + ": " + ec.message());
  }
}

//! A fresh folder under the system's temporary directory, removed with everything in it on destruction.
class TemporaryFolder {
 public:
  TemporaryFolder() {
    std::random_device rd;
    const fs::path base = fs::temp_directory_path();
    for (int attempt = 0; attempt < 16; ++attempt) {
      path_ = base / ("psmesh-slicer-" + std::to_string(::getpid()) + "-" + std::to_string(rd() % 1000000000u));
      std::error_code ec;
      if (fs::create_directory(path_, ec)) return;
    }
    throw OutputError("psmesh slicer: cannot create a temporary folder under " + base.string());
  }
  ~TemporaryFolder() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TemporaryFolder(const TemporaryFolder&) = delete;
  TemporaryFolder& operator=(const TemporaryFolder&) = delete;
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

}  // namespace

std::string slicer_module_xml() {
  std::ostringstream s;
  s << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
    << "<executable>\n"
    << "  <category>Segmentation</category>\n"
    << "  <title>psmesh organ mesh</title>\n"
    << "  <description>"
    << xml_text(
           "Patient-specific organ meshes from a CT or MR volume and seed points placed inside the organ: deformable "
           "spheres are inflated from the seeds, joined into one watertight surface and tetrahedralised. Outputs the "
           "organ's label map on the exam's grid, its surface model and, optionally, psmesh's whole asset folder "
           "(glTF, tetrahedral meshes, SOFA scene, report.json).")
    << "</description>\n"
    << "  <version>" << PSMESH_VERSION << "</version>\n"
    << "  <license>AGPL-3.0-or-later</license>\n"
    << "  <contributor>psmesh authors</contributor>\n"
    << "  <acknowledgements>" << xml_text("Runs psmesh " PSMESH_VERSION " (the `psmesh run` pipeline).")
    << "</acknowledgements>\n";

  s << "  <parameters>\n"
    << "    <label>Input and output</label>\n"
    << "    <description>The exam, the seed points and what to bring back into the scene.</description>\n";
  element(s, "image", " type=\"scalar\" fileExtensions=\".nrrd,.nii.gz,.nii,.mha\"", "slicer_exam", "Exam volume",
          "CT or MR volume to segment.", "input");
  element(s, "pointfile", " coordinateSystem=\"lps\" fileExtensions=\".mrk.json\"", "slicer_seeds", "Seed points",
          "Markups point list with one or more points inside the organ (passed to psmesh as Markups JSON, LPS).",
          "input");
  element(s, "string", "", "slicer_organ", "Organ name",
          "Name of the organ the seeds are in; names the outputs and the asset's organ.", "", "liver");
  element(s, "image",
          " type=\"label\" reference=\"slicer_exam\" fileExtensions=\"" + joined(kLabelMapExtensions) + "\"",
          "slicer_label_map", "Output label map",
          "The organ's mask on the exam's grid (voxel centres inside the final watertight surface).", "output");
  element(s, "geometry", " type=\"model\" fileExtensions=\"" + joined(kModelExtensions) + "\"", "slicer_model",
          "Output surface model",
          "The organ's watertight surface in millimetres (file header SPACE=LPS, which Slicer reads).", "output");
  element(s, "directory", "", "slicer_output_dir", "Asset folder (optional)",
          "Keep psmesh's whole asset folder here (replaced atomically; must be empty or a previous psmesh output). "
          "Leave empty to keep only the outputs above.",
          "output");
  s << "  </parameters>\n";

  s << "  <parameters>\n"
    << "    <label>Key parameters</label>\n"
    << "    <description>The most used psmesh parameters; psmesh params lists all of them.</description>\n";
  for (const KeyParameter& k : key_parameters()) key_parameter_element(s, k);
  s << "  </parameters>\n";

  s << "  <parameters advanced=\"true\">\n"
    << "    <label>Advanced</label>\n"
    << "    <description>Any psmesh parameter, from a configuration file or as overrides.</description>\n";
  element(s, "file", " fileExtensions=\".json\"", "slicer_config", "Configuration file",
          "psmesh JSON configuration, applied before the parameters above.", "input");
  element(s, "string-vector", "", "slicer_set", "Parameter overrides",
          "Comma separated group.key=value assignments (see psmesh params), applied last, e.g. "
          "segment.iteration.alpha=0.4,export.draco=false.",
          "");
  s << "  </parameters>\n"
    << "</executable>\n";
  return s.str();
}

bool is_slicer_invocation(int argc, char** argv) {
  for (int i = 1; i < argc; ++i)
    if (argv[i] && std::string_view(argv[i]).starts_with(kSlicerFlagPrefix)) return true;
  return false;
}

void add_slicer_options(CLI::App& sub, SlicerArgs& a) {
  sub.add_option("--slicer_exam", a.exam, "exam volume (NRRD, NIfTI, MetaImage)")->required();
  sub.add_option("--slicer_seeds", a.seeds, "seed points: 3D Slicer Markups JSON (.mrk.json, LPS or RAS)")->required();
  sub.add_option("--slicer_organ", a.organ, "organ name")->capture_default_str();
  sub.add_option("--slicer_label_map", a.label_map, "output label map (" + joined(kLabelMapExtensions) + ")");
  sub.add_option("--slicer_model", a.model, "output surface model (" + joined(kModelExtensions) + ")");
  sub.add_option("--slicer_output_dir", a.output_dir, "keep the whole asset folder here");
  sub.add_option("--slicer_config", a.config_file, "psmesh JSON configuration file");
  for (const KeyParameter& k : key_parameters()) {
    const std::string key = k.key;
    sub.add_option_function<std::string>(
        "--" + flag_name(key), [&a, key](const std::string& value) { a.parameters.emplace_back(key, value); },
        std::string("psmesh parameter ") + key);
  }
  sub.add_option("--slicer_set", a.overrides, "group.key=value overrides, comma separated")->delimiter(',');
}

int run_slicer_command(const SlicerArgs& args) {
  const std::string where = "psmesh slicer";
  if (args.label_map.empty() && args.model.empty() && args.output_dir.empty())
    throw InvalidInput(where + ": nothing to write; give --slicer_label_map, --slicer_model or --slicer_output_dir");
  if (args.organ.empty()) throw InvalidInput(where + ": --slicer_organ is empty");
  const std::string mask_ext = args.label_map.empty() ? "" : extension_of(args.label_map, kLabelMapExtensions);
  if (!args.label_map.empty() && mask_ext.empty())
    throw InvalidInput(where + ": label map " + args.label_map.string() + " must end with one of " +
                       joined(kLabelMapExtensions));
  const std::string model_ext = args.model.empty() ? "" : extension_of(args.model, kModelExtensions);
  if (!args.model.empty() && model_ext.empty())
    throw InvalidInput(where + ": model " + args.model.string() + " must end with one of " + joined(kModelExtensions));

  PipelineCommand c;
  c.last_stage = pipeline_stages().back()->name();
  c.inputs.exam = args.exam;
  c.inputs.seed_files = {args.seeds};
  c.inputs.organ = args.organ;
  if (!args.config_file.empty()) c.config_files = {args.config_file};
  c.progress = ProgressStyle::Quiet;  // Slicer reports anything on stderr as an error
  c.argv = args.argv;

  std::optional<TemporaryFolder> scratch;
  if (args.output_dir.empty()) {
    scratch.emplace();
    c.output_dir = scratch->path() / "asset";
    // Only the surfaces and masks leave the temporary folder: skip the other files.
    for (const char* o :
         {"export.gltf=false", "export.draco=false", "export.manifest=false", "export.volume_formats=false",
          "export.sofa=false", "output.write_previews=false", "output.write_work_volume=false"})
      c.overrides.emplace_back(o);
  } else {
    c.output_dir = args.output_dir;
  }
  for (const auto& [key, value] : args.parameters) {
    Config defaults, given;
    const Param d = find_param(defaults, key);
    const Param g = find_param(given, key);
    g.set_from_string(trim(value), key);
    if (g.get() != d.get()) c.overrides.push_back(key + "=" + trim(value));
  }
  for (const std::string& o : args.overrides)
    if (!trim(o).empty()) c.overrides.push_back(trim(o));
  if (!args.model.empty()) c.overrides.emplace_back("export.surfaces=true");

  run_pipeline_command(c);

  const std::string stem = file_stem(args.organ);
  if (!args.label_map.empty()) {
    const Mask mask = read_mask(c.output_dir / (stem + "_surface_mask.nii.gz"));
    write_atomically(args.label_map, [&](const fs::path& tmp) { write_mask(mask, tmp); });
  }
  if (!args.model.empty()) {
    const fs::path source = c.output_dir / "surfaces" / (stem + model_ext);
    if (!fs::is_regular_file(source))
      throw OutputError(where + ": the asset has no " + source.string() + " to copy to " + args.model.string());
    write_atomically(args.model, [&](const fs::path& tmp) {
      std::error_code ec;
      fs::copy_file(source, tmp, fs::copy_options::overwrite_existing, ec);
      if (ec)
        throw OutputError(where + ": cannot copy " + source.string() + " to " + tmp.string() + ": " + ec.message());
    });
  }
  std::cout << "psmesh: " << args.organ << " done";
  if (!args.label_map.empty()) std::cout << "; label map " << args.label_map.string();
  if (!args.model.empty()) std::cout << "; model " << args.model.string();
  if (!args.output_dir.empty()) std::cout << "; asset folder " << args.output_dir.string();
  std::cout << "\n";
  return 0;
}

}  // namespace psm::cli
