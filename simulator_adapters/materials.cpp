// Organ material table (see materials.h for the units and the derivation E = 2 (1 + nu) mu).
#include "simulator_adapters/materials.h"

#include <cctype>
#include <cmath>
#include <sstream>

#include "pipeline/errors.h"

namespace psm {
namespace {

constexpr double kNu = 0.45;  // nearly incompressible, reduced from ~0.49 against locking of linear tetrahedra

//! E from an MRE shear stiffness mu (Pa) with nu = kNu.
constexpr double youngs_from_shear(double mu_pa) { return 2.0 * (1.0 + kNu) * mu_pa; }

std::vector<Material> make_table() {
  return {
      // Venkatesh SK, Wang G, Teo LLS, Ang BWL. Magnetic resonance elastography of liver in healthy Asians: normal
      // liver stiffness quantification and reproducibility assessment. J Magn Reson Imaging 2014;39(1):1-8.
      // 41 healthy adults, 60 Hz: |G*| = 2.09 +/- 0.22 kPa.
      {"liver", youngs_from_shear(2090.0), kNu, 1060.0,
       "E = 2(1+nu)*2.09 kPa: MRE liver stiffness of healthy adults at 60 Hz (Venkatesh et al., J Magn Reson "
       "Imaging 2014;39(1):1-8); nu = 0.45 (near-incompressible, reduced for linear tets); density ICRU Report 46 "
       "(1992) adult liver 1.06 g/cm^3"},
      // Mannelli L, Godfrey E, Joubert I, et al. MR elastography: spleen stiffness measurements in healthy volunteers -
      // preliminary experience. AJR Am J Roentgenol 2010;195(2):387-392. 16 volunteers, 60 Hz, right-side driver:
      // 3565 +/- 586 Pa.
      {"spleen", youngs_from_shear(3565.0), kNu, 1060.0,
       "E = 2(1+nu)*3.565 kPa: MRE spleen stiffness of healthy volunteers at 60 Hz (Mannelli et al., AJR Am J "
       "Roentgenol 2010;195(2):387-392); nu = 0.45; density ICRU Report 46 (1992) adult spleen 1.06 g/cm^3"},
      // Rouviere O, Souchon R, Pagnoux G, et al. Magnetic resonance elastography of the kidneys: feasibility and
      // reproducibility in young healthy adults. J Magn Reson Imaging 2011;34(4):880-886. Renal parenchyma at 45 Hz:
      // shear modulus 4.9 +/- 0.5 kPa.
      {"kidney", youngs_from_shear(4900.0), kNu, 1050.0,
       "E = 2(1+nu)*4.9 kPa: MRE renal parenchyma shear modulus of young healthy adults at 45 Hz (Rouviere et al., J "
       "Magn Reson Imaging 2011;34(4):880-886); nu = 0.45; density ICRU Report 46 (1992) adult kidney 1.05 g/cm^3"},
      // Xu Y, Cai X, Shi Y, et al. Normative pancreatic stiffness levels and related influences established by magnetic
      // resonance elastography in volunteers. J Magn Reson Imaging 2020;52(2):448-458. Healthy volunteers, 40 Hz:
      // 1.14 +/- 0.13 kPa.
      {"pancreas", youngs_from_shear(1140.0), kNu, 1040.0,
       "E = 2(1+nu)*1.14 kPa: MRE pancreatic stiffness of healthy volunteers at 40 Hz (Xu et al., J Magn Reson "
       "Imaging 2020;52(2):448-458); nu = 0.45; density ICRU Report 46 (1992) adult pancreas 1.04 g/cm^3"},
  };
}

}  // namespace

const std::vector<Material>& material_table() {
  static const std::vector<Material> table = make_table();
  return table;
}

const Material& default_material() {
  // E = 5 kPa sits inside the 3-14 kPa span of the MRE-derived rows above; ICRU-46 average soft tissue density.
  static const Material row{"soft tissue (default)", 5000.0, kNu, 1030.0,
                            "psmesh default for organs without a row: E = 5 kPa, inside the 3-14 kPa span of the "
                            "MRE-derived abdominal organ rows; nu = 0.45; density ICRU Report 46 (1992) average soft "
                            "tissue 1.03 g/cm^3"};
  return row;
}

std::string material_key(const std::string& organ) {
  std::string s;
  for (char c : organ) {
    const auto u = static_cast<unsigned char>(c);
    s += (c == '-' || c == '.' || std::isspace(u)) ? '_' : static_cast<char>(std::tolower(u));
  }
  std::istringstream parts(s);
  std::string token, key;
  while (std::getline(parts, token, '_')) {
    if (token.empty() || token == "left" || token == "right" || token == "l" || token == "r" || token == "lt" ||
        token == "rt")
      continue;
    if (token == "kidneys") token = "kidney";
    key += (key.empty() ? "" : "_") + token;
  }
  return key;
}

MaterialLookup lookup_material(const std::string& organ) {
  const std::string key = material_key(organ);
  for (const Material& m : material_table())
    if (m.name == key) return {m, false};
  return {default_material(), true};
}

void validate_material(const Material& m, const std::string& what) {
  const auto bad = [&](const std::string& field, double v, const char* need) {
    std::ostringstream msg;
    msg << what << ": material '" << m.name << "' has " << field << " = " << v << " (" << need << ")";
    throw InvalidInput(msg.str());
  };
  if (!std::isfinite(m.youngs_modulus_pa) || m.youngs_modulus_pa <= 0)
    bad("youngs_modulus_pa", m.youngs_modulus_pa, "must be > 0");
  if (!std::isfinite(m.poisson_ratio) || m.poisson_ratio < 0 || m.poisson_ratio >= 0.5)
    bad("poisson_ratio", m.poisson_ratio, "must be in [0, 0.5)");
  if (!std::isfinite(m.density_kg_m3) || m.density_kg_m3 <= 0) bad("density_kg_m3", m.density_kg_m3, "must be > 0");
}

}  // namespace psm
