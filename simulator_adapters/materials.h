#pragma once
// Per-organ linear-elastic material table for simulator adapters (SOFA scene, asset manifest, solver decks).
// Units: Young's modulus in Pa, Poisson ratio dimensionless, density in kg/m^3 (SI; convert at the point of use).
//
// Where the numbers come from (each row's `source` string repeats its reference):
//  * Stiffness: in-vivo magnetic resonance elastography (MRE) of healthy adults, which reports the magnitude of the
//    complex shear modulus |G*| at the driving frequency. psmesh takes it as the shear modulus mu and converts with the
//    isotropic relation E = 2 (1 + nu) mu. This is an approximation: tissue is viscoelastic, and quasi-static moduli
//    are usually lower than MRE values at 40-60 Hz, so treat E as an order of magnitude, not a patient property.
//  * Poisson ratio: soft tissue is nearly incompressible (nu ~ 0.49); psmesh uses 0.45 for every row, a common
//    compromise that limits volumetric locking of linear tetrahedra (TetrahedronFEMForceField, C3D4).
//  * Density: ICRU Report 46 (1992) adult tissue densities.
// Overrides from the configuration are applied by the caller (the export stage), not here.
#include <string>
#include <vector>

namespace psm {

//! One row of the table.
struct Material {
  std::string name;              //!< table key: "liver", "kidney", ...; "soft tissue (default)" for the default
  double youngs_modulus_pa = 0;  //!< E, Pa
  double poisson_ratio = 0;      //!< nu, in [0, 0.5)
  double density_kg_m3 = 0;      //!< rho, kg/m^3
  std::string source;            //!< bibliographic reference and derivation of the row
};

//! The table's rows (liver, spleen, kidney, pancreas), in that order; the default row is not included.
const std::vector<Material>& material_table();

//! Row used for organs not in the table: generic abdominal soft tissue.
const Material& default_material();

//! Table key of an organ name: lower case, '-', ' ' and '.' treated as '_', side qualifiers dropped ("left", "right",
//! "l", "r", "lt", "rt"), plural "kidneys" -> "kidney". "Kidney_Left", "right kidney", "kidney-r" -> "kidney".
std::string material_key(const std::string& organ);

struct MaterialLookup {
  Material material;
  bool is_default = false;  //!< true when `organ` matched no row and default_material() was returned
};

//! Looks `organ` up by material_key(); unknown names (and "") give default_material() with is_default = true.
MaterialLookup lookup_material(const std::string& organ);

//! \throw psm::InvalidInput (message names `what` and the value) unless E > 0, 0 <= nu < 0.5 and rho > 0, all finite.
void validate_material(const Material& material, const std::string& what);

}  // namespace psm
