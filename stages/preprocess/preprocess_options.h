#pragma once
// Options of the preprocess stage: region of interest, isotropic resampling, edge-preserving smoothing.
#include <vector>

#include "pipeline/params.h"

namespace psm {

struct CropOptions {
  bool enabled = true;
  //! Margin around the seeds' bounding box, on each side.
  double margin_mm = 60.0;
  //! The ROI is grown by margin_mm on each face that the organ estimate reaches, at most this many times.
  int max_growth_steps = 4;

  std::vector<Param> params() {
    return {flag("enabled", enabled, "crop the exam to a region of interest around the seeds"),
            real("margin_mm", margin_mm, 0.0, 1000.0, "mm", "margin around the seeds' bounding box"),
            integer("max_growth_steps", max_growth_steps, 0, 20, "",
                    "times the ROI may grow by margin_mm where the organ estimate reaches its border")};
  }
};

struct ResampleOptions {
  bool enabled = true;
  //! Isotropic target spacing; 0 = the smallest input spacing (thesis 3.1).
  double target_spacing_mm = 0.0;

  std::vector<Param> params() {
    return {flag("enabled", enabled, "resample to isotropic voxels (trilinear)"),
            real("target_spacing_mm", target_spacing_mm, 0.0, 20.0, "mm",
                 "isotropic target spacing; 0 = smallest input spacing")};
  }
};

//! PeronaMalik: psmesh's own gradient anisotropic diffusion (the model of ITK's gradient filter, ~10x faster);
//! CurvatureAnisotropic, GradientAnisotropic: ITK's filters.
enum class SmoothMethod { None, CurvatureAnisotropic, GradientAnisotropic, PeronaMalik };

struct SmoothOptions {
  SmoothMethod method = SmoothMethod::PeronaMalik;
  int iterations = 10;
  //! Conductance of the diffusion (ITK's K, relative to the local gradient); lower preserves more edges.
  double conductance = 1.0;
  //! Time step as a fraction of the numerically stable maximum (spacing / 2^(dim+1)).
  double time_step_rel = 0.9;

  std::vector<Param> params() {
    return {choice("method", method,
                   {{SmoothMethod::None, "none"},
                    {SmoothMethod::CurvatureAnisotropic, "curvature"},
                    {SmoothMethod::GradientAnisotropic, "gradient"},
                    {SmoothMethod::PeronaMalik, "perona-malik"}},
                   "edge-preserving smoothing filter"),
            integer("iterations", iterations, 0, 100, "", "diffusion iterations"),
            real("conductance", conductance, 0.05, 20.0, "", "diffusion conductance; lower keeps more edges"),
            real("time_step_rel", time_step_rel, 0.01, 1.0, "",
                 "time step as a fraction of the stable maximum spacing/2^(dim+1)")};
  }
};

struct PreprocessOptions {
  CropOptions crop;
  ResampleOptions resample;
  SmoothOptions smooth;
};

}  // namespace psm
