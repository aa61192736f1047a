#pragma once
// Native (little-endian, see the static_assert) binary fields appended to a byte string: the binary PLY and STL
// writers.
#include <bit>
#include <cstring>
#include <string>

namespace psm {

static_assert(std::endian::native == std::endian::little,
              "psmesh writes little-endian binary files from a little-endian host");

//! Appends the bytes of `v` (a trivially copyable number) to `out`.
template <class T>
void append_binary(std::string& out, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  out.append(b, sizeof(T));
}

}  // namespace psm
