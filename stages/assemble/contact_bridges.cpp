// Contact bridges for the mask fallback's seam fill; see contact_bridges.h.
#include "stages/assemble/contact_bridges.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "pipeline/errors.h"
#include "stages/assemble/contact_gap.h"

namespace psm {
namespace {

double signed_volume6(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  return dot(cross(b - a, c - a), d - a);
}

//! p inside tetrahedron (a, b, c, d) or on its boundary (within a relative tolerance); false for a flat one.
bool in_tet(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  const double v = signed_volume6(a, b, c, d);
  if (!(std::abs(v) > 0.0)) return false;
  const double tol = -1e-12 * std::abs(v);
  const double s = v > 0 ? 1.0 : -1.0;
  return s * signed_volume6(p, b, c, d) >= tol && s * signed_volume6(a, p, c, d) >= tol &&
         s * signed_volume6(a, b, p, d) >= tol && s * signed_volume6(a, b, c, p) >= tol;
}

}  // namespace

ContactBridgeResult add_contact_bridges(Mask& mask, const std::vector<PartialMesh>& meshes,
                                        const ContactBridgeOptions& options) {
  if (!(options.max_length_mm > 0.0) || !std::isfinite(options.max_length_mm))
    throw InvalidInput("add_contact_bridges: max_length_mm must be finite and > 0, got " +
                       std::to_string(options.max_length_mm));
  const Grid& g = mask.grid;
  if (mask.voxels.size() != static_cast<std::size_t>(g.voxel_count()))
    throw InvalidInput("add_contact_bridges: the mask's voxels do not fit its grid");
  const std::vector<std::vector<ClosestOnOther>> closest = closest_on_other_meshes(meshes);
  const double half_voxel = 0.5 * std::max({g.spacing_mm[0], g.spacing_mm[1], g.spacing_mm[2]});
  ContactBridgeResult r;
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    const PartialMesh& p = meshes[m];
    for (const Triangle& t : p.triangles) {
      if (!p.is_static[static_cast<std::size_t>(t[0])] || !p.is_static[static_cast<std::size_t>(t[1])] ||
          !p.is_static[static_cast<std::size_t>(t[2])])
        continue;
      std::array<Vec3, 6> c;  // the face's corners lengthened back, then their closest points lengthened on
      bool ok = true;
      for (int k = 0; k < 3; ++k) {
        const Vec3& s = p.vertices_lps_mm[static_cast<std::size_t>(t[k])];
        const ClosestOnOther& q = closest[m][static_cast<std::size_t>(t[k])];
        if (q.distance_mm < 0.0 || q.distance_mm > options.max_length_mm) {
          ok = false;
          break;
        }
        // Along the bridge when it has a length, else along the face normal (a touching contact).
        Vec3 dir = q.point_lps_mm - s;
        double len = norm(dir);
        if (!(len > 1e-9)) {
          const Vec3& a = p.vertices_lps_mm[static_cast<std::size_t>(t[0])];
          dir = cross(p.vertices_lps_mm[static_cast<std::size_t>(t[1])] - a,
                      p.vertices_lps_mm[static_cast<std::size_t>(t[2])] - a);
          len = norm(dir);
          if (!(len > 0.0)) {
            ok = false;
            break;
          }
        }
        const Vec3 u = (1.0 / len) * dir;
        c[static_cast<std::size_t>(k)] = s - half_voxel * u;
        c[static_cast<std::size_t>(k) + 3] = q.point_lps_mm + half_voxel * u;
      }
      if (!ok) {
        ++r.too_long;
        continue;
      }
      ++r.bridged_faces;
      // The prism (a, b, c; a', b', c') as three tetrahedra.
      const std::array<std::array<int, 4>, 3> tets{{{0, 1, 2, 3}, {1, 2, 3, 4}, {2, 3, 4, 5}}};
      Vec3 lo = g.lps_to_index(c[0]), hi = lo;
      for (const Vec3& x : c) {
        const Vec3 ijk = g.lps_to_index(x);
        for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], ijk[a]), hi[a] = std::max(hi[a], ijk[a]);
      }
      std::array<std::int64_t, 3> i0{}, i1{};
      for (int a = 0; a < 3; ++a) {
        i0[a] = std::clamp<std::int64_t>(static_cast<std::int64_t>(std::floor(lo[a])), 0, g.size[a] - 1);
        i1[a] = std::clamp<std::int64_t>(static_cast<std::int64_t>(std::ceil(hi[a])), 0, g.size[a] - 1);
      }
      for (std::int64_t k = i0[2]; k <= i1[2]; ++k)
        for (std::int64_t j = i0[1]; j <= i1[1]; ++j)
          for (std::int64_t i = i0[0]; i <= i1[0]; ++i) {
            auto& voxel = mask.voxels[static_cast<std::size_t>(i + g.size[0] * (j + g.size[1] * k))];
            if (voxel) continue;
            const Vec3 x = g.index_to_lps({static_cast<double>(i), static_cast<double>(j), static_cast<double>(k)});
            for (const auto& tt : tets)
              if (in_tet(x, c[static_cast<std::size_t>(tt[0])], c[static_cast<std::size_t>(tt[1])],
                         c[static_cast<std::size_t>(tt[2])], c[static_cast<std::size_t>(tt[3])])) {
                voxel = 1;
                ++r.added_voxels;
                break;
              }
          }
    }
  }
  return r;
}

}  // namespace psm
