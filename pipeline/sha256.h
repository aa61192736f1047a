#pragma once
// SHA-256 (FIPS 180-4) for content hashes of inputs and outputs in report.json.
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

namespace psm {

class Sha256 {
 public:
  Sha256();
  void update(const void* data, std::size_t size);
  void update(std::string_view s) { update(s.data(), s.size()); }
  std::string hex_digest();  //!< finishes the hash; 64 lowercase hex digits

 private:
  void block(const std::uint8_t* p);
  std::uint32_t h_[8];
  std::uint8_t buf_[64];
  std::size_t buf_len_ = 0;
  std::uint64_t total_ = 0;
};

std::string sha256_hex(std::string_view data);
//! Hash of a file's bytes. \throw IoError when it cannot be read.
std::string sha256_file(const std::filesystem::path& file);
//! Hash of a folder: its regular files in sorted relative-path order, each as "path\0" + bytes.
std::string sha256_tree(const std::filesystem::path& folder);

}  // namespace psm
