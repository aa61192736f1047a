// TetGen 1.5 wrapper (see tetgen_mesh.h). The only translation unit that includes tetgen.h.
//
// Switch string built from TetrahedralizeOptions (tetgen_switches):
//   p          tetrahedralize a piecewise linear complex (the organ surfaces as triangle facets)
//   Y          preserve_boundary: no Steiner points on the input surface
//   q<r>/<d>   quality refinement: radius-edge ratio <= r, TetGen 1.5's second value = min dihedral angle d (deg)
//   a<v>       max tet volume v mm^3 (max_tet_volume_mm3, or target_edge_mm as e^3 / (6 sqrt 2); the smaller one)
//   A          region attributes: each organ's seed carries attribute organ index + 1
//   O<l>       mesh optimisation level l (flips, smoothing, vertex insertion/deletion: TetGen's default scheme 7)
//   z          number output items from zero
//   V          verbose, when options.verbose. Without it TetGen still prints its normal progress and error text, which
//              goes to the child process's captured fd 1 (see run_in_child) and is only forwarded when verbose.
// Each TetGen call runs in a forked child process (run_in_child): TetGen 1.5.0 double-frees its memory pools when it
// throws, so catching its int in-process is not survivable; the child also owns fd 1, so TetGen's printf never reaches
// the caller's stdout. A thrown code, or for a crashed child the code read from its console text, becomes a psm error.
// TetGen removes the tets outside the outer boundary itself; tets enclosed between organs that no seed reaches keep
// an attribute that names no organ and are removed here (unclaimed_tets_dropped).
#define TETLIBRARY
#include <tetgen.h>

#include "stages/tetrahedralize/tetgen_mesh.h"

#include "stages/tetrahedralize/capped_slivers.h"

#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cctype>
#include <csignal>
#include <cerrno>
#include <cstring>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <mutex>
#include <new>
#include <sstream>

#include "pipeline/errors.h"
#include "stages/tetrahedralize/tet_regions.h"

namespace psm {
namespace {

std::mutex g_tetgen_mutex;  // one TetGen child at a time: fd juggling around fork() and memory use

//! What a TetGen child process reports: its exit state, its console output, and the mesh arrays on success.
struct ChildRun {
  int code = 0;           //!< TetGen's thrown int, 0 = success, -1 = the child died (signal) or the protocol broke
  int signal = 0;         //!< the signal that killed the child, 0 = none
  std::string log;        //!< everything TetGen printed to fd 1
  std::vector<double> points;
  std::vector<int> tets;  //!< 4 per tet
  std::vector<double> attributes;  //!< 1 per tet (region attribute), empty without -A
};

bool write_all(int fd, const void* data, std::size_t n) {
  const char* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t w = ::write(fd, p, n);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) return false;
    p += w;
    n -= static_cast<std::size_t>(w);
  }
  return true;
}

//! Runs tetrahedralize(switches, in) in a forked child. TetGen 1.5.0 frees its memory pools twice when it throws
//! (terminatetetgen() frees them, then the tetgenmesh destructor frees them again during unwinding), so a failing call
//! corrupts or kills the process that made it; the child takes that hit, and its fd 1 (TetGen's printf) goes to a
//! temporary file, so the caller's stdout never sees TetGen's chatter. The child sends {code, #points, #tets, #attr}
//! and the arrays through a pipe and _exit()s.
ChildRun run_in_child(tetgenio& in, const std::string& switches) {
  std::lock_guard<std::mutex> lock(g_tetgen_mutex);
  ChildRun res;
  FILE* log = std::tmpfile();
  int fds[2] = {-1, -1};
  if (!log || ::pipe(fds) != 0) {
    if (log) std::fclose(log);
    throw SolverError("tetrahedralize: cannot create the pipe / log file for the TetGen process");
  }
  std::fflush(stdout);
  std::fflush(stderr);
  std::cout.flush();
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(fds[0]);
    ::close(fds[1]);
    std::fclose(log);
    throw SolverError("tetrahedralize: fork() failed for the TetGen process");
  }
  if (pid == 0) {  // child: TetGen, then the arrays, then _exit (no atexit handlers, no stdio flush of the parent's)
    ::close(fds[0]);
    for (int sig : {SIGSEGV, SIGABRT, SIGBUS, SIGFPE, SIGILL}) std::signal(sig, SIG_DFL);  // not the parent's handlers
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);  // no orphaned TetGen when the caller dies
    if (::getppid() == 1) ::_exit(4);
    const rlimit no_core{0, 0};
    ::setrlimit(RLIMIT_CORE, &no_core);
    ::dup2(::fileno(log), 1);
    std::setvbuf(stdout, nullptr, _IONBF, 0);  // the log survives a crash
    std::vector<char> sw(switches.begin(), switches.end());
    sw.push_back('\0');
    tetgenio out;
    int header[4] = {0, 0, 0, 0};
    try {
      tetrahedralize(sw.data(), &in, &out);
    } catch (int c) {
      header[0] = c == 0 ? 2 : c;
    } catch (const std::bad_alloc&) {
      header[0] = 1;
    } catch (...) {
      header[0] = 2;
    }
    if (header[0] != 0) {
      write_all(fds[1], header, sizeof header);
      ::_exit(0);
    }
    header[1] = out.numberofpoints;
    header[2] = out.numberoftetrahedra;
    header[3] = out.numberoftetrahedronattributes > 0 ? 1 : 0;
    bool ok = write_all(fds[1], header, sizeof header) &&
              write_all(fds[1], out.pointlist, sizeof(REAL) * 3 * static_cast<std::size_t>(out.numberofpoints));
    std::vector<int> corners(4 * static_cast<std::size_t>(out.numberoftetrahedra));
    std::vector<double> attr(header[3] ? static_cast<std::size_t>(out.numberoftetrahedra) : 0);
    for (int t = 0; t < out.numberoftetrahedra; ++t) {
      for (int c = 0; c < 4; ++c) corners[4 * t + c] = out.tetrahedronlist[t * out.numberofcorners + c];
      if (header[3]) attr[t] = out.tetrahedronattributelist[t * out.numberoftetrahedronattributes];
    }
    ok = ok && write_all(fds[1], corners.data(), sizeof(int) * corners.size()) &&
         write_all(fds[1], attr.data(), sizeof(double) * attr.size());
    ::_exit(ok ? 0 : 3);
  }
  ::close(fds[1]);
  std::string data;
  char buf[1 << 16];
  for (;;) {
    const ssize_t n = ::read(fds[0], buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    data.append(buf, static_cast<std::size_t>(n));
  }
  ::close(fds[0]);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  std::rewind(log);
  std::size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, log)) > 0) res.log.append(buf, n);
  std::fclose(log);
  if (WIFSIGNALED(status)) res.signal = WTERMSIG(status);
  int header[4] = {-1, 0, 0, 0};
  if (data.size() >= sizeof header) std::memcpy(header, data.data(), sizeof header);
  res.code = header[0];
  if (res.code != 0) return res;
  const std::size_t np = static_cast<std::size_t>(header[1]), nt = static_cast<std::size_t>(header[2]);
  const std::size_t na = header[3] ? nt : 0;
  const std::size_t want = sizeof header + sizeof(double) * 3 * np + sizeof(int) * 4 * nt + sizeof(double) * na;
  if (header[1] < 0 || header[2] < 0 || data.size() != want) {
    res.code = -1;
    return res;
  }
  const char* p = data.data() + sizeof header;
  res.points.resize(3 * np);
  std::memcpy(res.points.data(), p, sizeof(double) * 3 * np);
  p += sizeof(double) * 3 * np;
  res.tets.resize(4 * nt);
  std::memcpy(res.tets.data(), p, sizeof(int) * 4 * nt);
  p += sizeof(int) * 4 * nt;
  res.attributes.resize(na);
  std::memcpy(res.attributes.data(), p, sizeof(double) * na);
  return res;
}

//! TetGen's error code guessed from its console text, for a child that died before reporting one.
int code_from_log(const std::string& log) {
  std::string l = log;
  for (char& c : l) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (l.find("intersect") != std::string::npos) return 3;
  if (l.find("small input feature") != std::string::npos || l.find("tolerance") != std::string::npos) return 4;
  if (l.find("very close") != std::string::npos) return 5;
  if (l.find("input error") != std::string::npos || l.find("invalid") != std::string::npos) return 10;
  return 0;
}

std::string last_lines(const std::string& text, int n) {
  std::size_t pos = text.size();
  while (pos > 0 && (text[pos - 1] == '\n' || text[pos - 1] == ' ')) --pos;
  const std::size_t end = pos;
  for (int i = 0; i < n && pos > 0; ++i) {
    pos = text.rfind('\n', pos - 1);
    if (pos == std::string::npos) {
      pos = 0;
      break;
    }
  }
  std::string out = text.substr(pos, end - pos);
  while (!out.empty() && out.front() == '\n') out.erase(out.begin());
  return out;
}

std::string fmt(double v) {
  char b[64];
  std::snprintf(b, sizeof b, "%.9g", v);
  return b;
}

//! The merged piecewise linear complex of all organs handed to one TetGen run.
struct Plc {
  std::vector<Vec3> points;
  std::vector<std::array<std::int32_t, 3>> facets;
  std::vector<int> facet_organ;  // first organ giving the facet
  std::vector<std::vector<int>> point_organs;  // organs (of this run) using each point
  std::vector<Vec3> seeds;       // per organ of this run
  std::vector<std::string> organs;
  std::size_t shared = 0;
};

Plc build_plc(const std::vector<const SurfaceMesh*>& organs, const std::vector<Vec3>& seeds) {
  Plc plc;
  plc.seeds = seeds;
  std::map<Vec3, std::int32_t> index_of;
  std::map<std::array<std::int32_t, 3>, int> facet_of;
  for (std::size_t o = 0; o < organs.size(); ++o) {
    const SurfaceMesh& s = *organs[o];
    plc.organs.push_back(s.organ);
    std::vector<std::int32_t> remap(s.vertices_lps_mm.size());
    for (std::size_t v = 0; v < s.vertices_lps_mm.size(); ++v) {
      auto [it, fresh] = index_of.try_emplace(s.vertices_lps_mm[v], static_cast<std::int32_t>(plc.points.size()));
      if (fresh) {
        plc.points.push_back(s.vertices_lps_mm[v]);
        plc.point_organs.emplace_back();
      }
      remap[v] = it->second;
      auto& po = plc.point_organs[static_cast<std::size_t>(it->second)];
      if (po.empty() || po.back() != static_cast<int>(o)) po.push_back(static_cast<int>(o));
    }
    for (const auto& t : s.triangles) {
      const std::array<std::int32_t, 3> f{remap[t[0]], remap[t[1]], remap[t[2]]};
      auto key = f;
      std::sort(key.begin(), key.end());
      auto [it, fresh] = facet_of.try_emplace(key, static_cast<int>(o));
      if (!fresh) {
        if (it->second == static_cast<int>(o))
          throw InvalidInput("tetrahedralize: organ " + s.organ + ": two triangles with the same vertex positions");
        ++plc.shared;
        continue;
      }
      plc.facets.push_back(f);
      plc.facet_organ.push_back(static_cast<int>(o));
    }
  }
  return plc;
}

std::string describe_tetgen_error(int code) {
  switch (code) {
    case 1: return "TetGen ran out of memory";
    case 2: return "TetGen reported an internal error";
    case 3:
      return "the input is self-intersecting: TetGen found intersecting input triangles (within one organ's surface "
             "or between two organs' surfaces that cross or overlap without sharing identical triangles)";
    case 4:
      return "the input has a feature smaller than TetGen's tolerance (nearly coincident vertices or a needle/sliver "
             "triangle)";
    case 5:
      return "the input has two nearly coincident facets (two surfaces almost touching or overlapping without sharing "
             "identical triangles)";
    case 10: return "TetGen rejected the input as invalid (input error)";
    default: return "TetGen failed with error code " + std::to_string(code);
  }
}

//! For TetGen's "Found ... intersect" report ("1st: [8, 12] 1." / "2nd: [4,5,6] 3": zero-based point indices of the
//! two elements), which organs the elements belong to and where: " (between organs a and b near (x, y, z) mm)".
std::string locate_intersection(const std::string& log, const Plc& plc) {
  const auto at = log.rfind("intersect");
  if (at == std::string::npos) return {};
  std::vector<std::vector<int>> elements;
  for (std::size_t pos = log.find('[', at); pos != std::string::npos && elements.size() < 2; pos = log.find('[', pos + 1)) {
    const auto end = log.find(']', pos);
    if (end == std::string::npos) break;
    std::vector<int> ids;
    std::istringstream in(log.substr(pos + 1, end - pos - 1));
    std::string tok;
    while (std::getline(in, tok, ',')) {
      try {
        ids.push_back(std::stoi(tok));
      } catch (...) {
        return {};
      }
    }
    elements.push_back(ids);
  }
  if (elements.size() != 2) return {};
  std::vector<int> organ_of(2, -1);
  for (int e = 0; e < 2; ++e) {
    // The organ shared by all points of the element (the first one, for a contact element).
    std::vector<int> common;
    for (std::size_t k = 0; k < elements[e].size(); ++k) {
      const int id = elements[e][k];
      if (id < 0 || static_cast<std::size_t>(id) >= plc.points.size()) return {};
      const auto& po = plc.point_organs[static_cast<std::size_t>(id)];
      if (k == 0) {
        common = po;
      } else {
        std::vector<int> both;
        for (int o : common)
          if (std::find(po.begin(), po.end(), o) != po.end()) both.push_back(o);
        common = both;
      }
    }
    if (!common.empty()) organ_of[e] = common.front();
  }
  if (organ_of[0] < 0 || organ_of[1] < 0) return {};
  const Vec3& p = plc.points[static_cast<std::size_t>(elements[0][0])];
  const std::string where = " near (" + fmt(p[0]) + ", " + fmt(p[1]) + ", " + fmt(p[2]) + ") mm LPS";
  const std::string& a = plc.organs[static_cast<std::size_t>(organ_of[0])];
  const std::string& b = plc.organs[static_cast<std::size_t>(organ_of[1])];
  if (organ_of[0] == organ_of[1]) return " (within organ " + a + where + ")";
  return " (between organs " + std::min(a, b) + " and " + std::max(a, b) + where + ")";
}

struct RunOutput {
  TetMeshPart part;
  std::size_t dropped = 0;
  double seconds = 0;
};

RunOutput run_tetgen(const Plc& plc, const std::string& switches, bool verbose, const std::string& who) {
  tetgenio in;
  in.firstnumber = 0;
  in.numberofpoints = static_cast<int>(plc.points.size());
  in.pointlist = new REAL[plc.points.size() * 3];
  for (std::size_t i = 0; i < plc.points.size(); ++i)
    for (int a = 0; a < 3; ++a) in.pointlist[3 * i + a] = plc.points[i][a];
  in.numberoffacets = static_cast<int>(plc.facets.size());
  in.facetlist = new tetgenio::facet[plc.facets.size()];
  in.facetmarkerlist = new int[plc.facets.size()];
  for (std::size_t f = 0; f < plc.facets.size(); ++f) {
    tetgenio::facet& fa = in.facetlist[f];
    fa.numberofpolygons = 1;
    fa.polygonlist = new tetgenio::polygon[1];
    fa.numberofholes = 0;
    fa.holelist = nullptr;
    fa.polygonlist[0].numberofvertices = 3;
    fa.polygonlist[0].vertexlist = new int[3];
    for (int k = 0; k < 3; ++k) fa.polygonlist[0].vertexlist[k] = plc.facets[f][k];
    in.facetmarkerlist[f] = plc.facet_organ[f] + 1;
  }
  in.numberofregions = static_cast<int>(plc.seeds.size());
  in.regionlist = new REAL[plc.seeds.size() * 5];
  for (std::size_t r = 0; r < plc.seeds.size(); ++r) {
    for (int a = 0; a < 3; ++a) in.regionlist[5 * r + a] = plc.seeds[r][a];
    in.regionlist[5 * r + 3] = static_cast<REAL>(r + 1);
    in.regionlist[5 * r + 4] = -1.0;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const ChildRun child = run_in_child(in, switches);
  RunOutput ro;
  ro.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (verbose) {
    std::fwrite(child.log.data(), 1, child.log.size(), stdout);
    std::fflush(stdout);
  }
  const std::string tail = last_lines(child.log, 6);
  const std::string said = tail.empty() ? std::string() : "; TetGen said:\n" + tail;
  int code = child.code;
  if (code < 0) {
    code = code_from_log(child.log);
    if (code == 0)
      throw SolverError(who + ": the TetGen process " +
                        (child.signal ? "was killed by signal " + std::to_string(child.signal) : std::string("failed")) +
                        " (switches -" + switches + ")" + said);
  }
  if (code == 1 || code == 2 || (code != 0 && code != 3 && code != 4 && code != 5 && code != 10))
    throw SolverError(who + ": " + describe_tetgen_error(code) + " (switches -" + switches + ")" + said);
  if (code != 0)
    throw InvalidInput(who + ": " + describe_tetgen_error(code) + (code == 3 ? locate_intersection(child.log, plc) : "") +
                       said);

  // Convert: keep tets whose attribute names an organ of this run, compact the vertices, orient positively.
  const std::size_t nt = child.tets.size() / 4;
  const int npts = static_cast<int>(child.points.size() / 3);
  TetMesh& m = ro.part.mesh;
  m.organs = plc.organs;
  std::vector<std::int32_t> remap(static_cast<std::size_t>(npts), -1);
  for (std::size_t t = 0; t < nt; ++t) {
    const long attr = child.attributes.empty() ? 1 : std::lround(child.attributes[t]);
    if (attr < 1 || attr > static_cast<long>(plc.organs.size())) {
      ++ro.dropped;
      continue;
    }
    std::array<std::int32_t, 4> k{};
    for (int c = 0; c < 4; ++c) {
      const int v = child.tets[4 * t + c];
      if (v < 0 || v >= npts) throw SolverError(who + ": TetGen output has a vertex index out of range");
      if (remap[v] < 0) {
        remap[v] = static_cast<std::int32_t>(m.vertices_lps_mm.size());
        m.vertices_lps_mm.push_back({child.points[3 * v], child.points[3 * v + 1], child.points[3 * v + 2]});
      }
      k[c] = remap[v];
    }
    const auto& X = m.vertices_lps_mm;
    if (dot(cross(X[k[1]] - X[k[0]], X[k[2]] - X[k[0]]), X[k[3]] - X[k[0]]) < 0) std::swap(k[2], k[3]);
    m.tets.push_back(k);
    m.region.push_back(static_cast<std::int32_t>(attr - 1));
  }
  return ro;
}

void measure(TetMeshPart& p, double volume_bound, double min_dihedral_deg) {
  const TetQualityReport q = tet_quality_report(p.mesh);
  p.tets_over_volume_bound = 0;
  p.tets_below_min_dihedral = 0;
  for (const TetElementQuality& e : tet_mesh_quality(p.mesh)) {
    if (volume_bound > 0) p.tets_over_volume_bound += e.volume_mm3 > volume_bound * (1 + 1e-9);
    p.tets_below_min_dihedral += e.min_dihedral_deg < min_dihedral_deg;
  }
  p.min_dihedral_deg = q.min_dihedral_deg.min;
  p.max_dihedral_deg = q.max_dihedral_deg.max;
  p.max_radius_edge_ratio = q.radius_edge_ratio.max;
  if (q.radius_edge_ratio.non_finite > 0) p.max_radius_edge_ratio = std::numeric_limits<double>::infinity();
  p.inverted_tets = q.inverted_count;
  p.zero_volume_tets = q.zero_volume_count;
  p.boundary_faces = tet_boundary_faces(p.mesh);
  p.contact_faces = static_cast<std::size_t>(std::count_if(p.boundary_faces.begin(), p.boundary_faces.end(),
                                                           [](const TetBoundaryFace& f) { return f.other_organ >= 0; }));
}

}  // namespace

double tet_volume_bound_mm3(const TetrahedralizeOptions& o) {
  double vol = o.max_tet_volume_mm3 > 0 ? o.max_tet_volume_mm3 : 0.0;
  if (o.target_edge_mm > 0) {
    const double e = o.target_edge_mm;
    const double v_edge = e * e * e / (6.0 * std::sqrt(2.0));  // regular tet of edge e
    vol = vol > 0 ? std::min(vol, v_edge) : v_edge;
  }
  return vol;
}

std::string tetgen_switches(const TetrahedralizeOptions& o) {
  const auto bad = [](const std::string& what) { throw InvalidInput("tetrahedralize: " + what); };
  if (!(o.max_radius_edge_ratio >= 1.0 && std::isfinite(o.max_radius_edge_ratio)))
    bad("max_radius_edge_ratio must be finite and >= 1.0, got " + fmt(o.max_radius_edge_ratio));
  if (!(o.min_dihedral_deg >= 0 && o.min_dihedral_deg < 70))
    bad("min_dihedral_deg must be in [0, 70), got " + fmt(o.min_dihedral_deg));
  if (!(o.max_tet_volume_mm3 >= 0 && std::isfinite(o.max_tet_volume_mm3)))
    bad("max_tet_volume_mm3 must be finite and >= 0 (0 = none), got " + fmt(o.max_tet_volume_mm3));
  if (!(o.target_edge_mm >= 0 && std::isfinite(o.target_edge_mm)))
    bad("target_edge_mm must be finite and >= 0 (0 = none), got " + fmt(o.target_edge_mm));
  if (o.optimisation_level < 0 || o.optimisation_level > 10)
    bad("optimisation_level must be in 0..10, got " + std::to_string(o.optimisation_level));
  const double vol = tet_volume_bound_mm3(o);
  std::string s = "p";
  if (o.preserve_boundary) s += "Y";
  // Appended piece by piece: GCC 12 warns falsely (-Wrestrict) on "q" + std::string once inlined.
  s.append("q").append(fmt(o.max_radius_edge_ratio)).append("/").append(fmt(o.min_dihedral_deg));
  if (vol > 0) s.append("a").append(fmt(vol));
  s.append("AO").append(std::to_string(o.optimisation_level)).append("z");
  if (o.verbose) s += "V";
  return s;
}

TetrahedralizeResult tetrahedralize(const std::vector<SurfaceMesh>& organs, const TetrahedralizeOptions& options) {
  const std::string switches = tetgen_switches(options);
  if (organs.empty()) throw InvalidInput("tetrahedralize: no organ surfaces given");
  TetrahedralizeResult res;
  res.volume_bound_mm3 = tet_volume_bound_mm3(options);
  for (const SurfaceMesh& s : organs) check_closed_surface(s, "tetrahedralize");
  for (const SurfaceMesh& s : organs) res.region_seeds_lps_mm.push_back(interior_point(s));

  std::vector<std::vector<std::size_t>> groups;  // organ indices per TetGen run
  if (options.multi_organ == MultiOrganMode::OneConformingMesh) {
    groups.emplace_back();
    for (std::size_t o = 0; o < organs.size(); ++o) groups.back().push_back(o);
  } else {
    for (std::size_t o = 0; o < organs.size(); ++o) groups.push_back({o});
  }
  res.tets_per_organ.assign(organs.size(), 0);
  for (const auto& g : groups) {
    std::vector<const SurfaceMesh*> ptrs;
    std::vector<Vec3> seeds;
    std::string who = "tetrahedralize";
    for (std::size_t o : g) {
      ptrs.push_back(&organs[o]);
      seeds.push_back(res.region_seeds_lps_mm[o]);
    }
    if (g.size() == 1) who += " (organ " + organs[g[0]].organ + ")";
    const Plc plc = build_plc(ptrs, seeds);
    res.shared_input_triangles += plc.shared;
    RunOutput run = run_tetgen(plc, switches, options.verbose, who);
    res.tetgen_seconds += run.seconds;
    ++res.runs;
    measure(run.part, res.volume_bound_mm3, options.min_dihedral_deg);
    std::string used = switches;
    const auto missed = [&](const TetMeshPart& p) {
      return p.min_dihedral_deg < options.min_dihedral_deg || p.max_radius_edge_ratio > options.max_radius_edge_ratio;
    };
    if (missed(run.part) && options.improve_if_missed && options.optimisation_level < 10) {
      TetrahedralizeOptions o2 = options;
      o2.optimisation_level = 10;
      const std::string sw2 = tetgen_switches(o2);
      RunOutput again = run_tetgen(plc, sw2, options.verbose, who);
      res.tetgen_seconds += again.seconds;
      ++res.runs;
      measure(again.part, res.volume_bound_mm3, options.min_dihedral_deg);
      const bool better = again.part.min_dihedral_deg > run.part.min_dihedral_deg;
      std::ostringstream w;
      w << who << ": improvement pass (-" << sw2 << "): min dihedral " << again.part.min_dihedral_deg << " deg vs "
        << run.part.min_dihedral_deg << " deg, " << (better ? "kept" : "discarded");
      res.warnings.push_back(w.str());
      if (better) {
        run = std::move(again);
        used = sw2;
      }
    }
    // Slivers (capped_slivers.h): smooth interior vertices; while still under the target, split the surface edges
    // under the bad tets that lie on the surface and mesh again. The best run (by min dihedral) is kept.
    if (options.min_dihedral_deg > 0) {
      Plc split_plc = plc;
      RunOutput current = std::move(run);
      bool have_best = false;
      for (int round = 0;; ++round) {
        if (options.smooth_slivers && current.part.min_dihedral_deg < options.min_dihedral_deg) {
          const SliverSmoothingResult sm =
              smooth_sliver_vertices(current.part.mesh, current.part.boundary_faces, options.min_dihedral_deg,
                                     options.max_radius_edge_ratio);
          res.sliver_vertices_moved += sm.vertices_moved;
          measure(current.part, res.volume_bound_mm3, options.min_dihedral_deg);
        }
        const bool better = !have_best || (current.part.min_dihedral_deg > run.part.min_dihedral_deg &&
                                           current.part.max_radius_edge_ratio <=
                                               std::max(options.max_radius_edge_ratio, run.part.max_radius_edge_ratio));
        const double current_min = current.part.min_dihedral_deg;
        std::vector<std::array<Vec3, 2>> edges;
        if (round < options.capped_sliver_rounds && options.preserve_boundary && current_min < options.min_dihedral_deg)
          edges = capped_sliver_edges(current.part.mesh, current.part.boundary_faces, options.min_dihedral_deg);
        if (better) {
          run = std::move(current);
          have_best = true;
        }
        if (edges.empty()) break;
        const std::size_t n = split_surface_edges(split_plc.points, split_plc.facets, split_plc.facet_organ, edges);
        if (n == 0) break;
        res.capped_sliver_edges_split += n;
        const std::size_t old_points = split_plc.point_organs.size();
        split_plc.point_organs.resize(split_plc.points.size());
        for (std::size_t f = 0; f < split_plc.facets.size(); ++f)
          for (std::int32_t v : split_plc.facets[f]) {
            auto& po = split_plc.point_organs[static_cast<std::size_t>(v)];
            if (static_cast<std::size_t>(v) >= old_points &&
                std::find(po.begin(), po.end(), split_plc.facet_organ[f]) == po.end())
              po.push_back(split_plc.facet_organ[f]);
          }
        current = run_tetgen(split_plc, used, options.verbose, who);
        res.tetgen_seconds += current.seconds;
        ++res.runs;
        measure(current.part, res.volume_bound_mm3, options.min_dihedral_deg);
      }
    }
    res.switches = used;
    res.unclaimed_tets_dropped += run.dropped;
    std::vector<std::size_t> per_region(plc.organs.size(), 0);
    for (std::int32_t r : run.part.mesh.region) per_region[static_cast<std::size_t>(r)]++;
    for (std::size_t i = 0; i < g.size(); ++i) {
      if (per_region[i] == 0)
        throw SolverError(who + ": TetGen produced no tets for organ " + organs[g[i]].organ + " (seed at " +
                          fmt(seeds[i][0]) + ", " + fmt(seeds[i][1]) + ", " + fmt(seeds[i][2]) + ")");
      res.tets_per_organ[g[i]] = per_region[i];
    }
    if (missed(run.part)) {
      res.quality_target_met = false;
      std::ostringstream w;
      w << who << ": quality target missed: min dihedral " << run.part.min_dihedral_deg << " deg (target "
        << options.min_dihedral_deg << "; " << run.part.tets_below_min_dihedral << " of " << run.part.mesh.tets.size()
        << " tets below it), max radius-edge ratio " << run.part.max_radius_edge_ratio << " (target "
        << options.max_radius_edge_ratio << ")";
      res.warnings.push_back(w.str());
    }
    if (run.part.tets_over_volume_bound > 0) {
      std::ostringstream w;
      w << who << ": " << run.part.tets_over_volume_bound << " of " << run.part.mesh.tets.size()
        << " tets exceed the volume bound " << res.volume_bound_mm3 << " mm^3"
        << (options.preserve_boundary ? " (TetGen does not refine where it would have to split the preserved surface)"
                                      : "");
      res.warnings.push_back(w.str());
    }
    res.vertex_count += run.part.mesh.vertices_lps_mm.size();
    res.tet_count += run.part.mesh.tets.size();
    res.parts.push_back(std::move(run.part));
  }
  return res;
}

}  // namespace psm
