// Quad-sphere construction. Cells are addressed by integer coordinates on the cube [-side, side]^3: a cell centre has
// one coordinate equal to +-side (its face) and the other two odd offsets from -side in (-side, side); the grid points
// between cells have all coordinates of the parity of side. Neighbours, rings and triangles are all derived from
// these integer coordinates, so the construction is exact; only the projection onto the sphere uses floating point.
#include "stages/segment/quad_sphere.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

#include "pipeline/errors.h"

namespace psm {
namespace {

using ICoord = std::array<int, 3>;

struct CellIndex {
  int side;

  int face_axis(const ICoord& c) const {
    for (int k = 0; k < 3; ++k)
      if (std::abs(c[k]) == side) return k;
    return -1;
  }
  bool valid(const ICoord& c) const {
    int on_face = 0;
    for (int k = 0; k < 3; ++k) {
      if (std::abs(c[k]) == side) {
        ++on_face;
      } else if (std::abs(c[k]) > side - 1 || (c[k] + side - 1) % 2 != 0) {
        return false;
      }
    }
    return on_face == 1;
  }
  std::int32_t id(const ICoord& c) const {
    const int a = face_axis(c);
    const int f = 2 * a + (c[a] > 0 ? 1 : 0);
    const int i = (c[(a + 1) % 3] + side - 1) / 2;
    const int j = (c[(a + 2) % 3] + side - 1) / 2;
    return static_cast<std::int32_t>((f * side + i) * side + j);
  }
  ICoord coord(std::int32_t id) const {
    const int f = id / (side * side);
    const int i = (id / side) % side;
    const int j = id % side;
    const int a = f / 2;
    ICoord c{};
    c[a] = (f % 2 == 1) ? side : -side;
    c[(a + 1) % 3] = -side + 1 + 2 * i;
    c[(a + 2) % 3] = -side + 1 + 2 * j;
    return c;
  }
  //! The adjacent cell one step along tangent axis t (direction dir = +-1), folding over the cube edge if needed.
  ICoord step(const ICoord& c, int t, int dir) const {
    const int a = face_axis(c);
    ICoord q = c;
    q[t] += 2 * dir;
    if (std::abs(q[t]) > side) {
      q[t] = dir * side;
      q[a] = (c[a] > 0 ? 1 : -1) * (side - 1);
    }
    return q;
  }
};

Vec3 project(const ICoord& c, int side) {
  // Equal-angle cube map: the cell centres are equally spaced in angle along each face axis.
  const int a = CellIndex{side}.face_axis(c);
  Vec3 p{};
  const double quarter_pi = std::numbers::pi / 4.0;
  p[a] = c[a] > 0 ? 1.0 : -1.0;
  for (int t : {(a + 1) % 3, (a + 2) % 3}) p[t] = std::tan(quarter_pi * c[t] / side);
  return (1.0 / norm(p)) * p;
}

Vec3 to_vec(const ICoord& c) { return {double(c[0]), double(c[1]), double(c[2])}; }

void build_rings(const CellIndex& cells, QuadSphere& s) {
  const int side = cells.side;
  const auto V = static_cast<std::int32_t>(s.unit_positions.size());
  s.rings.assign(3 * side, {});
  std::vector<int> slots_used(V, 0);
  for (std::int32_t v = 0; v < V; ++v) {
    const ICoord c = cells.coord(v);
    const int a = cells.face_axis(c);
    for (int r = 0; r < 2; ++r) {  // slot 0: ring around (a+1)%3, slot 1: around (a+2)%3
      const int axis = (a + 1 + r) % 3;
      s.rings[axis * side + (c[axis] + side - 1) / 2].push_back(v);
    }
  }
  s.ring_slots.assign(V, {});
  for (int axis = 0; axis < 3; ++axis) {
    const int b = (axis + 1) % 3, cc = (axis + 2) % 3;
    for (int k = 0; k < side; ++k) {
      const int ring = axis * side + k;
      auto& members = s.rings[ring];
      // Counter-clockwise about +e_axis: the ring is the perimeter of a square, so angular order is ring order.
      auto angle = [&](std::int32_t v) {
        const ICoord c = cells.coord(v);
        return std::atan2(double(c[cc]), double(c[b]));
      };
      std::sort(members.begin(), members.end(), [&](auto x, auto y) { return angle(x) < angle(y); });
      for (std::size_t p = 0; p < members.size(); ++p) {
        const std::int32_t v = members[p];
        const int a = cells.face_axis(cells.coord(v));
        const int slot = (axis == (a + 1) % 3) ? 0 : 1;
        s.ring_slots[v][slot] = RingSlot{ring, static_cast<std::int32_t>(p)};
        ++slots_used[v];
      }
    }
  }
  for (std::int32_t v = 0; v < V; ++v)
    if (slots_used[v] != 2) throw InternalError("make_quad_sphere: vertex " + std::to_string(v) + " not on two rings");
}

void build_neighbours(const CellIndex& cells, QuadSphere& s) {
  const auto V = static_cast<std::int32_t>(s.unit_positions.size());
  s.neighbours.assign(V, {});
  auto ring_step = [&](const RingSlot& slot, int dir) {
    const auto& ring = s.rings[slot.ring];
    const auto n = static_cast<std::int32_t>(ring.size());
    return ring[(slot.position + dir + n) % n];
  };
  for (std::int32_t v = 0; v < V; ++v) {
    auto& nb = s.neighbours[v];
    nb = {ring_step(s.ring_slots[v][0], -1), ring_step(s.ring_slots[v][1], -1), ring_step(s.ring_slots[v][0], +1),
          ring_step(s.ring_slots[v][1], +1)};
    const Vec3& p = s.unit_positions[v];
    if (dot(cross(s.unit_positions[nb[0]] - p, s.unit_positions[nb[1]] - p), p) < 0) std::swap(nb[1], nb[3]);
    // Cross-check against the integer construction: the ring neighbours must be the 4 adjacent cells.
    const ICoord c = cells.coord(v);
    const int a = cells.face_axis(c);
    std::array<std::int32_t, 4> expected{};
    int e = 0;
    for (int t : {(a + 1) % 3, (a + 2) % 3})
      for (int dir : {-1, 1}) expected[e++] = cells.id(cells.step(c, t, dir));
    auto sorted = nb;
    std::sort(sorted.begin(), sorted.end());
    std::sort(expected.begin(), expected.end());
    if (sorted != expected)
      throw InternalError("make_quad_sphere: ring neighbours of vertex " + std::to_string(v) + " are not its cells");
  }
}

void build_triangles(const CellIndex& cells, QuadSphere& s) {
  const int side = cells.side;
  s.triangles.reserve(12 * side * side - 4);
  for (int x = -side; x <= side; x += 2)
    for (int y = -side; y <= side; y += 2)
      for (int z = -side; z <= side; z += 2) {
        const ICoord g{x, y, z};
        if (cells.face_axis(g) < 0) continue;  // interior grid point
        std::vector<ICoord> around;
        for (int dx = -1; dx <= 1; ++dx)
          for (int dy = -1; dy <= 1; ++dy)
            for (int dz = -1; dz <= 1; ++dz) {
              const ICoord c{x + dx, y + dy, z + dz};
              if (cells.valid(c)) around.push_back(c);
            }
        // Counter-clockwise about the outward direction of g.
        const Vec3 n = (1.0 / norm(to_vec(g))) * to_vec(g);
        const Vec3 helper = std::abs(n[0]) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
        const Vec3 t1 = cross(n, helper);
        const Vec3 t2 = cross(n, t1);
        auto angle = [&](const ICoord& c) {
          const Vec3 d = to_vec(c) - to_vec(g);
          return std::atan2(dot(d, t2), dot(d, t1));
        };
        std::vector<std::pair<double, ICoord>> by_angle;  // each angle computed once (atan2 dominated the build)
        for (const ICoord& c : around) by_angle.emplace_back(angle(c), c);
        std::sort(by_angle.begin(), by_angle.end(),
                  [](const auto& p, const auto& q) { return p.first < q.first; });
        std::vector<std::int32_t> ids;
        for (const auto& [a, c] : by_angle) ids.push_back(cells.id(c));
        if (ids.size() == 3) {
          s.triangles.push_back({ids[0], ids[1], ids[2]});
        } else if (ids.size() == 4) {
          const auto& P = s.unit_positions;
          const bool split02 = norm(P[ids[0]] - P[ids[2]]) <= norm(P[ids[1]] - P[ids[3]]) * (1 + 1e-12);
          if (split02) {
            s.triangles.push_back({ids[0], ids[1], ids[2]});
            s.triangles.push_back({ids[0], ids[2], ids[3]});
          } else {
            s.triangles.push_back({ids[1], ids[2], ids[3]});
            s.triangles.push_back({ids[1], ids[3], ids[0]});
          }
        } else {
          throw InternalError("make_quad_sphere: grid point with " + std::to_string(ids.size()) + " cells");
        }
      }
}

}  // namespace

QuadSphere make_quad_sphere(int side) {
  if (side < 2 || side > 4096)
    throw InvalidInput("make_quad_sphere: side must be in [2, 4096], got " + std::to_string(side));
  const CellIndex cells{side};
  QuadSphere s;
  s.side = side;
  const std::int32_t V = 6 * side * side;
  s.unit_positions.resize(V);
  for (std::int32_t v = 0; v < V; ++v) s.unit_positions[v] = project(cells.coord(v), side);
  build_rings(cells, s);
  build_neighbours(cells, s);
  build_triangles(cells, s);
  return s;
}

std::vector<Vec3> place_sphere(const QuadSphere& sphere, const Vec3& centre_lps_mm, double radius_mm) {
  if (!all_finite(centre_lps_mm)) throw InvalidInput("place_sphere: centre is not finite");
  if (!std::isfinite(radius_mm) || radius_mm <= 0)
    throw InvalidInput("place_sphere: radius_mm must be finite and > 0, got " + std::to_string(radius_mm));
  std::vector<Vec3> out;
  out.reserve(sphere.unit_positions.size());
  for (const Vec3& u : sphere.unit_positions) out.push_back(centre_lps_mm + radius_mm * u);
  return out;
}

}  // namespace psm
