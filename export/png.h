#pragma once
// Minimal PNG encoder (8-bit RGB, zlib-compressed) for QA pictures.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace psm {

struct RgbImage {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;  //!< row-major, 3 bytes a pixel, top row first

  RgbImage() = default;
  RgbImage(int w, int h) : width(w), height(h), rgb(static_cast<std::size_t>(w) * h * 3, 0) {}
  void set(int x, int y, std::uint8_t r, std::uint8_t g, std::uint8_t b) {
    if (x < 0 || y < 0 || x >= width || y >= height) return;
    const std::size_t o = (static_cast<std::size_t>(y) * width + x) * 3;
    rgb[o] = r, rgb[o + 1] = g, rgb[o + 2] = b;
  }
};

//! The image as a PNG file's bytes (8-bit RGB, zlib level 9, each row filtered with the PNG filter of least absolute
//! sum): the same image always gives the same bytes. \throw OutputError when zlib fails.
std::string encode_png(const RgbImage& image);

//! encode_png into `file`. \throw OutputError when it cannot be written.
void write_png(const RgbImage& image, const std::filesystem::path& file);

}  // namespace psm
