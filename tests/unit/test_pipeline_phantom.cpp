// The whole pipeline (`psmesh run`) on the bundled phantom, checked by modules independent of the stages that
// produced the files: the assembled liver surface read back from its PLY and validated (closed, manifold, genus 0,
// outward, no self-intersection: CGAL via the validation module and the tests' own CGAL oracle), close to the
// segment stage's partial meshes, and the tet mesh read back from its Gmsh file with the tet quality module (no
// inverted element, volume equal to the surface's).
#include <cmath>
#include <catch2/catch.hpp>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "export/ply.h"
#include "export/volume_mesh_io.h"
#include "stages/segment/rasterize.h"
#include "stages/validate/surface_distance.h"
#include "stages/validate/surface_validation.h"
#include "stages/validate/tet_quality.h"
#include "support/cgal_oracle.h"
#include "support/test_support.h"

using namespace psm;
namespace fs = std::filesystem;

TEST_CASE("psmesh run on the phantom: watertight liver surface and a valid tet mesh", "[pipeline][stage][e2e]") {
  const fs::path dir = test::fresh_dir("pipeline_phantom");
  REQUIRE(test::run_cli({"phantom", "-o", (dir / "sample").string(), "--progress", "none"}).exit_code == 0);
  const fs::path out = dir / "out";
  const auto r = test::run_cli({"run", (dir / "sample" / "phantom.nii.gz").string(), "--seeds",
                                (dir / "sample" / "liver_seeds.mrk.json").string(), "-o", out.string(),
                                "--progress", "none"});
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  const auto report = nlohmann::json::parse(test::read_file(out / "report.json"));
  REQUIRE(report.at("stages").size() == 6);
  const auto& organ = report.at("stages")[3].at("metrics").at("organs")[0];
  WARN("phantom liver surface: path " << organ.at("path") << ", " << organ.at("triangles") << " triangles, "
                                      << organ.at("volume_ml") << " mL vs partial meshes "
                                      << organ.at("partial_meshes_volume_ml") << " mL + contact gap "
                                      << organ.at("contact_gap").at("volume_ml") << " mL ("
                                      << organ.at("volume_vs_parts_and_gap_pct") << " %), distance to them max "
                                      << organ.at("distance_to_partial_meshes_mm").at("max") << " mm, from them max "
                                      << organ.at("distance_from_partial_meshes_max_mm") << " mm, seam / rest "
                                      << "dihedral p95 " << organ.at("seam_dihedral_deg").at("seam_p95") << " / "
                                      << organ.at("seam_dihedral_deg").at("rest_p95") << " deg");
  // The four spheres stitch (facing arcs 4.3 mm apart, bands untangled where they cross the meshes beside them) and,
  // the partial meshes keeping slivers, the stitched surface is meshed again through its own mask.
  INFO(organ.at("fallback_reason").get<std::string>());
  CHECK(organ.at("path") == "stitch");
  CHECK(organ.at("stitch_resurfaced") == true);
  CHECK(std::abs(organ.at("volume_vs_parts_and_gap_pct").get<double>()) < 1.0);
  CHECK(organ.at("seam_dihedral_deg").at("seam_p95").get<double>() <=
        organ.at("seam_dihedral_deg").at("rest_p95").get<double>());
  CHECK(organ.at("validation").at("min_angle_deg").get<double>() >= 20.0);

  // The surface, read back: a valid organ surface by the validation module and by CGAL directly.
  const PlyMesh ply = read_ply(out / "liver_surface.ply");
  const SurfaceValidationReport v = validate_surface(ply.mesh);
  INFO(nlohmann::json(v.problems()).dump());
  CHECK(v.valid_organ_surface());
  CHECK(v.genus == 0);
  CHECK(v.components == 1);
  CHECK_FALSE(test::cgal_self_intersects(ply.mesh.vertices_lps_mm, ply.mesh.triangles));
  // Close to the segment stage's meshes: within 3 work voxels (0.9 mm) everywhere, a third of a voxel on average.
  std::vector<SurfaceMesh> parts;
  for (int k = 0; k < 4; ++k) parts.push_back(read_ply(out / "segment" / ("liver_" + std::to_string(k) + ".ply")).mesh);
  const SurfaceDistance d = surface_distance(ply.mesh, parts, 0.5);
  CHECK(d.max_mm < 2.7);
  CHECK(d.mean_mm < 0.3);
  const double surface_ml = enclosed_volume_mm3(ply.mesh) / 1000.0;
  double parts_ml = 0.0;
  for (const SurfaceMesh& p : parts) parts_ml += enclosed_volume_mm3(p) / 1000.0;
  CHECK(surface_ml > parts_ml);            // the seams between the meshes are filled
  CHECK(surface_ml < 1.08 * parts_ml);
  // Four touching spheres: their static vertices stop short of each other, a gap the surface has to enclose.
  const double gap_ml = organ.at("contact_gap").at("volume_ml").get<double>();
  CHECK(gap_ml > 0.0);
  CHECK(gap_ml < surface_ml - parts_ml);

  // The tet mesh, read back from Gmsh 2.2: no inverted or flat element, radius-edge within 2, volume = surface's.
  const TetMesh tets = read_msh22(out / "tet" / "liver.msh");
  const TetQualityReport q = tet_quality_report(tets);
  WARN("phantom liver tets: " << q.tet_count << ", min dihedral " << q.min_dihedral_deg.min << " deg, max radius-edge "
                              << q.radius_edge_ratio.max);
  CHECK(q.tet_count > 10000);
  CHECK(q.inverted_count == 0);
  CHECK(q.zero_volume_count == 0);
  CHECK(q.radius_edge_ratio.max <= 2.0);
  CHECK(q.total_volume_mm3 / 1000.0 == Approx(surface_ml).epsilon(0.005));
  const BoundaryConformity b = check_boundary(tets, {ply.mesh}, 1e-4);
  CHECK(b.conforming);
}

TEST_CASE("psmesh run on the phantom with liver and kidney: two valid surfaces, tet meshes that never fail",
          "[pipeline][stage][e2e]") {
  const fs::path dir = test::fresh_dir("pipeline_phantom_two");
  REQUIRE(test::run_cli({"phantom", "-o", (dir / "sample").string(), "--progress", "none"}).exit_code == 0);
  const fs::path out = dir / "out";
  const auto r = test::run_cli({"run", (dir / "sample" / "phantom.nii.gz").string(), "--seeds",
                                (dir / "sample" / "liver_seeds.mrk.json").string(),
                                (dir / "sample" / "kidney_right_seeds.mrk.json").string(), "-o", out.string(),
                                "--progress", "none"});
  INFO(r.err);
  REQUIRE(r.exit_code == 0);
  const auto report = nlohmann::json::parse(test::read_file(out / "report.json"));
  // Where the organs meet, vertices pinned against the other organ are not seams of their own organ: each organ's
  // contact gap is that of its own meshes (2026-12-25: largest 4.0 mm liver, 3.7 mm kidney; before, counting the
  // pins against the other organ, 33.0 and 47.9 mm, and the kidney's surface 23.8 % below its parts plus that gap).
  for (const auto& organ : report.at("stages")[3].at("metrics").at("organs")) {
    INFO(organ.at("organ") << ": " << organ.at("contact_gap").dump() << ", path " << organ.at("path") << ", "
                           << organ.at("volume_vs_parts_and_gap_pct") << " % against parts + gap");
    CHECK(organ.at("contact_gap").at("max_mm").get<double>() < 8.0);
    CHECK(std::abs(organ.at("volume_vs_parts_and_gap_pct").get<double>()) < 5.0);
  }
  const auto& tet = report.at("stages")[4].at("metrics");
  // The organs' surfaces are assembled one organ at a time and may cross (the mask fallback grows each on its own):
  // then the stage meshes them separately and says so; otherwise one conforming mesh holds both regions.
  const bool separate = tet.at("multi_organ") == "separate";
  if (separate) CHECK_THAT(report.at("warnings").dump(), Catch::Contains("cross, so each organ gets its own tet mesh"));
  for (const std::string organ : {"liver", "kidney_right"}) {
    const PlyMesh ply = read_ply(out / (organ + "_surface.ply"));
    const SurfaceValidationReport v = validate_surface(ply.mesh);
    INFO(organ << ": " << nlohmann::json(v.problems()).dump());
    CHECK(v.valid_organ_surface());
    if (separate) {
      const TetMesh tets = read_msh22(out / "tet" / (organ + ".msh"));
      const TetQualityReport q = tet_quality_report(tets);
      CHECK(q.inverted_count == 0);
      CHECK(q.total_volume_mm3 == Approx(enclosed_volume_mm3(ply.mesh)).epsilon(0.005));
    }
  }
  if (!separate) CHECK(fs::exists(out / "tet" / "organs.msh"));
}
