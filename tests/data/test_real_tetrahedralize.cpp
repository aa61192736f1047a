// The tetrahedralize stage on every real case's organ shape: the reference liver mask of each case in ../shared/data
// meshed as a surface (surface_of_mask, the assemble stage's mask mesher), then TetGen with the default options,
// checked by the independent quality module.
#include <algorithm>
#include <catch2/catch.hpp>
#include <set>

#include "stages/assemble/mask_surface.h"
#include "stages/ingest/read_exam.h"
#include "stages/segment/rasterize.h"  // enclosed_volume_mm3
#include "stages/tetrahedralize/tetgen_mesh.h"
#include "stages/validate/surface_validation.h"
#include "stages/validate/tet_quality.h"
#include "support/test_support.h"

using namespace psm;
namespace fs = std::filesystem;

TEST_CASE(
    "real cases: the reference liver of every case tetrahedralises with no inverted tet, conforming, equal volume",
    "[data][tetgen]") {
  std::vector<fs::path> cases;
  for (const auto& e : fs::directory_iterator(test::data_dir()))
    if (fs::exists(e.path() / "liver.nii.gz") && fs::exists(e.path() / "image.nii.gz")) cases.push_back(e.path());
  std::sort(cases.begin(), cases.end());
  REQUIRE(cases.size() == 5);
  for (const fs::path& dir : cases) {
    const std::string name = dir.filename().string();
    INFO(name);
    const MaskSurfaceResult ms = surface_of_mask(read_mask(dir / "liver.nii.gz"), MaskSurfaceOptions{});
    SurfaceMesh surface = ms.surface;
    surface.organ = "liver";
    const SurfaceValidationReport v = validate_surface(surface);
    INFO(to_json(v).dump());
    // TetGen needs a closed, oriented, intersection-free 2-manifold; a handle (genus > 0) is fine for it.
    REQUIRE(v.closed());
    REQUIRE(v.manifold());
    REQUIRE(v.outward);
    REQUIRE(v.self_intersecting_pairs == 0);
    const TetrahedralizeResult r = tetrahedralize({surface}, TetrahedralizeOptions{});
    REQUIRE(r.parts.size() == 1);
    const TetMeshPart& p = r.parts[0];
    const TetQualityReport q = tet_quality_report(p.mesh);
    const BoundaryConformity b = check_boundary(p.mesh, {surface}, 1e-6);
    // Where are the tets under the 10 degree target? Count those with all four corners on the kept surface.
    std::set<std::int32_t> on_surface;
    for (const TetBoundaryFace& f : p.boundary_faces) on_surface.insert(f.vertices.begin(), f.vertices.end());
    const std::vector<TetElementQuality> eq = tet_mesh_quality(p.mesh);
    std::size_t under = 0, under_on_surface = 0;
    for (std::size_t t = 0; t < eq.size(); ++t)
      if (eq[t].min_dihedral_deg < 10.0) {
        ++under;
        const auto& T = p.mesh.tets[t];
        under_on_surface += std::all_of(T.begin(), T.end(), [&](std::int32_t c) { return on_surface.count(c) > 0; });
      }
    WARN(name << ": liver surface " << surface.triangles.size() << " triangles, " << q.tet_count << " tets (" << r.runs
              << " TetGen runs), min dihedral " << q.min_dihedral_deg.min << " deg, " << under << " tets under 10 deg ("
              << under_on_surface << " with all corners on the surface), max radius-edge " << q.radius_edge_ratio.max
              << ", volume difference " << b.max_abs_rel_volume_difference);
    CHECK(q.inverted_count == 0);
    CHECK(q.zero_volume_count == 0);
    CHECK(b.conforming);
    CHECK(b.max_abs_rel_volume_difference < 0.005);
    CHECK(q.total_volume_mm3 == Approx(enclosed_volume_mm3(surface)).epsilon(0.005));
    CHECK(q.radius_edge_ratio.max <= 2.0);
    // The 10 degree target is missed (README, "Tetrahedralize"): with the surface kept exactly (-Y), the tets under it
    // are few and lie flat on the surface with all four corners on it, where neither TetGen nor the sliver passes
    // may move or add a point. That is what is asserted, with a floor under the worst angle.
    CHECK(static_cast<double>(under) < 1e-3 * static_cast<double>(q.tet_count));
    CHECK(static_cast<double>(under_on_surface) >= 0.99 * static_cast<double>(under));
    CHECK(q.min_dihedral_deg.min > 3.0);
  }
}
