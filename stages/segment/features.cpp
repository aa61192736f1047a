// Feature predicates (METHOD.md §2): fitting from the seed spheres, EM for the GMM, evaluation at continuous points.
#include "stages/segment/features.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <sstream>

#include "pipeline/errors.h"

namespace psm {
namespace {

//! Calls fn(i, j, k) for every voxel whose centre is within radius_mm of centre_lps. The direction is orthonormal, so
//! the ball is an axis-aligned ellipsoid in index space with semi-axes radius / spacing. A voxel centre on the sphere
//! itself counts, with a hair of 1e-4 of the finest spacing and at least 1e-4 mm: a seed on a voxel centre with a
//! radius of whole voxels has centres exactly on it, and the float32 geometry of a NIfTI header moves the seed by
//! half a float32 step of its coordinates (1e-5 mm on the phantom, 3e-5 mm 1 m from the scanner's origin), one way in
//! an exam stored as LPS and the other way in the same exam stored as RAS. Without the hair the two took different
//! voxels and their feature windows differed. (Hairs of 1e-3 voxel here and in roi.cpp changed three of the five
//! real livers, Dice by up to 0.003: keep it small.)
template <class Fn>
void for_each_voxel_in_ball(const Grid& g, const Vec3& centre_lps, double radius_mm, Fn&& fn) {
  const Vec3 c = g.lps_to_index(centre_lps);
  const double reach_mm = radius_mm + std::max(1e-4 * g.min_spacing_mm(), 1e-4);
  Index3 lo{}, hi{};
  for (int a = 0; a < 3; ++a) {
    const double h = reach_mm / g.spacing_mm[a];
    lo[a] = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil(c[a] - h)));
    hi[a] = std::min<std::int64_t>(g.size[a] - 1, static_cast<std::int64_t>(std::floor(c[a] + h)));
  }
  const double r2 = reach_mm * reach_mm;
  for (std::int64_t k = lo[2]; k <= hi[2]; ++k)
    for (std::int64_t j = lo[1]; j <= hi[1]; ++j)
      for (std::int64_t i = lo[0]; i <= hi[0]; ++i) {
        const double dx = (i - c[0]) * g.spacing_mm[0], dy = (j - c[1]) * g.spacing_mm[1],
                     dz = (k - c[2]) * g.spacing_mm[2];
        if (dx * dx + dy * dy + dz * dz <= r2) fn(i, j, k);
      }
}

//! Percentile (0-100) of sorted values, linear interpolation between order statistics.
double percentile_sorted(const std::vector<double>& sorted, double pct) {
  if (sorted.size() == 1) return sorted[0];
  const double pos = pct / 100.0 * static_cast<double>(sorted.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, sorted.size() - 1);
  return sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - static_cast<double>(lo));
}

struct LogComponent {
  double log_norm;  //!< log weight - 0.5 log(2 pi var)
  double inv_var;
  double mean;
};

std::vector<LogComponent> log_components(const std::vector<GmmComponent>& comps) {
  std::vector<LogComponent> out;
  out.reserve(comps.size());
  for (const auto& c : comps)
    out.push_back({(c.weight > 0 ? std::log(c.weight) : -1e300) - 0.5 * std::log(2.0 * std::numbers::pi * c.variance),
                   1.0 / c.variance, c.mean});
  return out;
}

//! Per-component log(weight * density) at x into lp; returns log-sum-exp.
double log_terms(const std::vector<LogComponent>& lc, double x, double* lp) {
  double m = -std::numeric_limits<double>::infinity();
  for (std::size_t c = 0; c < lc.size(); ++c) {
    const double d = x - lc[c].mean;
    lp[c] = lc[c].log_norm - 0.5 * d * d * lc[c].inv_var;
    m = std::max(m, lp[c]);
  }
  double s = 0.0;
  for (std::size_t c = 0; c < lc.size(); ++c) s += std::exp(lp[c] - m);
  return m + std::log(s);
}

constexpr std::size_t kMaxComponents = 16;

double gradient_magnitude_index(const Volume& v, const Vec3& ijk) {
  double g2 = 0.0;
  for (int a = 0; a < 3; ++a) {
    Vec3 p = ijk, m = ijk;
    p[a] += 1.0;
    m[a] -= 1.0;
    const double d = (static_cast<double>(sample_trilinear(v, p)) - sample_trilinear(v, m)) / (2.0 * v.grid.spacing_mm[a]);
    g2 += d * d;
  }
  return std::sqrt(g2);
}

bool kind_fires(const FeatureModel& model, const Volume& v, const Vec3& ijk, FeatureKind kind, double value) {
  switch (kind) {
    case FeatureKind::Window: return !model.window.contains(value);
    case FeatureKind::Percentile: return !model.percentile.contains(value);
    case FeatureKind::Gradient: return gradient_magnitude_index(v, ijk) > model.gradient_threshold_per_mm;
    case FeatureKind::Gmm: return gmm_organ_posterior(model, value) < model.gmm_posterior_min;
  }
  return false;
}

}  // namespace

const char* feature_kind_name(FeatureKind kind) {
  switch (kind) {
    case FeatureKind::Window: return "window";
    case FeatureKind::Percentile: return "percentile";
    case FeatureKind::Gradient: return "gradient";
    case FeatureKind::Gmm: return "gmm";
  }
  return "?";
}

GmmFit fit_gmm(const std::vector<double>& samples, int k, const FeatureOptions& options) {
  if (samples.empty()) throw InvalidInput("fit_gmm: no samples");
  if (k < 1 || static_cast<std::size_t>(k) > kMaxComponents)
    throw InvalidInput("fit_gmm: component count " + std::to_string(k) + " outside [1, 16]");
  const std::size_t n = samples.size();
  const auto K = static_cast<std::size_t>(k);
  std::vector<double> sorted = samples;
  std::sort(sorted.begin(), sorted.end());

  double mean_all = 0.0;
  for (double x : samples) mean_all += x;
  mean_all /= static_cast<double>(n);
  double var_all = 0.0;
  for (double x : samples) var_all += (x - mean_all) * (x - mean_all);
  var_all /= static_cast<double>(n);
  // Relative only, so that a * I + b fits the mixture of I (all samples equal: any positive floor does).
  const double var_floor = var_all > 0.0 ? options.gmm_variance_floor_rel * var_all : 1.0;

  // Deterministic initialisation: component c takes the c-th quantile slab of the sorted samples.
  GmmFit fit;
  fit.sample_count = n;
  fit.components.resize(K);
  for (std::size_t c = 0; c < K; ++c) {
    const std::size_t a = c * n / K, b = std::max(a + 1, (c + 1) * n / K);
    double m = 0.0;
    for (std::size_t i = a; i < b; ++i) m += sorted[i];
    m /= static_cast<double>(b - a);
    double s = 0.0;
    for (std::size_t i = a; i < b; ++i) s += (sorted[i] - m) * (sorted[i] - m);
    fit.components[c] = {1.0 / static_cast<double>(K), m, std::max(var_floor, s / static_cast<double>(b - a))};
  }

  double lp[kMaxComponents];
  double prev_mean_ll = -std::numeric_limits<double>::infinity();
  for (int it = 0; it < options.gmm_max_iterations; ++it) {
    const auto lc = log_components(fit.components);
    std::vector<double> N(K, 0.0), S(K, 0.0), SS(K, 0.0);
    double ll = 0.0;
    for (double x : samples) {
      const double lse = log_terms(lc, x, lp);
      ll += lse;
      const double xs = x - mean_all;  // shifted to reduce cancellation in SS
      for (std::size_t c = 0; c < K; ++c) {
        const double r = std::exp(lp[c] - lse);
        N[c] += r;
        S[c] += r * xs;
        SS[c] += r * xs * xs;
      }
    }
    fit.iterations = it + 1;
    fit.log_likelihood = ll;
    for (std::size_t c = 0; c < K; ++c) {
      if (N[c] < 1e-9) {  // starved component: keep its place, tiny weight
        fit.components[c].weight = 1e-12;
        continue;
      }
      const double m = S[c] / N[c];
      fit.components[c] = {N[c] / static_cast<double>(n), m + mean_all, std::max(var_floor, SS[c] / N[c] - m * m)};
    }
    const double mean_ll = ll / static_cast<double>(n);
    if (mean_ll - prev_mean_ll < options.gmm_tolerance) {
      fit.converged = true;
      break;
    }
    prev_mean_ll = mean_ll;
  }
  // Log-likelihood of the final parameters.
  const auto lc = log_components(fit.components);
  double ll = 0.0;
  for (double x : samples) ll += log_terms(lc, x, lp);
  fit.log_likelihood = ll;
  std::stable_sort(fit.components.begin(), fit.components.end(),
                   [](const GmmComponent& a, const GmmComponent& b) { return a.mean < b.mean; });
  return fit;
}

FeatureModel fit_feature_model(const Volume& volume, const std::vector<Vec3>& seed_centres_lps,
                               double sphere_radius_mm, const FeatureOptions& options) {
  if (volume.empty()) throw InvalidInput("fit_feature_model: empty volume");
  if (seed_centres_lps.empty()) throw InvalidInput("fit_feature_model: no seed centres");
  if (!(sphere_radius_mm > 0.0) || !std::isfinite(sphere_radius_mm))
    throw InvalidInput("fit_feature_model: sphere radius " + std::to_string(sphere_radius_mm) + " mm (must be > 0)");
  if (!(options.window || options.percentile || options.gradient || options.gmm))
    throw ConfigError("fit_feature_model: no feature predicate enabled (window, percentile, gradient, gmm all off)");
  if (!(options.percentile_lo < options.percentile_hi))
    throw ConfigError("fit_feature_model: percentile_lo " + std::to_string(options.percentile_lo) +
                      " >= percentile_hi " + std::to_string(options.percentile_hi));

  FeatureModel model;
  model.combine = options.combine;
  model.sphere_radius_mm = sphere_radius_mm;
  if (options.window) model.kinds.push_back(FeatureKind::Window);
  if (options.percentile) model.kinds.push_back(FeatureKind::Percentile);
  if (options.gradient) model.kinds.push_back(FeatureKind::Gradient);
  if (options.gmm) model.kinds.push_back(FeatureKind::Gmm);

  const Grid& g = volume.grid;
  std::vector<double> pooled;
  std::vector<std::vector<std::size_t>> sphere_voxels;  // linear indices, for the GMM organ share
  model.window = {std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
  for (const Vec3& c : seed_centres_lps) {
    if (!all_finite(c) || !g.contains_index(g.lps_to_index(c))) {
      std::ostringstream s;
      s << "fit_feature_model: seed (" << c[0] << ", " << c[1] << ", " << c[2] << ") mm LPS is outside the volume";
      throw InvalidSeeds(s.str());
    }
    SeedSphereStats st;
    st.centre_lps = c;
    st.min = std::numeric_limits<double>::infinity();
    st.max = -st.min;
    double sum = 0.0, sum2 = 0.0;
    std::vector<std::size_t> lin;
    for_each_voxel_in_ball(g, c, sphere_radius_mm, [&](std::int64_t i, std::int64_t j, std::int64_t k) {
      const double v = volume.at(i, j, k);
      st.min = std::min(st.min, v);
      st.max = std::max(st.max, v);
      sum += v;
      sum2 += v * v;
      pooled.push_back(v);
      lin.push_back(volume.linear(i, j, k));
    });
    st.voxel_count = lin.size();
    if (st.voxel_count == 0) {
      std::ostringstream s;
      s << "fit_feature_model: the sphere of radius " << sphere_radius_mm << " mm around seed (" << c[0] << ", "
        << c[1] << ", " << c[2] << ") holds no voxel centre";
      throw InvalidSeeds(s.str());
    }
    st.mean = sum / static_cast<double>(st.voxel_count);
    st.stddev = std::sqrt(std::max(0.0, sum2 / static_cast<double>(st.voxel_count) - st.mean * st.mean));
    model.window.lo = std::min(model.window.lo, st.min);
    model.window.hi = std::max(model.window.hi, st.max);
    model.seeds.push_back(st);
    sphere_voxels.push_back(std::move(lin));
  }

  std::vector<double> sorted = pooled;
  std::sort(sorted.begin(), sorted.end());
  const double p_lo = percentile_sorted(sorted, options.percentile_lo);
  const double p_hi = percentile_sorted(sorted, options.percentile_hi);
  model.in_sphere_spread = p_hi - p_lo;
  model.organ_sigma = (percentile_sorted(sorted, 75.0) - percentile_sorted(sorted, 25.0)) / 1.349;
  const double margin = options.percentile_margin_rel * model.in_sphere_spread;
  model.percentile = {p_lo - margin, p_hi + margin};
  model.gradient_threshold_per_mm =
      std::max(options.gradient_threshold_rel * model.in_sphere_spread, options.gradient_floor_per_mm);

  if (options.gmm) {
    // Samples: voxels within gmm_neighbourhood_rel * radius of any seed, each voxel once.
    const double R = options.gmm_neighbourhood_rel * sphere_radius_mm;
    std::vector<std::uint8_t> taken(static_cast<std::size_t>(g.voxel_count()), 0);
    std::vector<std::size_t> lin;
    for (const Vec3& c : seed_centres_lps)
      for_each_voxel_in_ball(g, c, R, [&](std::int64_t i, std::int64_t j, std::int64_t k) {
        const std::size_t l = volume.linear(i, j, k);
        if (!taken[l]) {
          taken[l] = 1;
          lin.push_back(l);
        }
      });
    std::sort(lin.begin(), lin.end());  // volume order, independent of the seed order
    const auto cap = static_cast<std::size_t>(options.gmm_max_samples);
    std::vector<double> samples;
    const std::size_t m = std::min(cap, lin.size());
    samples.reserve(m);
    for (std::size_t s = 0; s < m; ++s) samples.push_back(volume.voxels[lin[s * lin.size() / m]]);
    model.gmm = fit_gmm(samples, options.gmm_components, options);
    model.gmm_posterior_min = options.gmm_posterior_min;

    // Organ class: the component holding the largest share of the in-sphere responsibilities, plus any other
    // component whose share reaches gmm_organ_share_min.
    const std::size_t K = model.gmm.components.size();
    const auto lc = log_components(model.gmm.components);
    std::vector<double> share(K, 0.0);
    double lp[kMaxComponents];
    for (double x : pooled) {
      const double lse = log_terms(lc, x, lp);
      for (std::size_t c = 0; c < K; ++c) share[c] += std::exp(lp[c] - lse);
    }
    for (double& s : share) s /= static_cast<double>(pooled.size());
    const auto dominant = static_cast<int>(std::max_element(share.begin(), share.end()) - share.begin());
    for (std::size_t c = 0; c < K; ++c)
      if (static_cast<int>(c) == dominant || share[c] >= options.gmm_organ_share_min)
        model.gmm_organ.push_back(static_cast<int>(c));
    model.gmm_organ_share = share;
  }
  return model;
}

double gmm_organ_posterior(const FeatureModel& model, double intensity) {
  const auto& comps = model.gmm.components;
  if (comps.empty() || model.gmm_organ.empty()) return 1.0;
  // No allocation: this runs for every ray sample.
  double lp[kMaxComponents];
  double m = -std::numeric_limits<double>::infinity();
  for (std::size_t c = 0; c < comps.size(); ++c) {
    const double d = intensity - comps[c].mean;
    lp[c] = std::log(comps[c].weight) - 0.5 * std::log(2.0 * std::numbers::pi * comps[c].variance) -
            0.5 * d * d / comps[c].variance;
    m = std::max(m, lp[c]);
  }
  double total = 0.0, organ = 0.0;
  for (std::size_t c = 0; c < comps.size(); ++c) total += std::exp(lp[c] - m);
  for (int c : model.gmm_organ) organ += std::exp(lp[c] - m);
  return std::min(1.0, organ / total);
}

std::uint8_t feature_votes_index(const FeatureModel& model, const Volume& volume, const Vec3& ijk) {
  std::uint8_t bits = 0;
  const bool inside = volume.grid.contains_index(ijk);
  const double value = inside ? sample_trilinear(volume, ijk) : 0.0;
  for (FeatureKind k : model.kinds)
    if (!inside || kind_fires(model, volume, ijk, k, value)) bits |= static_cast<std::uint8_t>(k);
  return bits;
}

bool is_feature_index(const FeatureModel& model, const Volume& volume, const Vec3& ijk) {
  if (!volume.grid.contains_index(ijk)) return true;
  const double value = sample_trilinear(volume, ijk);
  const bool any = model.combine == FeatureCombine::Any;
  for (FeatureKind k : model.kinds) {  // short-circuit: Any stops at the first hit, All at the first miss
    const bool f = kind_fires(model, volume, ijk, k, value);
    if (any && f) return true;
    if (!any && !f) return false;
  }
  return !any && !model.kinds.empty();
}

bool is_feature(const FeatureModel& model, const Volume& volume, const Vec3& lps) {
  return is_feature_index(model, volume, volume.grid.lps_to_index(lps));
}

std::vector<std::uint8_t> classify_points(const FeatureModel& model, const Volume& volume,
                                          const std::vector<Vec3>& points_lps) {
  std::vector<std::uint8_t> out(points_lps.size());
  for (std::size_t i = 0; i < points_lps.size(); ++i) out[i] = is_feature(model, volume, points_lps[i]) ? 1 : 0;
  return out;
}

IntensityWindow organ_intensity_range(const FeatureModel& model) {
  const auto has = [&](FeatureKind k) { return std::find(model.kinds.begin(), model.kinds.end(), k) != model.kinds.end(); };
  if (has(FeatureKind::Percentile)) return model.percentile;
  if (has(FeatureKind::Window)) return model.window;
  IntensityWindow w{std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
  for (const SeedSphereStats& s : model.seeds) w.lo = std::min(w.lo, s.min), w.hi = std::max(w.hi, s.max);
  return w;
}

double organ_reference_intensity(const FeatureModel& model) {
  double sum = 0.0, count = 0.0;
  for (const SeedSphereStats& s : model.seeds) {
    sum += s.mean * static_cast<double>(s.voxel_count);
    count += static_cast<double>(s.voxel_count);
  }
  return count > 0.0 ? sum / count : 0.0;
}

std::string describe(const FeatureModel& model) {
  std::ostringstream s;
  const char* op = model.combine == FeatureCombine::Any ? " OR " : " AND ";
  for (std::size_t i = 0; i < model.kinds.size(); ++i) {
    if (i) s << op;
    switch (model.kinds[i]) {
      case FeatureKind::Window: s << "window[" << model.window.lo << ", " << model.window.hi << "]"; break;
      case FeatureKind::Percentile: s << "percentile[" << model.percentile.lo << ", " << model.percentile.hi << "]"; break;
      case FeatureKind::Gradient: s << "gradient>" << model.gradient_threshold_per_mm << "/mm"; break;
      case FeatureKind::Gmm:
        s << "gmm(k=" << model.gmm.components.size() << ", organ={";
        for (std::size_t c = 0; c < model.gmm_organ.size(); ++c) s << (c ? "," : "") << model.gmm_organ[c];
        s << "}, posterior<" << model.gmm_posterior_min << ")";
        break;
    }
  }
  s << " (outside the volume = feature)";
  return s.str();
}

nlohmann::json to_json(const FeatureModel& model) {
  nlohmann::json j;
  j["summary"] = describe(model);
  j["combine"] = model.combine == FeatureCombine::Any ? "any" : "all";
  j["kinds"] = nlohmann::json::array();
  for (FeatureKind k : model.kinds) j["kinds"].push_back(feature_kind_name(k));
  j["sphere_radius_mm"] = model.sphere_radius_mm;
  j["window"] = {model.window.lo, model.window.hi};
  j["percentile_window"] = {model.percentile.lo, model.percentile.hi};
  j["in_sphere_spread"] = model.in_sphere_spread;
  j["organ_sigma"] = model.organ_sigma;
  j["step_noise"] = model.step_noise;
  j["gradient_threshold_per_mm"] = model.gradient_threshold_per_mm;
  j["seeds"] = nlohmann::json::array();
  for (const auto& s : model.seeds)
    j["seeds"].push_back({{"centre_lps", s.centre_lps}, {"voxels", s.voxel_count}, {"min", s.min}, {"max", s.max},
                          {"mean", s.mean}, {"stddev", s.stddev}});
  if (!model.gmm.components.empty()) {
    nlohmann::json g;
    g["log_likelihood"] = model.gmm.log_likelihood;
    g["iterations"] = model.gmm.iterations;
    g["converged"] = model.gmm.converged;
    g["samples"] = model.gmm.sample_count;
    g["organ_components"] = model.gmm_organ;
    g["posterior_min"] = model.gmm_posterior_min;
    g["components"] = nlohmann::json::array();
    for (std::size_t c = 0; c < model.gmm.components.size(); ++c) {
      const auto& comp = model.gmm.components[c];
      g["components"].push_back({{"weight", comp.weight}, {"mean", comp.mean}, {"variance", comp.variance},
                                 {"organ_share", model.gmm_organ_share[c]}});
    }
    j["gmm"] = g;
  }
  return j;
}

}  // namespace psm
