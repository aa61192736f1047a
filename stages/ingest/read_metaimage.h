#pragma once
// MetaImage (.mha, .mhd) files read by psmesh itself, without ITK's MetaIO. MetaIO trusts its header: fuzzing found
// eight ways to crash it from a malformed file (divisions by zero, 2^63-byte allocations, strcpy overflows, a heap
// corruption, out-of-bounds reads), and each guard psmesh put in front of it was answered by the next finding. This
// reader parses the header strictly, checks every size against the files before it allocates, and reads the voxels
// itself (zlib for CompressedData). ITK's MetaIO still writes MetaImage files (write_volume), where the input is ours.
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "pipeline/volume.h"
#include "stages/ingest/read_exam.h"

namespace psm {

//! Deflate expands at most 1032:1 (RFC 1951: a 258-byte match costs at least 2 bits of a fixed Huffman block), so a
//! compressed stream shorter than 1/1032 of the bytes a header announces cannot hold them.
constexpr std::uint64_t kMaxDeflateRatio = 1032;

//! A MetaImage header as psmesh reads it: the fields it uses, already checked. Field names and order follow
//! MetaIO: a name, '=' (or ':'), a value; the header ends with its ElementDataFile line.
struct MetaImageHeader {
  int ndims = 0;
  std::vector<std::int64_t> dim_size;  //!< ndims sizes, each >= 1
  Grid grid;                           //!< the first three axes: size, spacing, origin (Offset), direction
  std::string element_type;            //!< MET_SHORT, MET_FLOAT, ...
  int element_bytes = 0;
  bool big_endian = false;   //!< BinaryDataByteOrderMSB / ElementByteOrderMSB
  bool compressed = false;   //!< CompressedData: one zlib or gzip stream
  std::int64_t compressed_size = -1;  //!< CompressedDataSize, -1 when absent (the rest of the data file)
  std::int64_t header_size = 0;       //!< HeaderSize: bytes skipped in each data file, -1: data at the file's end
  std::string data_file;              //!< ElementDataFile's value
  std::uint64_t header_bytes = 0;     //!< bytes up to and including the ElementDataFile line (a LIST of slice
                                      //!< files follows it)
};

//! Parses the header at the start of `text` (the file's first bytes). `shown` names the file in messages.
//! \throw IoError (not a MetaImage header: a line that is not "Name = Value", a duplicated or malformed field, no
//! ElementDataFile line), InvalidExam (not one scalar 3-D volume, bad spacing, unknown ElementType)
MetaImageHeader parse_metaimage_header(std::string_view text, const std::filesystem::path& shown, const char* what);

//! A MetaImage file's voxels converted to T, with the stored type's name as ITK gives it ("short", "float", ...).
template <class T>
struct MetaImageRead {
  Image<T> image;
  std::string stored_pixel_type;
};

//! Reads `file` (header, then the voxels from ElementDataFile: LOCAL, a file next to the header, a LIST of slice
//! files or a "name%03d.raw first last step" pattern). `check` runs on the grid before any voxel is allocated.
//! \throw IoError (unreadable, truncated, corrupt compressed data, missing data files), InvalidExam (see above)
template <class T>
MetaImageRead<T> read_metaimage(const std::filesystem::path& file, const char* what, const ExamHeaderCheck& check);

extern template MetaImageRead<float> read_metaimage<float>(const std::filesystem::path&, const char*,
                                                           const ExamHeaderCheck&);
extern template MetaImageRead<std::uint8_t> read_metaimage<std::uint8_t>(const std::filesystem::path&, const char*,
                                                                         const ExamHeaderCheck&);

}  // namespace psm
