#include "export/png.h"

#include <zlib.h>

#include <cstdlib>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "pipeline/errors.h"
#include "pipeline/sys_error.h"

namespace psm {
namespace {

int paeth(int a, int b, int c) {
  const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
  return pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
}

void put_u32(std::string& s, std::uint32_t v) {
  for (int shift = 24; shift >= 0; shift -= 8) s += static_cast<char>((v >> shift) & 0xff);
}

void put_chunk(std::string& out, const char* type, const std::string& data) {
  put_u32(out, static_cast<std::uint32_t>(data.size()));
  const std::string body = std::string(type, 4) + data;
  out += body;
  put_u32(out, static_cast<std::uint32_t>(
                   crc32(0, reinterpret_cast<const Bytef*>(body.data()), static_cast<uInt>(body.size()))));
}

}  // namespace

std::string encode_png(const RgbImage& image) {
  const std::size_t stride = 3 * static_cast<std::size_t>(image.width);
  std::string raw;
  raw.reserve(static_cast<std::size_t>(image.height) * (1 + stride));
  std::string candidate(stride, '\0'), best;
  const std::vector<std::uint8_t> zero(stride, 0);
  for (int y = 0; y < image.height; ++y) {
    const std::uint8_t* row = image.rgb.data() + static_cast<std::size_t>(y) * stride;
    const std::uint8_t* up = y > 0 ? row - stride : zero.data();
    long best_sum = std::numeric_limits<long>::max();
    int best_type = 0;
    for (int type = 0; type <= 4; ++type) {
      long sum = 0;
      for (std::size_t i = 0; i < stride; ++i) {
        const int a = i >= 3 ? row[i - 3] : 0, b = up[i], c = i >= 3 ? up[i - 3] : 0;
        const int pred = type == 0 ? 0 : type == 1 ? a : type == 2 ? b : type == 3 ? (a + b) / 2 : paeth(a, b, c);
        const auto v = static_cast<std::uint8_t>(row[i] - pred);
        candidate[i] = static_cast<char>(v);
        sum += v < 128 ? v : 256 - v;
      }
      if (sum < best_sum) best_sum = sum, best_type = type, best = candidate;
    }
    raw += static_cast<char>(best_type);
    raw += best;
  }
  uLongf packed_size = compressBound(static_cast<uLong>(raw.size()));
  std::string packed(packed_size, '\0');
  if (compress2(reinterpret_cast<Bytef*>(packed.data()), &packed_size, reinterpret_cast<const Bytef*>(raw.data()),
                static_cast<uLong>(raw.size()), 9) != Z_OK)
    throw OutputError("encode_png: zlib cannot compress a " + std::to_string(image.width) + " x " +
                      std::to_string(image.height) + " image");
  packed.resize(packed_size);
  std::string png = "\x89PNG\r\n\x1a\n";
  std::string ihdr;
  put_u32(ihdr, static_cast<std::uint32_t>(image.width));
  put_u32(ihdr, static_cast<std::uint32_t>(image.height));
  ihdr += std::string("\x08\x02\x00\x00\x00", 5);  // 8-bit, RGB, deflate, adaptive filtering, no interlace
  put_chunk(png, "IHDR", ihdr);
  put_chunk(png, "IDAT", packed);
  put_chunk(png, "IEND", "");
  return png;
}

void write_png(const RgbImage& image, const std::filesystem::path& file) {
  const std::string png = encode_png(image);
  errno = 0;
  std::ofstream out(file, std::ios::binary);
  out.write(png.data(), static_cast<std::streamsize>(png.size()));
  out.close();
  if (!out) throw OutputError("cannot write " + file.string() + ": " + system_reason());
}

}  // namespace psm
