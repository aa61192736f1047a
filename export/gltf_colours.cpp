// Default organ colours for the glTF export (see default_organ_colour in gltf.h).
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <map>

#include "export/gltf.h"

namespace psm {
namespace {

struct Rgb8 {
  int r, g, b;
};

//! 3D Slicer's GenericAnatomyColors (sRGB 0..255), the entries for abdominal and thoracic structures psmesh meshes.
//! Keys are normalised names without a side: left and right organs share one colour in that table.
const std::map<std::string, Rgb8>& anatomy_colours() {
  static const std::map<std::string, Rgb8> table = {
      {"liver", {221, 130, 101}},
      {"spleen", {157, 108, 162}},
      {"kidney", {185, 102, 83}},
      {"pancreas", {249, 180, 111}},
      {"gallbladder", {139, 150, 98}},
      {"stomach", {216, 132, 105}},
      {"aorta", {224, 97, 76}},
      {"artery", {216, 101, 79}},
      {"inferior_vena_cava", {0, 147, 202}},  // "systemic venous system"
      {"ivc", {0, 147, 202}},
      {"portal_vein", {0, 151, 206}},  // "vein"
      {"vein", {0, 151, 206}},
      {"duodenum", {255, 253, 229}},
      {"esophagus", {211, 171, 143}},
      {"oesophagus", {211, 171, 143}},
      {"small_bowel", {205, 167, 142}},
      {"colon", {204, 168, 143}},
      {"urinary_bladder", {222, 154, 132}},
      {"bladder", {222, 154, 132}},
      {"ureter", {247, 182, 164}},
      {"urethra", {124, 186, 223}},
      {"adrenal_gland", {249, 186, 150}},
      {"prostate", {230, 158, 140}},
      {"uterus", {255, 181, 158}},
      {"lung", {197, 165, 145}},
      {"heart", {206, 110, 84}},
      {"trachea", {182, 228, 255}},
      {"thyroid_gland", {62, 162, 114}},
      {"biliary_tree", {0, 145, 30}},
      {"bone", {241, 214, 145}},
      {"vertebrae", {212, 188, 102}},  // "lumbar vertebral column"
      {"spine", {212, 188, 102}},
      {"ribs", {253, 232, 158}},
      {"skin", {177, 122, 101}},
      {"muscle", {192, 104, 88}},
      {"fat", {230, 220, 70}},
      {"tissue", {128, 174, 128}},
      {"tumor", {144, 238, 144}},  // "mass"
      {"tumour", {144, 238, 144}},
      {"lesion", {144, 238, 144}},
      {"cyst", {205, 205, 100}},
  };
  return table;
}

//! Slicer's "region 0" .. "region 15" colours, for organs the table does not name.
constexpr Rgb8 kRegionColours[16] = {{185, 232, 61}, {0, 226, 255},   {251, 159, 255}, {230, 169, 29},
                                     {0, 194, 113},  {104, 160, 249}, {221, 108, 158}, {137, 142, 0},
                                     {230, 70, 0},   {0, 147, 0},     {0, 147, 248},   {231, 0, 206},
                                     {129, 78, 0},   {0, 116, 0},     {0, 0, 255},     {157, 0, 0}};

std::string normalise(const std::string& name) {
  std::string s;
  for (char c : name)
    s += (c == ' ' || c == '-') ? '_' : static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

//! "kidney_left", "left_kidney" -> "kidney"; other names unchanged.
std::string without_side(const std::string& s) {
  for (const std::string side : {"left", "right"}) {
    if (s.size() > side.size() + 1 && s.rfind(side + "_", 0) == 0) return s.substr(side.size() + 1);
    if (s.size() > side.size() + 1 && s.compare(s.size() - side.size() - 1, side.size() + 1, "_" + side) == 0)
      return s.substr(0, s.size() - side.size() - 1);
  }
  return s;
}

float srgb_to_linear(int v8) {
  const double c = v8 / 255.0;
  return static_cast<float>(c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4));
}

}  // namespace

std::array<float, 4> default_organ_colour(const std::string& organ) {
  const std::string key = normalise(organ);
  const auto& table = anatomy_colours();
  auto it = table.find(key);
  if (it == table.end()) it = table.find(without_side(key));
  Rgb8 c;
  if (it != table.end()) {
    c = it->second;
  } else {
    std::uint32_t h = 2166136261u;  // FNV-1a: stable across runs and platforms
    for (unsigned char ch : key) h = (h ^ ch) * 16777619u;
    c = kRegionColours[h % 16];
  }
  return {srgb_to_linear(c.r), srgb_to_linear(c.g), srgb_to_linear(c.b), 1.0f};
}

}  // namespace psm
