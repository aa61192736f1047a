// Exact triangle-pair intersection search and the revert loop; see intersection_guard.h.
// Grid: every non-degenerate triangle's box (floats rounded outward) is entered in each cell it covers; an entry
// carries a 3-bit mask of the axes along which the box starts in that cell, and a pair is tested in a cell only when
// the masks together cover all three axes, i.e. in the cell holding the low corner of the boxes' intersection: each
// overlapping pair exactly once. Buckets are the linear cell index modulo a power of two (collisions are told apart by
// the packed cell key). The grid is built in passes over fixed blocks of triangles (boxes; cell ranges; entries, as
// one record list per grid part of interleaved slabs of buckets), then every worker sorts its part's records by bucket
// and tests their pairs; the pairs of all work items are sorted at the end, so the output does not depend on the
// thread count.
#include "stages/segment/intersection_guard.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Intersections_3/Segment_3_Triangle_3.h>
#include <CGAL/Intersections_3/Triangle_3_Triangle_3.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <string>

#include "pipeline/errors.h"
#include "pipeline/parallel.h"

namespace psm {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = K::Point_3;
using Tri3 = std::array<std::int32_t, 3>;

constexpr double kMaxCellsPerAxis = 1 << 20;                   // keeps the packed 3 x 21-bit cell key exact
constexpr double kMaxCellsPerTriangle = 512;                   // larger boxes are tested against every box instead
constexpr std::size_t kVerticesPerItem = 4096, kTrisPerItem = 4096, kChunk = 1024;  // kChunk: buckets per slab
constexpr int kMaxFan = 32;  // larger stars are not certified (their pairs get exact tests one by one)
constexpr std::uint8_t kDegenerate = 1, kOversized = 2, kActive = 4;  // Tri::flags
constexpr std::uint8_t kStarWanted = 2;  // in Scratch::certified, besides 0 = not certified and 1 = certified
constexpr std::int32_t kActiveBit = 8, kUncertifiedBit = 16;  // Entry::bits, above the 3-bit mask

Point P3(const Vec3& p) { return Point(p[0], p[1], p[2]); }

// ------------------------------------------------------------------ exact predicates

//! The closed segment s0 s1 meets the closed triangle t0 t1 t2 (both non-degenerate).
bool segment_meets_triangle(const Point& s0, const Point& s1, const Point& t0, const Point& t1, const Point& t2) {
  const CGAL::Orientation o = CGAL::orientation(t0, t1, t2, s0);
  if (o != CGAL::COPLANAR && CGAL::orientation(t0, t1, t2, s1) == o) return false;  // strictly on one side
  return CGAL::do_intersect(K::Segment_3(s0, s1), K::Triangle_3(t0, t1, t2));
}

//! The closed triangles meet (both non-degenerate). The plane-side rejections settle most close pairs cheaply.
bool triangles_meet(const Point& a0, const Point& a1, const Point& a2, const Point& b0, const Point& b1,
                    const Point& b2) {
  const CGAL::Orientation o = CGAL::orientation(a0, a1, a2, b0);
  if (o != CGAL::COPLANAR && CGAL::orientation(a0, a1, a2, b1) == o && CGAL::orientation(a0, a1, a2, b2) == o)
    return false;
  const CGAL::Orientation p = CGAL::orientation(b0, b1, b2, a0);
  if (p != CGAL::COPLANAR && CGAL::orientation(b0, b1, b2, a1) == p && CGAL::orientation(b0, b1, b2, a2) == p)
    return false;
  return CGAL::do_intersect(K::Triangle_3(a0, a1, a2), K::Triangle_3(b0, b1, b2));
}

//! CGAL 5.5 PMP::internal::do_faces_intersect on two distinct non-degenerate triangles of one mesh.
bool faces_of_one_mesh_meet(std::span<const Vec3> X, const Tri3& a, const Tri3& b) {
  int shared = 0, ia = -1, ib = -1;  // ia/ib: the first shared vertex (one shared) or the unshared ones (two)
  bool a_used[3] = {false, false, false}, b_used[3] = {false, false, false};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (a[i] == b[j]) {
        if (shared++ == 0) ia = i, ib = j;
        a_used[i] = b_used[j] = true;
      }
  if (shared == 3) return true;  // the same triangle twice (not a manifold)
  if (shared == 2) {
    // Shared edge: they overlap only when coplanar with the opposite vertices on the same side (a fold-over).
    for (int i = 0; i < 3; ++i) ia = a_used[i] ? ia : i;
    for (int j = 0; j < 3; ++j) ib = b_used[j] ? ib : j;
    const Point u = P3(X[a[(ia + 1) % 3]]), w = P3(X[a[(ia + 2) % 3]]), ra = P3(X[a[ia]]), rb = P3(X[b[ib]]);
    return CGAL::orientation(u, w, ra, rb) == CGAL::COPLANAR &&
           CGAL::coplanar_orientation(u, w, ra, rb) == CGAL::POSITIVE;
  }
  const Point a0 = P3(X[a[0]]), a1 = P3(X[a[1]]), a2 = P3(X[a[2]]);
  const Point b0 = P3(X[b[0]]), b1 = P3(X[b[1]]), b2 = P3(X[b[2]]);
  if (shared == 1)  // each edge opposite the shared vertex against the other triangle
    return segment_meets_triangle(P3(X[b[(ib + 1) % 3]]), P3(X[b[(ib + 2) % 3]]), a0, a1, a2) ||
           segment_meets_triangle(P3(X[a[(ia + 1) % 3]]), P3(X[a[(ia + 2) % 3]]), b0, b1, b2);
  return triangles_meet(a0, a1, a2, b0, b1, b2);
}

//! The star certificate of vertex v (header comment): with fan triangles (v, from_i, to_i), the link edges from_i ->
//! to_i form one cycle, and in the projection dropping the dominant axis of the fan normal every (v, from_i, to_i)
//! has the same strict orientation and the link crosses the line through v along the first kept axis exactly twice
//! (winding number 1, as every step turns by less than pi).
bool star_certified(std::span<const Vec3> X, std::span<const Tri3> tris, const std::int32_t* fan, std::int32_t k,
                    std::int32_t v) {
  if (k < 3 || k > kMaxFan) return false;
  std::array<std::int32_t, kMaxFan> from, to;  // only [0, k) is used (zero-filling them showed in profiles)
  Vec3 n{0, 0, 0};
  const Vec3& pv = X[v];
  for (std::int32_t i = 0; i < k; ++i) {
    const Tri3& t = tris[fan[i]];
    const int c = t[0] == v ? 0 : t[1] == v ? 1 : 2;
    from[i] = t[(c + 1) % 3];
    to[i] = t[(c + 2) % 3];
    n = n + cross(X[from[i]] - pv, X[to[i]] - pv);
  }
  for (std::int32_t e = 0, step = 1; step <= k; ++step) {  // follow the link: one successor each, back after k steps
    std::int32_t next = -1;
    for (std::int32_t j = 0; j < k; ++j)
      if (from[j] == to[e]) {
        if (next >= 0) return false;
        next = j;
      }
    if (next < 0 || (next == 0) != (step == k)) return false;
    e = next;
  }
  const Vec3 an{std::abs(n[0]), std::abs(n[1]), std::abs(n[2])};
  const int axis = an[0] >= an[1] && an[0] >= an[2] ? 0 : an[1] >= an[2] ? 1 : 2;
  const int x = (axis + 1) % 3, y = (axis + 2) % 3;
  const K::Point_2 q(pv[x], pv[y]);
  CGAL::Orientation sign = CGAL::COLLINEAR;
  int crossings = 0;
  for (std::int32_t i = 0; i < k; ++i) {
    const Vec3 &f = X[from[i]], &t = X[to[i]];
    const CGAL::Orientation o = CGAL::orientation(q, K::Point_2(f[x], f[y]), K::Point_2(t[x], t[y]));
    if (o == CGAL::COLLINEAR || (sign != CGAL::COLLINEAR && o != sign)) return false;
    sign = o;
    crossings += (f[y] < pv[y]) != (t[y] < pv[y]);
  }
  return crossings == 2;
}

//! Two triangles of one mesh share a vertex whose star is certified (so they do not intersect).
bool share_certified(const Tri3& a, const Tri3& b, const std::uint8_t* certified) {
  for (int i = 0; i < 3; ++i)
    if ((a[i] == b[0] || a[i] == b[1] || a[i] == b[2]) && certified[a[i]] == 1) return true;
  return false;
}

// ------------------------------------------------------------------ the scratch data

struct Tri {
  std::array<float, 3> lo{}, hi{};           //!< bounding box, rounded outward
  std::array<std::int32_t, 3> clo{}, chi{};  //!< its cell range
  Tri3 v{};                                  //!< vertex indices in its mesh
  std::int32_t mesh = 0, index = 0;
  std::uint8_t flags = 0;
};

//! One grid entry as enumerated (a triangle's cell in a part's share of the buckets): its packed cell key, the
//! triangle and the bucket within the share. Each part sorts its records by bucket and then fills its arrays in that
//! order: far fewer cache misses than scattering every field of an entry to its sorted place.
struct Record {
  std::uint64_t key;
  std::uint32_t tri, bucket;
};

//! One worker's share of the buckets: its grid entries (one per cell of a triangle) grouped by bucket, by tri within
//! a bucket, as arrays so that the loop over partners vectorises. Kept in the scratch between calls.
struct GridPart {
  std::vector<std::uint32_t> begin, cursor;   //!< per bucket of the share (+1): offsets into the entries
  std::vector<float> lx, ly, lz, hx, hy, hz;  //!< the triangle's box
  std::vector<std::int32_t> key0, key1;       //!< the packed cell key, low and high halves
  std::vector<std::int32_t> v0, v1, v2, mesh;
  //! kUncertifiedBit (a vertex's star is not certified), kActiveBit, bit a < 3: the box starts in this cell along a
  std::vector<std::int32_t> bits;
  std::vector<std::int32_t> need;  //!< per partner of the current entry: exact test needed
  std::vector<std::uint32_t> tri;  //!< index into Scratch::tris
  std::vector<const Record*> order;  //!< building: the share's records in bucket order
  void resize(std::size_t n) {
    for (auto* a : {&lx, &ly, &lz, &hx, &hy, &hz}) a->resize(n);
    for (auto* a : {&key0, &key1, &v0, &v1, &v2, &mesh, &bits, &need}) a->resize(n);
    tri.resize(n);
  }
};

struct Search;

struct WorkItem {
  void (Search::*run)(WorkItem&) const;
  //! vertex range of `mesh` (stars), triangle range of `mesh` (boxes, cells, enumerate), part `begin` of `end`
  //! (buckets), a tri (oversized)
  std::size_t begin, end;
  std::int32_t mesh = 0;
  std::size_t block = 0;  //!< enumerate: the item's index among the triangle items (its record lists)
  std::vector<TrianglePair> pairs = {};
  std::int64_t candidates = 0;
  // boxes / cells items (a range of Scratch::tris): their share of the reductions of set_cell / set_buckets
  double edge_sum = 0.0;
  Vec3 lo{INFINITY, INFINITY, INFINITY}, hi{-INFINITY, -INFINITY, -INFINITY};
  std::size_t potential = 0;
};

//! A float below (down) or above (up) x by about 1e-6 |x|, more than the float rounding error (6e-8 |x|); beyond the
//! float range: +-inf.
float round_float(double x, bool up) {
  const double nudge = 1e-6 * std::abs(x) + 1e-30;
  return static_cast<float>(up ? x + nudge : x - nudge);
}
std::uint64_t pack(std::uint64_t x, std::uint64_t y, std::uint64_t z) { return x << 42 | y << 21 | z; }

}  // namespace

struct GuardWorkspace::Scratch {
  std::vector<Tri> tris;                                  //!< all meshes, ordered by (mesh, index)
  std::vector<std::int32_t> oversized;                    //!< ascending tri ids
  std::vector<GridPart> parts;                            //!< one per buckets item
  std::vector<std::vector<std::int32_t>> fan_first, fan;  //!< per mesh: vertex -> incident triangles (rows)
  std::vector<std::vector<std::uint8_t>> certified;       //!< per mesh, per vertex: star certificate
  std::vector<std::int32_t> cursor;
  //! Per slab of kChunk buckets: the part owning it (slab % parts) and its index within that part (slab / parts),
  //! looked up rather than divided for every grid entry (the divisions showed in profiles).
  std::vector<std::uint32_t> slab_owner, slab_local;
  //! With some triangles inactive: per bucket, 1 = it holds a cell of an active triangle (only those buckets can hold
  //! a wanted pair, so only their entries are made).
  std::vector<std::uint8_t> wanted_bucket;
  std::vector<std::size_t> mesh_first;       //!< per mesh (+1): its first entry in tris
  std::vector<std::vector<Record>> records;  //!< per (triangle item, part): enumerated entries, item-major
  std::size_t parts_count = 1;               //!< grid parts of the current detect
  std::vector<WorkItem> items;
  Vec3 origin{0, 0, 0};
  double cell = 1.0, inv_cell = 1.0;
  std::int64_t nx = 1, ny = 1;  //!< cells along x and y
  std::size_t buckets = 2;      //!< a power of two
  bool all_active = true;

  //! The linear cell index modulo the bucket count: no collisions while the grid has at most `buckets` cells, and
  //! cells next to each other along x are next to each other in memory (mesh-ordered triangles write nearby).
  std::uint64_t bucket_of(std::int64_t x, std::int64_t y, std::int64_t z) const {
    return static_cast<std::uint64_t>(x + nx * (y + ny * z)) & (buckets - 1);
  }
  //! floor, clamped to the grid (truncating the clamped, non-negative value is the floor, without a libm call)
  std::int32_t coord(double x, int a) const {
    return static_cast<std::int32_t>(std::clamp((x - origin[a]) * inv_cell, 0.0, kMaxCellsPerAxis - 1));
  }
};

GuardWorkspace::GuardWorkspace() : scratch_(std::make_unique<Scratch>()) {}
GuardWorkspace::~GuardWorkspace() = default;
GuardWorkspace::GuardWorkspace(GuardWorkspace&&) noexcept = default;
GuardWorkspace& GuardWorkspace::operator=(GuardWorkspace&&) noexcept = default;

namespace {

using Scratch = GuardWorkspace::Scratch;

//! `triangles` false: only the positions (the triangles were validated with the same spans already).
void validate(const std::vector<GuardMesh>& meshes, double cell_size_mm, int threads, const char* fn,
              bool triangles = true) {
  if (!(cell_size_mm >= 0.0) || !std::isfinite(cell_size_mm))
    throw InvalidInput(std::string(fn) + ": cell_size_mm = " + std::to_string(cell_size_mm) + " must be finite, >= 0");
  if (threads < 0) throw InvalidInput(std::string(fn) + ": threads = " + std::to_string(threads) + " must be >= 0");
  auto fail = [&](std::size_t m, const std::string& what) {
    throw InvalidInput(std::string(fn) + ": mesh " + std::to_string(m) + " " + what);
  };
  std::size_t total = 0;
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    const GuardMesh& M = meshes[m];
    const std::int64_t nv = static_cast<std::int64_t>(M.positions_lps_mm.size());
    for (std::size_t v = 0; v < M.positions_lps_mm.size(); ++v)
      if (!all_finite(M.positions_lps_mm[v])) fail(m, "vertex " + std::to_string(v) + " has a non-finite position");
    for (std::size_t t = 0; triangles && t < M.triangles.size(); ++t) {
      const Tri3& tri = M.triangles[t];
      auto name = [&] { return "triangle " + std::to_string(t); };
      for (std::int32_t v : tri)
        if (v < 0 || v >= nv)
          fail(m, name() + " has vertex index " + std::to_string(v) + " outside [0, " + std::to_string(nv) + ")");
      if (tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2])
        fail(m, name() + " repeats a vertex index (" + std::to_string(tri[0]) + ", " + std::to_string(tri[1]) + ", " +
                    std::to_string(tri[2]) + ")");
    }
    total += M.triangles.size();
  }
  if (total >= (std::size_t{1} << 31))
    throw InvalidInput(std::string(fn) + ": " + std::to_string(total) + " triangles, at most 2^31 - 1 supported");
}

//! Vertex -> incident triangles of every mesh (compressed rows), built once per guard call (detect resets the
//! certificates itself).
void build_fans(Scratch& s, const std::vector<GuardMesh>& meshes) {
  s.fan_first.resize(meshes.size());
  s.fan.resize(meshes.size());
  for (std::size_t m = 0; m < meshes.size(); ++m) {
    const GuardMesh& M = meshes[m];
    auto &first = s.fan_first[m], &fan = s.fan[m];
    first.assign(M.positions_lps_mm.size() + 1, 0);
    for (const Tri3& t : M.triangles)
      for (std::int32_t v : t) ++first[static_cast<std::size_t>(v) + 1];
    for (std::size_t v = 0; v + 1 < first.size(); ++v) first[v + 1] += first[v];
    fan.resize(static_cast<std::size_t>(first.back()));
    s.cursor.assign(first.begin(), first.end() - 1);
    for (std::size_t t = 0; t < M.triangles.size(); ++t)
      for (std::int32_t v : M.triangles[t]) fan[static_cast<std::size_t>(s.cursor[v]++)] = static_cast<std::int32_t>(t);
  }
}

//! The grid parameters from the boxes pass's reductions (in item order, so independent of the thread count): cell
//! size and origin, then (after the cells pass) the oversized triangles, the bucket count and, with some triangles
//! inactive, the wanted buckets.
void set_cell(Scratch& s, double cell_size_mm, std::size_t first_item) {
  double edge_sum = 0.0;
  Vec3 lo{INFINITY, INFINITY, INFINITY}, hi{-INFINITY, -INFINITY, -INFINITY};  // of the finite boxes
  for (std::size_t k = first_item; k < s.items.size(); ++k) {
    const WorkItem& item = s.items[k];
    edge_sum += item.edge_sum;
    for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], item.lo[a]), hi[a] = std::max(hi[a], item.hi[a]);
  }
  if (!(lo[0] <= hi[0])) lo = hi = {0, 0, 0};  // nothing to grid
  const double n_tris = static_cast<double>(std::max<std::size_t>(1, s.tris.size()));
  s.cell = cell_size_mm > 0.0 ? cell_size_mm : 2.0 * edge_sum / n_tris;
  if (!(s.cell > 0.0) || !std::isfinite(s.cell)) s.cell = 1.0;
  for (int a = 0; a < 3; ++a) s.cell = std::max(s.cell, (hi[a] - lo[a]) / (kMaxCellsPerAxis - 1));
  s.inv_cell = 1.0 / s.cell;
  s.origin = lo;
  s.nx = s.coord(hi[0], 0) + 1;
  s.ny = s.coord(hi[1], 1) + 1;
}

//! `reuse`: the bucket count and the parts stay those of the previous detect (whose grid is kept).
void set_buckets(Scratch& s, std::size_t first_item, int threads, bool reuse) {
  s.oversized.clear();
  for (std::size_t i = 0; i < s.tris.size(); ++i)
    if ((s.tris[i].flags & (kOversized | kDegenerate)) == kOversized)
      s.oversized.push_back(static_cast<std::int32_t>(i));
  if (!reuse) {
    std::size_t potential = 0;
    for (std::size_t k = first_item; k < s.items.size(); ++k) potential += s.items[k].potential;
    // About 30 entries share a cell at the automatic cell size: a quarter bucket per entry keeps collisions rare.
    s.buckets = std::max(kChunk, std::bit_ceil(std::max<std::size_t>(potential / 4, 1)));
    s.parts_count = static_cast<std::size_t>(resolve_threads(threads, static_cast<std::int64_t>(s.buckets / kChunk)));
    s.slab_owner.resize(s.buckets / kChunk);
    s.slab_local.resize(s.buckets / kChunk);
    for (std::size_t slab = 0; slab < s.slab_owner.size(); ++slab) {
      s.slab_owner[slab] = static_cast<std::uint32_t>(slab % s.parts_count);
      s.slab_local[slab] = static_cast<std::uint32_t>(slab / s.parts_count);
    }
  }
  if (!s.all_active) {
    s.wanted_bucket.assign(s.buckets, 0);
    for (const Tri& t : s.tris)
      if ((t.flags & kActive) && !(t.flags & (kDegenerate | kOversized)))
        for (std::int32_t z = t.clo[2]; z <= t.chi[2]; ++z)
          for (std::int32_t y = t.clo[1]; y <= t.chi[1]; ++y)
            for (std::int32_t x = t.clo[0]; x <= t.chi[0]; ++x) s.wanted_bucket[s.bucket_of(x, y, z)] = 1;
  }
}

// ------------------------------------------------------------------ the search

struct Search {
  Scratch& s;
  const std::vector<GuardMesh>& meshes;
  const std::vector<std::vector<std::uint8_t>>* active;
  bool self = true, between = true;
  //! The grid of the previous detect on the same meshes is kept: only active triangles (those whose vertices changed
  //! since) get new boxes and cells, in that grid's cell size and origin; the others only lose kActive.
  bool reuse = false;

  //! Exact test of tris i < j (not settled by a certificate), appended to item.pairs when they meet.
  void test(std::size_t i, std::size_t j, WorkItem& item) const {
    const Tri &a = s.tris[i], &b = s.tris[j];
    const auto& XA = meshes[static_cast<std::size_t>(a.mesh)].positions_lps_mm;
    const auto& XB = meshes[static_cast<std::size_t>(b.mesh)].positions_lps_mm;
    if (a.mesh == b.mesh && share_certified(a.v, b.v, s.certified[static_cast<std::size_t>(a.mesh)].data())) return;
    const bool meet = a.mesh == b.mesh ? faces_of_one_mesh_meet(XA, a.v, b.v)
                                       : triangles_meet(P3(XA[a.v[0]]), P3(XA[a.v[1]]), P3(XA[a.v[2]]), P3(XB[b.v[0]]),
                                                        P3(XB[b.v[1]]), P3(XB[b.v[2]]));
    if (meet) item.pairs.push_back({a.mesh, a.index, b.mesh, b.index});
  }
  void stars(WorkItem& item) const {
    const std::size_t m = static_cast<std::size_t>(item.mesh);
    const auto &first = s.fan_first[m], &fan = s.fan[m];
    auto& cert = s.certified[m];
    for (std::size_t v = item.begin; v < item.end; ++v)
      if (cert[v] == kStarWanted)
        cert[v] = star_certified(meshes[m].positions_lps_mm, meshes[m].triangles, fan.data() + first[v],
                                 first[v + 1] - first[v], static_cast<std::int32_t>(v));
  }
  void oversized(WorkItem& item) const {
    const std::size_t o = item.begin;
    const Tri& to = s.tris[o];
    for (std::size_t j = 0; j < s.tris.size(); ++j) {
      const Tri& t = s.tris[j];
      if (j == o || (t.flags & kDegenerate) || ((t.flags & kOversized) && j < o)) continue;  // oversized pairs once
      bool overlap = true;
      for (int a = 0; a < 3; ++a) overlap = overlap && to.lo[a] <= t.hi[a] && t.lo[a] <= to.hi[a];
      if (!overlap || !((to.flags | t.flags) & kActive) || !(to.mesh == t.mesh ? self : between)) continue;
      ++item.candidates;
      test(std::min(j, o), std::max(j, o), item);
    }
  }
  //! Boxes pass over triangles [begin, end) of `mesh`: vertices, flags, boxes; the item's edge sum and bounds.
  void boxes(WorkItem& item) const {
    const std::size_t m = static_cast<std::size_t>(item.mesh);
    const auto& X = meshes[m].positions_lps_mm;
    for (std::size_t i = item.begin; i < item.end; ++i) {
      Tri& t = s.tris[s.mesh_first[m] + i];
      if (reuse && (*active)[m][i] == 0) {
        t.flags &= static_cast<std::uint8_t>(~kActive);
        continue;
      }
      t.v = meshes[m].triangles[i];
      t.mesh = item.mesh;
      t.index = static_cast<std::int32_t>(i);
      const Vec3 &p0 = X[t.v[0]], &p1 = X[t.v[1]], &p2 = X[t.v[2]];
      t.flags = (active == nullptr || (*active)[m][i] != 0) ? kActive : 0;
      if (CGAL::collinear(P3(p0), P3(p1), P3(p2))) t.flags |= kDegenerate;
      for (int a = 0; a < 3; ++a) {
        t.lo[a] = round_float(std::min({p0[a], p1[a], p2[a]}), false);
        t.hi[a] = round_float(std::max({p0[a], p1[a], p2[a]}), true);
        if (!std::isfinite(t.lo[a]) || !std::isfinite(t.hi[a])) t.flags |= kOversized;  // beyond the float range
      }
      item.edge_sum += norm(p1 - p0);
      for (int a = 0; a < 3 && !(t.flags & (kDegenerate | kOversized)); ++a) {
        item.lo[a] = std::min<double>(item.lo[a], t.lo[a]);
        item.hi[a] = std::max<double>(item.hi[a], t.hi[a]);
      }
    }
  }
  //! Cells pass: cell ranges, too many cells = oversized; the item's entry count.
  void cells(WorkItem& item) const {
    const std::size_t base = s.mesh_first[static_cast<std::size_t>(item.mesh)];
    for (std::size_t i = base + item.begin; i < base + item.end; ++i) {
      Tri& t = s.tris[i];
      if ((t.flags & kDegenerate) || (reuse && !(t.flags & kActive))) continue;
      double n = 1;
      for (int a = 0; a < 3 && !(t.flags & kOversized); ++a) {
        t.clo[a] = s.coord(t.lo[a], a);
        t.chi[a] = s.coord(t.hi[a], a);
        n *= t.chi[a] - t.clo[a] + 1;
      }
      if (n > kMaxCellsPerTriangle) t.flags |= kOversized;
      if (!(t.flags & kOversized)) item.potential += static_cast<std::size_t>(n);
    }
  }
  //! Enumeration pass: the grid entries of triangles [begin, end) of `mesh`, into one record list per part (with some
  //! triangles inactive, only those of buckets holding an active triangle's cell: all the pairs need).
  void enumerate(WorkItem& item) const {
    const std::size_t base = s.mesh_first[static_cast<std::size_t>(item.mesh)], parts = s.parts_count;
    const std::uint8_t* wanted = s.all_active ? nullptr : s.wanted_bucket.data();
    std::vector<Record>* out = s.records.data() + item.block * parts;
    for (std::size_t p = 0; p < parts; ++p) out[p].clear();
    for (std::size_t i = base + item.begin; i < base + item.end; ++i) {
      const Tri& t = s.tris[i];
      if (t.flags & (kDegenerate | kOversized)) continue;
      for (std::int32_t z = t.clo[2]; z <= t.chi[2]; ++z)
        for (std::int32_t y = t.clo[1]; y <= t.chi[1]; ++y)
          for (std::int32_t x = t.clo[0]; x <= t.chi[0]; ++x) {
            const std::uint64_t b = s.bucket_of(x, y, z), slab = b / kChunk;
            if (!wanted || wanted[b])
              out[s.slab_owner[slab]].push_back({pack(x, y, z), static_cast<std::uint32_t>(i),
                                                 static_cast<std::uint32_t>(s.slab_local[slab] * kChunk + b % kChunk)});
          }
    }
  }
  //! Part `begin` of the grid: its records counting-sorted by bucket (stable: triangle order within a bucket), the
  //! entry arrays filled in that order, then the pairs of every bucket.
  void buckets(WorkItem& item) const {
    const std::size_t part = item.begin, parts = s.parts_count, blocks = s.records.size() / parts;
    GridPart& g = s.parts[part];
    const std::size_t nb = (s.buckets / kChunk + parts - 1) / parts * kChunk;
    g.begin.assign(nb + 1, 0);
    std::size_t n = 0;
    for (std::size_t k = 0; k < blocks; ++k)
      for (const Record& r : s.records[k * parts + part]) ++g.begin[r.bucket + 1], ++n;
    for (std::size_t b = 0; b < nb; ++b) g.begin[b + 1] += g.begin[b];
    g.resize(n);
    g.order.resize(n);
    g.cursor.assign(g.begin.begin(), g.begin.end() - 1);
    for (std::size_t k = 0; k < blocks; ++k)
      for (const Record& r : s.records[k * parts + part]) g.order[g.cursor[r.bucket]++] = &r;
    constexpr std::uint64_t kMask21 = (1u << 21) - 1;
    for (std::size_t e = 0; e < n; ++e) {
      const Record& r = *g.order[e];
      const Tri& t = s.tris[r.tri];
      const std::uint8_t* cert = self ? s.certified[static_cast<std::size_t>(t.mesh)].data() : nullptr;
      const bool certified = cert && cert[t.v[0]] == 1 && cert[t.v[1]] == 1 && cert[t.v[2]] == 1;
      const auto x = static_cast<std::int32_t>(r.key >> 42), y = static_cast<std::int32_t>((r.key >> 21) & kMask21),
                 z = static_cast<std::int32_t>(r.key & kMask21);
      const std::int32_t mask = (x == t.clo[0]) | (y == t.clo[1]) << 1 | (z == t.clo[2]) << 2;
      g.bits[e] = mask | ((t.flags & kActive) ? kActiveBit : 0) | (certified ? 0 : kUncertifiedBit);
      g.key0[e] = static_cast<std::int32_t>(r.key & 0xffffffffu), g.key1[e] = static_cast<std::int32_t>(r.key >> 32);
      g.lx[e] = t.lo[0], g.ly[e] = t.lo[1], g.lz[e] = t.lo[2], g.hx[e] = t.hi[0], g.hy[e] = t.hi[1], g.hz[e] = t.hi[2];
      g.v0[e] = t.v[0], g.v1[e] = t.v[1], g.v2[e] = t.v[2], g.mesh[e] = t.mesh;
      g.tri[e] = r.tri;
    }
    for (std::size_t b = 0; b < nb; ++b)
      if (g.begin[b + 1] - g.begin[b] >= 2) pairs_in_bucket(g, g.begin[b], g.begin[b + 1], item);
  }
  //! All pairs of the entries [e0, e1) of one bucket. The partner loop is branch-free: same cell, this cell holds the
  //! low corner of the boxes' intersection, one is active, the kind (self / between) is wanted, the boxes overlap,
  //! and they are not two triangles of one mesh sharing a vertex when all their stars are certified; the few that
  //! pass get exact tests.
  void pairs_in_bucket(GridPart& g, std::size_t e0, std::size_t e1, WorkItem& item) const {
    const std::int32_t want_self = self, want_between = between;
    const float *lx = g.lx.data(), *ly = g.ly.data(), *lz = g.lz.data();
    const float *hx = g.hx.data(), *hy = g.hy.data(), *hz = g.hz.data();
    const std::int32_t *k0 = g.key0.data(), *k1 = g.key1.data(), *v0 = g.v0.data(), *v1 = g.v1.data();
    const std::int32_t *v2 = g.v2.data(), *mesh = g.mesh.data(), *cbits = g.bits.data();
    std::int32_t* needs = g.need.data();
    for (std::size_t p = e0; p + 1 < e1; ++p) {
      const float alx = lx[p], aly = ly[p], alz = lz[p], ahx = hx[p], ahy = hy[p], ahz = hz[p];
      const std::int32_t a0 = v0[p], a1 = v1[p], a2 = v2[p], am = mesh[p], ab = cbits[p], ak0 = k0[p], ak1 = k1[p];
      std::int32_t count = 0, any = 0;
      for (std::size_t q = p + 1; q < e1; ++q) {
        const std::int32_t bits = ab | cbits[q];
        const std::int32_t base = (k0[q] == ak0) & (k1[q] == ak1) & ((bits & 7) == 7) & ((bits & kActiveBit) != 0) &
                                  (lx[q] <= ahx) & (alx <= hx[q]) & (ly[q] <= ahy) & (aly <= hy[q]) & (lz[q] <= ahz) &
                                  (alz <= hz[q]);
        const std::int32_t same = mesh[q] == am;
        const std::int32_t kind = base & ((same & want_self) | ((1 - same) & want_between));
        const std::int32_t shares =
            same & ((v0[q] == a0) | (v0[q] == a1) | (v0[q] == a2) | (v1[q] == a0) | (v1[q] == a1) | (v1[q] == a2) |
                    (v2[q] == a0) | (v2[q] == a1) | (v2[q] == a2));
        const std::int32_t need = kind & ((1 - shares) | ((bits & kUncertifiedBit) != 0));
        count += kind;
        any |= need;
        needs[q] = need;
      }
      item.candidates += count;
      if (any)
        for (std::size_t q = p + 1; q < e1; ++q)
          if (needs[q]) test(g.tri[p], g.tri[q], item);
    }
  }
};

//! Runs items [first, end) on the workers.
void run_items(Scratch& s, std::size_t first, int threads, const Search& search) {
  std::atomic<std::size_t> next{first};
  std::atomic<bool> stop{false};
  const std::size_t n = s.items.size();
  run_workers(resolve_threads(threads, static_cast<std::int64_t>(n - first)), stop, [&](int) {
    for (std::size_t i = next++; i < n && !stop; i = next++) (search.*s.items[i].run)(s.items[i]);
  });
}

//! `fans_built`: s.fan_first / s.fan already hold the meshes' incident triangles. `reuse`: the previous detect ran on
//! the same meshes and scratch, and only the `active` triangles' vertices changed since (the grid is kept, see
//! Search::reuse); the pairs are the same as without it.
IntersectionQueryResult detect(Scratch& s, const std::vector<GuardMesh>& meshes, const IntersectionQueryOptions& o,
                               const std::vector<std::vector<std::uint8_t>>* active, bool fans_built, bool reuse) {
  IntersectionQueryResult result;
  const Search search{s, meshes, active, o.self, o.between, reuse && active != nullptr};
  // Phase 1: star certificates.
  s.items.clear();
  s.certified.clear();
  if (o.self) {
    if (!fans_built) build_fans(s, meshes);
    s.certified.resize(meshes.size());
    for (std::size_t m = 0; m < meshes.size(); ++m) s.certified[m].assign(meshes[m].positions_lps_mm.size(), 0);
    // Only the vertices of active triangles need stars: a wanted pair has an active triangle, and the vertices it
    // shares are that triangle's (a vertex left uncertified only costs exact tests).
    for (std::size_t m = 0; m < meshes.size(); ++m) {
      const auto& tris = meshes[m].triangles;
      for (std::size_t t = 0; t < tris.size(); ++t)
        if (active == nullptr || (*active)[m][t])
          for (std::int32_t v : tris[t]) s.certified[m][static_cast<std::size_t>(v)] = kStarWanted;
      for (std::size_t v = 0, n = meshes[m].positions_lps_mm.size(); v < n; v += kVerticesPerItem)
        s.items.push_back({&Search::stars, v, std::min(n, v + kVerticesPerItem), static_cast<std::int32_t>(m)});
    }
  }
  run_items(s, 0, o.threads, search);
  for (const auto& c : s.certified) result.certified_vertices += std::count(c.begin(), c.end(), 1);
  // Phase 2: one share of the buckets per worker, which builds its part of the grid and tests its pairs (each pair
  // in its low cell's bucket, so the pairs do not depend on the split), and the oversized triangles.
  // Phase 2: the grid, in passes over blocks of triangles (boxes; cells; entries, one record list per part), then
  // one share of the buckets per worker, which sorts its part of the grid and tests its pairs (each pair in its low
  // cell's bucket, so the pairs do not depend on the split), and the oversized triangles.
  std::size_t total = 0;
  s.mesh_first.assign(1, 0);
  for (const GuardMesh& M : meshes) s.mesh_first.push_back(total += M.triangles.size());
  s.tris.resize(total);
  s.all_active = active == nullptr;
  const std::size_t first = s.items.size();
  for (std::size_t m = 0; m < meshes.size(); ++m)
    for (std::size_t t = 0, n = meshes[m].triangles.size(); t < n; t += kTrisPerItem)
      s.items.push_back({&Search::boxes, t, std::min(n, t + kTrisPerItem), static_cast<std::int32_t>(m),
                         s.items.size() - first});
  const std::size_t blocks = s.items.size() - first;
  run_items(s, first, o.threads, search);
  if (!search.reuse) set_cell(s, o.cell_size_mm, first);
  for (std::size_t k = first; k < s.items.size(); ++k) s.items[k].run = &Search::cells;
  run_items(s, first, o.threads, search);
  set_buckets(s, first, o.threads, search.reuse);
  result.cell_size_mm = s.cell;
  if (o.self)
    for (const Tri& t : s.tris)
      if ((t.flags & kDegenerate) && (t.flags & kActive)) result.pairs.push_back({t.mesh, t.index, t.mesh, t.index});
  if (o.self || o.between) {
    const std::size_t parts = s.parts_count;
    if (s.parts.size() < parts) s.parts.resize(parts);
    if (s.records.size() != blocks * parts) s.records.resize(blocks * parts);
    for (std::size_t k = first; k < s.items.size(); ++k) s.items[k].run = &Search::enumerate;
    run_items(s, first, o.threads, search);
    const std::size_t pairs_first = s.items.size();
    for (std::size_t k = 0; k < parts; ++k) s.items.push_back({&Search::buckets, k, parts});
    for (std::int32_t t : s.oversized) s.items.push_back({&Search::oversized, static_cast<std::size_t>(t), 0});
    run_items(s, pairs_first, o.threads, search);
    for (const WorkItem& item : s.items) {
      result.pairs.insert(result.pairs.end(), item.pairs.begin(), item.pairs.end());
      result.candidates_tested += item.candidates;
    }
  }
  std::sort(result.pairs.begin(), result.pairs.end());
  result.truncated = result.pairs.size() > o.max_pairs;
  if (result.truncated) result.pairs.resize(o.max_pairs);
  return result;
}

//! The workspace of calls without one: kept per calling thread, as fresh pages cost more than the search.
GuardWorkspace& thread_workspace() {
  thread_local GuardWorkspace workspace;
  return workspace;
}

}  // namespace

IntersectionQueryResult find_intersecting_triangles(const std::vector<GuardMesh>& meshes,
                                                    const IntersectionQueryOptions& options,
                                                    GuardWorkspace* workspace) {
  validate(meshes, options.cell_size_mm, options.threads, "find_intersecting_triangles");
  return detect((workspace ? *workspace : thread_workspace()).scratch(), meshes, options, nullptr, false, false);
}

GuardResult revert_until_clean(const std::vector<GuardMesh>& before, std::vector<std::vector<Vec3>>& after,
                               const GuardOptions& options, GuardWorkspace* workspace) {
  const char* fn = "revert_until_clean";
  if (after.size() != before.size())
    throw InvalidInput(std::string(fn) + ": " + std::to_string(after.size()) + " meshes after, " +
                       std::to_string(before.size()) + " before");
  std::vector<GuardMesh> current(before.size());
  for (std::size_t m = 0; m < before.size(); ++m) {
    if (after[m].size() != before[m].positions_lps_mm.size())
      throw InvalidInput(std::string(fn) + ": mesh " + std::to_string(m) + " has " + std::to_string(after[m].size()) +
                         " positions after, " + std::to_string(before[m].positions_lps_mm.size()) + " before");
    current[m] = {before[m].triangles, after[m]};
  }
  validate(before, options.cell_size_mm, options.threads, fn);
  validate(current, options.cell_size_mm, options.threads, fn, false);  // the same triangle spans as `before`
  Scratch& s = (workspace ? *workspace : thread_workspace()).scratch();
  build_fans(s, current);  // incident triangles of the reverted vertices, and the stars of every detect below
  const auto &first = s.fan_first, &fan = s.fan;

  const IntersectionQueryOptions query{options.cell_size_mm, options.threads, options.self, options.between};
  GuardResult result;
  result.reverted.resize(before.size());
  result.reverted_between.resize(before.size());
  std::vector<std::vector<std::uint8_t>> active(before.size());
  auto moved = [&](std::size_t m, std::size_t v) { return after[m][v] != before[m].positions_lps_mm[v]; };
  auto any_moved = [&](std::size_t m, std::size_t t) {
    const Tri3& tri = before[m].triangles[t];
    return moved(m, tri[0]) || moved(m, tri[1]) || moved(m, tri[2]);
  };
  auto revert = [&](std::int32_t mesh, std::int32_t t) {
    const auto m = static_cast<std::size_t>(mesh);
    for (std::int32_t v : before[m].triangles[static_cast<std::size_t>(t)]) {
      if (!moved(m, v)) continue;
      const auto vs = static_cast<std::size_t>(v);
      after[m][vs] = before[m].positions_lps_mm[vs];
      result.reverted[m].push_back(v);
      for (std::int32_t k = first[m][vs]; k < first[m][vs + 1]; ++k) active[m][static_cast<std::size_t>(fan[m][k])] = 1;
    }
  };
  // First round: the triangles with a moved vertex. A pair of two unmoved triangles lies at `before`, which is
  // intersection-free (each call leaves it so), so it need not be tested; when every triangle moved, none is skipped.
  bool all_moved = true;
  for (std::size_t m = 0; m < before.size(); ++m) {
    active[m].assign(before[m].triangles.size(), 0);
    for (std::size_t t = 0; t < active[m].size(); ++t) all_moved &= (active[m][t] = any_moved(m, t)) != 0;
  }
  for (bool first_round = true;; first_round = false) {
    // Later rounds keep the first round's grid: only the triangles of reverted vertices (the active ones) changed.
    const IntersectionQueryResult found =
        detect(s, current, query, first_round && all_moved ? nullptr : &active, true, !first_round);
    if (first_round) result.pairs_found_first_round = static_cast<std::int64_t>(found.pairs.size());
    if (found.pairs.empty()) break;
    ++result.rounds;
    for (const TrianglePair& p : found.pairs)  // all vertices at `before`: the pair intersects in `before`
      if (!any_moved(p.mesh_a, p.tri_a) && !any_moved(p.mesh_b, p.tri_b))
        throw InternalError(
            std::string(fn) + ": the configuration before the step is not intersection-free: mesh " +
            std::to_string(p.mesh_a) + " triangle " + std::to_string(p.tri_a) +
            (p.mesh_a == p.mesh_b && p.tri_a == p.tri_b
                 ? " is degenerate"
                 : " and mesh " + std::to_string(p.mesh_b) + " triangle " + std::to_string(p.tri_b) + " intersect") +
            " with all their vertices at their before positions");
    for (std::size_t m = 0; m < before.size(); ++m) active[m].assign(before[m].triangles.size(), 0);
    for (const TrianglePair& p : found.pairs)  // contacts first: a vertex of a self pair too still counts as one
      if (p.mesh_a != p.mesh_b)
        for (const auto& [mesh, t] : {std::pair{p.mesh_a, p.tri_a}, std::pair{p.mesh_b, p.tri_b}}) {
          const auto m = static_cast<std::size_t>(mesh);
          for (std::int32_t v : before[m].triangles[static_cast<std::size_t>(t)])
            if (moved(m, v)) result.reverted_between[m].push_back(v);
        }
    for (const TrianglePair& p : found.pairs) {
      revert(p.mesh_a, p.tri_a);
      revert(p.mesh_b, p.tri_b);
    }
  }
  for (auto& r : result.reverted) {
    std::sort(r.begin(), r.end());
    result.total_reverted += static_cast<std::int64_t>(r.size());
  }
  for (auto& r : result.reverted_between) {
    std::sort(r.begin(), r.end());
    r.erase(std::unique(r.begin(), r.end()), r.end());
  }
  return result;
}

}  // namespace psm
