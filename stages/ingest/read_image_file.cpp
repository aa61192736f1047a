// Reading NIfTI / NRRD files through ITK (MetaImage: read_metaimage.cpp) into psm::Exam. ITK translation unit
// (psmesh_itk).
#include <itkImageIOBase.h>
#include <itkImageIOFactory.h>
#include <stdlib.h>
#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <climits>
#include <cstdio>
#include <type_traits>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iostream>
#include <mutex>
#include <sstream>
#include <string_view>
#include <vector>

#include "pipeline/errors.h"
#include "stages/ingest/itk_io.h"
#include "stages/ingest/read_exam.h"
#include "stages/ingest/read_metaimage.h"

namespace psm {
namespace {

std::string format_of(const itk::ImageIOBase* io) {
  const std::string name = io->GetNameOfClass();
  if (name == "NiftiImageIO") return "nifti";
  if (name == "NrrdImageIO") return "nrrd";
  if (name == "MetaImageIO") return "metaimage";
  return name;
}

std::string lower_extension(const std::filesystem::path& p) {
  std::string name = p.filename().string();
  std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return std::tolower(c); });
  for (const char* ext : {".nii.gz", ".nii", ".nrrd", ".nhdr", ".mha", ".mhd"})
    if (name.size() >= std::string(ext).size() && name.ends_with(ext)) return ext;
  return p.extension().string();
}

void check_readable(const std::filesystem::path& file, const std::string& what) {
  std::error_code ec;
  if (!std::filesystem::exists(file, ec)) throw InputNotFound(what + " not found: " + file.string());
  if (!std::filesystem::is_regular_file(file, ec)) throw IoError(what + " is not a regular file: " + file.string());
  std::ifstream probe(file, std::ios::binary);
  if (!probe) throw IoError("cannot open " + what + " for reading (permissions?): " + file.string());
  if (std::filesystem::file_size(file, ec) == 0) throw IoError(what + " file is empty: " + file.string());
}

//! ITK's MetaIO and niftilib print diagnostics straight to std::cerr. While a file is read, std::cerr goes into a
//! buffer instead, so the user sees one psmesh error line (which carries the text when it helps).
class CerrCapture {
 public:
  CerrCapture() : old_(std::cerr.rdbuf(buffer_.rdbuf())) {}
  ~CerrCapture() { std::cerr.rdbuf(old_); }
  CerrCapture(const CerrCapture&) = delete;
  CerrCapture& operator=(const CerrCapture&) = delete;
  std::string text() const {
    std::string t = buffer_.str();
    for (char& c : t)
      if (c == '\n') c = ' ';
    return t;
  }

 private:
  std::ostringstream buffer_;
  std::streambuf* old_;
};

//! niftilib resolves "x.nii.gz" by its base name "x" and takes "x.nii" (or x.hdr/x.img) when that exists too, so a
//! folder holding both would silently give the other file's voxels. NIfTI files with such a sibling are read
//! through a symbolic link in a private temporary folder, where no sibling can be found.
class IsolatedPath {
 public:
  explicit IsolatedPath(const std::filesystem::path& file) : path_(file) {
    const std::string ext = lower_extension(file);
    if (ext != ".nii.gz" && ext != ".nii") return;
    std::string base = file.filename().string();
    base.resize(base.size() - ext.size());
    bool sibling = false;
    for (const char* other : {".nii", ".nii.gz", ".hdr", ".img", ".hdr.gz", ".img.gz"})
      sibling = sibling || (other != ext && std::filesystem::exists(file.parent_path() / (base + other)));
    if (!sibling) return;
    std::string templ = (std::filesystem::temp_directory_path() / "psmesh-nifti-XXXXXX").string();
    if (!::mkdtemp(templ.data())) return;
    dir_ = templ;
    std::error_code ec;
    std::filesystem::create_symlink(std::filesystem::absolute(file), dir_ / ("exam" + ext), ec);
    if (!ec) path_ = dir_ / ("exam" + ext);
  }
  ~IsolatedPath() {
    std::error_code ec;
    if (!dir_.empty()) std::filesystem::remove_all(dir_, ec);
  }
  IsolatedPath(const IsolatedPath&) = delete;
  IsolatedPath& operator=(const IsolatedPath&) = delete;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_, dir_;
};

//! ITK 5.2's NrrdIO formats its error messages into a 1 KiB stack buffer (biffMsgAddVL, vsprintf), and the message
//! about a field it cannot parse quotes the field's line: a 1000-character "encoding:" or unknown-field line smashes
//! the stack (found by fuzz_exam_nrrd). Field lines, split at '\r' or '\n' as NrrdIO does, are limited to 400
//! characters, ample for any real header; comments ('#') and "key:=value" lines, which it does not quote, are not.
void check_nrrd_line_lengths(const std::filesystem::path& file, const std::filesystem::path& shown, const std::string& what) {
  const std::string ext = lower_extension(shown);
  if (ext != ".nrrd" && ext != ".nhdr") return;
  constexpr std::size_t kMaxFieldLine = 400;
  std::ifstream in(file, std::ios::binary);
  std::string line;
  int number = 0;
  for (std::size_t read = 0; std::getline(in, line) && read < (std::size_t{1} << 24); read += line.size() + 1) {
    ++number;
    if (line.empty() || line == "\r") break;  // the blank line that ends the header
    for (std::size_t b = 0; b <= line.size();) {
      std::size_t e = line.find('\r', b);
      if (e == std::string::npos) e = line.size();
      const std::string_view piece = std::string_view(line).substr(b, e - b);
      if (piece.size() > kMaxFieldLine && piece.front() != '#' && piece.find(":=") == std::string_view::npos) {
        std::string head(piece.substr(0, 40));
        for (char& c : head)
          if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) >= 0x7f) c = '?';
        throw IoError(what + " " + shown.string() + " has an NRRD header line " + std::to_string(number) + " of " +
                      std::to_string(piece.size()) + " characters (at most " + std::to_string(kMaxFieldLine) +
                      " outside comments and key:=value lines): '" + head + "...'");
      }
      b = e + 1;
    }
  }
}

//! ITK's NRRD reader replaces a "nan" (unknown) spacing by 1 mm and reads on, which would put the organ in the wrong
//! place; psmesh refuses unknown, zero or negative spacings and zero-length space directions.
void check_nrrd_spacing(const std::filesystem::path& file, const std::filesystem::path& shown, const std::string& what) {
  const std::string ext = lower_extension(shown);
  if (ext != ".nrrd" && ext != ".nhdr") return;
  std::ifstream in(file, std::ios::binary);
  std::string line;
  while (std::getline(in, line) && !line.empty() && line != "\r") {
    const auto colon = line.find(':');
    if (colon == std::string::npos) continue;
    const std::string key = line.substr(0, colon);
    std::string value = line.substr(colon + 1);
    if (key == "spacings") {
      std::istringstream vs(value);
      std::string tok;
      int axis = 0;
      while (vs >> tok) {
        const double v = std::strtod(tok.c_str(), nullptr);
        if (!std::isfinite(v) || !(v > 0.0))
          throw InvalidExam(what + " has spacing " + tok + " mm along axis " + std::to_string(axis) +
                            " (must be finite and > 0): " + shown.string());
        ++axis;
      }
    } else if (key == "space directions") {
      int axis = 0;
      for (std::size_t open = value.find('('); open != std::string::npos; open = value.find('(', open + 1), ++axis) {
        const std::size_t close = value.find(')', open);
        std::string vec = value.substr(open + 1, close - open - 1);
        for (char& c : vec) c = c == ',' ? ' ' : c;
        std::istringstream vs(vec);
        double len2 = 0, x = 0;
        bool finite = true;
        std::string tok;
        while (vs >> tok) x = std::strtod(tok.c_str(), nullptr), finite = finite && std::isfinite(x), len2 += x * x;
        if (!finite || !(len2 > 0.0))
          throw InvalidExam(what + " has a zero or unknown space direction (spacing) along axis " + std::to_string(axis) +
                            ": " + shown.string());
      }
    }
  }
}

//! ITK's NIfTI reader takes the direction from the header's sform (sform_code > 0) or qform (quaternion and pixdim)
//! through an SVD that abort()s the process on a NaN or infinite entry (vnl's assert_finite). Those fields of a
//! NIfTI-1 header (either byte order) must be finite and of plausible size (|v| <= 1e12) before ITK reads it.
void check_nifti_geometry(const std::filesystem::path& file, const std::filesystem::path& shown, const std::string& what) {
  const std::string ext = lower_extension(shown);
  if (ext != ".nii" && ext != ".nii.gz") return;
  gzFile gz = gzopen(file.c_str(), "rb");  // reads plain files as they are, too
  if (!gz) throw IoError("cannot open " + shown.string());
  unsigned char head[348];
  const int got = gzread(gz, head, sizeof head);
  gzclose(gz);
  if (got < static_cast<int>(sizeof head)) return;  // too short: ITK's reader and check_nifti_length report it
  std::int32_t size = 0;
  std::memcpy(&size, head, 4);
  const auto size_swapped = static_cast<std::int32_t>(__builtin_bswap32(static_cast<std::uint32_t>(size)));
  bool swapped = false;
  if (size == 348) {
    swapped = false;
  } else if (size_swapped == 348) {
    swapped = true;
  } else if (size == 540 || size_swapped == 540) {
    return;  // NIfTI-2: another layout, left to ITK's own checks
  } else {
    // A damaged sizeof_hdr: niftilib still reads the header, taking the byte order from dim[0] (1..7), so do the same
    // (a fuzzed file with sizeof_hdr "\VVV" and a NaN in its srow aborted the process in vnl's SVD).
    std::uint16_t d0 = 0;
    std::memcpy(&d0, head + 40, 2);
    const std::uint16_t d0_swapped = __builtin_bswap16(d0);
    if (d0 >= 1 && d0 <= 7) swapped = false;
    else if (d0_swapped >= 1 && d0_swapped <= 7) swapped = true;
    else return;
  }
  auto f32 = [&](int off) {
    std::uint32_t bits;
    std::memcpy(&bits, head + off, 4);
    if (swapped) bits = __builtin_bswap32(bits);
    float v;
    std::memcpy(&v, &bits, 4);
    return v;
  };
  auto i16 = [&](int off) {
    std::uint16_t bits;
    std::memcpy(&bits, head + off, 2);
    if (swapped) bits = __builtin_bswap16(bits);
    return static_cast<std::int16_t>(bits);
  };
  auto require = [&](int off, int count, const char* field) {
    for (int i = 0; i < count; ++i) {
      const float v = f32(off + 4 * i);
      if (!std::isfinite(v) || std::abs(v) > 1e12f) {
        std::ostringstream s;
        s << what << " has a non-finite or implausible NIfTI " << field << "[" << i << "] = " << v
          << " (the orientation cannot be computed): " << shown.string();
        throw InvalidExam(s.str());
      }
    }
  };
  require(76, 4, "pixdim");  // qfac and the three spacings
  if (i16(252) != 0) require(256, 6, "quatern/qoffset");
  if (i16(254) != 0) require(280, 12, "srow");
}

//! ImageIO for `file` with its header read and checked before any voxel is allocated.
itk::ImageIOBase::Pointer open_checked(const std::filesystem::path& file, const std::filesystem::path& shown,
                                       const char* what) {
  itk_bridge::register_file_factories();
  auto io = itk::ImageIOFactory::CreateImageIO(file.c_str(), itk::IOFileModeEnum::ReadMode);
  if (!io)
    throw IoError(std::string(what) + " is not a readable NIfTI, NRRD or MetaImage file (" + lower_extension(shown) +
                  "): " + shown.string());
  io->SetFileName(file.string());
  check_nrrd_line_lengths(file, shown, what);
  check_nrrd_spacing(file, shown, what);
  check_nifti_geometry(file, shown, what);
  try {
    io->ReadImageInformation();
  } catch (const itk::ExceptionObject& e) {
    throw IoError(std::string(what) + " header cannot be read: " + shown.string() + ": " + itk_bridge::one_line(e));
  }
  const unsigned dims = io->GetNumberOfDimensions();
  if (dims < 3) {
    std::ostringstream s;
    s << what << " is a " << dims << "-D image, psmesh needs a 3-D volume: " << shown.string();
    throw InvalidExam(s.str());
  }
  for (unsigned a = 3; a < dims; ++a)
    if (io->GetDimensions(a) > 1)
      throw InvalidExam(std::string(what) + " is " + std::to_string(dims) + "-D with " +
                        std::to_string(io->GetDimensions(a)) + " samples along axis " + std::to_string(a) +
                        " (time series?): psmesh needs one 3-D volume: " + shown.string());
  if (io->GetComponentType() == itk::IOComponentEnum::UNKNOWNCOMPONENTTYPE)  // GetComponentSize() would throw
    throw InvalidExam(std::string(what) + " has an unknown voxel type: " + shown.string());
  if (io->GetNumberOfComponents() != 1)
    throw InvalidExam(std::string(what) + " has " + std::to_string(io->GetNumberOfComponents()) +
                      " components per voxel, psmesh needs scalar voxels: " + shown.string());
  for (unsigned a = 0; a < 3; ++a) {
    const double sp = io->GetSpacing(a);
    if (!std::isfinite(sp) || !(sp > 0.0)) {
      std::ostringstream s;
      s << what << " has spacing " << sp << " mm along axis " << a << " (must be finite and > 0): " << shown.string();
      throw InvalidExam(s.str());
    }
    if (io->GetDimensions(a) < 1) throw InvalidExam(std::string(what) + " has an empty axis: " + shown.string());
  }
  return io;
}


//! The ISIZE field of a gzip file's trailer: the uncompressed length modulo 2^32 (of the last member).
std::uint32_t gzip_trailer_size(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary | std::ios::ate);
  if (!in || in.tellg() < 18) return 0;
  in.seekg(-4, std::ios::end);
  unsigned char b[4] = {0, 0, 0, 0};
  in.read(reinterpret_cast<char*>(b), 4);
  return static_cast<std::uint32_t>(b[0]) | (static_cast<std::uint32_t>(b[1]) << 8) |
         (static_cast<std::uint32_t>(b[2]) << 16) | (static_cast<std::uint32_t>(b[3]) << 24);
}

//! niftilib fills a short read with whatever the buffer held, so truncated NIfTI files are caught here: the file (or
//! its decompressed stream) must hold vox_offset + the voxel bytes the header announces.
void check_nifti_length(const std::filesystem::path& file, const std::filesystem::path& shown, const std::string& what) {
  const std::string ext = lower_extension(shown);
  if (ext != ".nii" && ext != ".nii.gz") return;
  gzFile gz = gzopen(file.c_str(), "rb");  // reads plain files as they are, too
  if (!gz) throw IoError("cannot open " + shown.string());
  std::vector<char> head(352);
  const int got = gzread(gz, head.data(), static_cast<unsigned>(head.size()));
  // Voxel bytes as stored (bitpix x dims), not ITK's in-memory size: with scl_slope ITK reports float voxels.
  if (got < 348) {
    gzclose(gz);
    throw IoError(what + " is truncated or corrupt: " + shown.string() + " is shorter than a NIfTI header");
  }
  auto i32 = [&](int off) {
    std::int32_t v;
    std::memcpy(&v, head.data() + off, 4);
    return v;
  };
  auto i16 = [&](int off) {
    std::int16_t v;
    std::memcpy(&v, head.data() + off, 2);
    return v;
  };
  if (i32(0) != 348) {  // byte-swapped (or NIfTI-2) header: leave it to ITK's own checks
    gzclose(gz);
    return;
  }
  float vox_offset = 352.f;
  std::memcpy(&vox_offset, head.data() + 108, sizeof vox_offset);
  if (!(vox_offset >= 348.f && vox_offset < 1e9f)) vox_offset = 352.f;
  std::uint64_t voxels = 1;
  const int ndim = std::clamp<int>(i16(40), 1, 7);
  for (int a = 1; a <= ndim; ++a) voxels *= static_cast<std::uint64_t>(std::max<std::int16_t>(i16(40 + 2 * a), 1));
  const std::uint64_t need = static_cast<std::uint64_t>(vox_offset) +
                             voxels * static_cast<std::uint64_t>(std::max<std::int16_t>(i16(72), 8)) / 8;
  std::uint64_t have = got > 0 ? static_cast<std::uint64_t>(got) : 0;
  std::error_code ec;
  if (ext == ".nii") {
    have = std::filesystem::file_size(file, ec);
  } else if (gzip_trailer_size(file) == static_cast<std::uint32_t>(need) &&
             need / kMaxDeflateRatio <= std::filesystem::file_size(file, ec)) {
    // The gzip trailer's ISIZE (length mod 2^32) agrees, and deflate could expand the file that far: no need to
    // decompress the whole file twice. (A small file whose ISIZE matches a header announcing gigabytes modulo 2^32
    // is counted below, and refused as truncated.)
    have = need;
  } else {
    std::vector<char> buf(1 << 20);
    int n = 0;
    while ((n = gzread(gz, buf.data(), static_cast<unsigned>(buf.size()))) > 0) have += static_cast<std::uint64_t>(n);
    int err = Z_OK;
    gzerror(gz, &err);
    if (n < 0 || err != Z_OK) {
      gzclose(gz);
      throw IoError(what + " is not a valid gzip stream (truncated or corrupt?): " + shown.string());
    }
  }
  gzclose(gz);
  if (have < need)
    throw IoError(what + " is truncated or corrupt: " + shown.string() + " holds " + std::to_string(have) +
                  " bytes of image data and header, its header announces " + std::to_string(need));
}

//! Stored components of type S converted to T.
template <class S, class T>
void convert(const std::vector<char>& raw, std::vector<T>& out) {
  const auto* src = reinterpret_cast<const S*>(raw.data());
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = static_cast<T>(src[i]);
}

//! The voxels of the whole 3-D image, read by the ImageIO straight into the result (float files) or through one
//! buffer of the stored type (others): no ITK image in between, so the peak is the result plus the stored data.
template <class T>
Image<T> read_voxels(const std::filesystem::path& shown, itk::ImageIOBase* io, const char* what,
                     const ExamHeaderCheck& check) {
  Image<T> out;
  Grid& g = out.grid;
  const unsigned dims = io->GetNumberOfDimensions();
  itk::ImageIORegion region(dims);
  for (unsigned a = 0; a < dims; ++a) {
    region.SetIndex(a, 0);
    region.SetSize(a, io->GetDimensions(a));
  }
  io->SetIORegion(region);
  for (unsigned a = 0; a < 3; ++a) {
    g.size[a] = static_cast<std::int64_t>(io->GetDimensions(a));
    g.origin_mm[a] = io->GetOrigin(a);
    g.spacing_mm[a] = io->GetSpacing(a);
    const auto column = io->GetDirection(a);
    for (unsigned r = 0; r < 3; ++r) g.direction[r][a] = r < column.size() ? column[r] : (r == a ? 1.0 : 0.0);
  }
  // Sizes beyond int64 or whose product overflows (NRRD and MetaImage sizes are 64-bit): Grid::voxel_count(), the
  // header check's estimate and the allocation below would wrap, and a small buffer would take a large read.
  std::int64_t voxels = 1;
  for (unsigned a = 0; a < 3; ++a)
    if (io->GetDimensions(a) > (itk::SizeValueType{1} << 40) ||
        __builtin_mul_overflow(voxels, g.size[a], &voxels) || voxels > (std::int64_t{1} << 40))
      throw InvalidExam(std::string(what) + " header announces " + std::to_string(io->GetDimensions(0)) + " x " +
                        std::to_string(io->GetDimensions(1)) + " x " + std::to_string(io->GetDimensions(2)) +
                        " voxels (more than 2^40): " + shown.string());
  if (check) {
    validate_grid(g, (std::string(what) + " " + shown.string()).c_str());
    check(g, static_cast<int>(io->GetComponentSize()));
  }
  out.voxels.resize(static_cast<std::size_t>(g.voxel_count()));
  using C = itk::IOComponentEnum;
  const C type = io->GetComponentType();
  try {
    if ((type == C::FLOAT && std::is_same_v<T, float>) || (type == C::UCHAR && std::is_same_v<T, std::uint8_t>)) {
      io->Read(out.voxels.data());
      return out;
    }
    std::vector<char> raw(io->GetImageSizeInBytes());
    if (raw.size() != out.voxels.size() * io->GetComponentSize())
      throw IoError(std::string(what) + " has " + std::to_string(raw.size()) + " bytes of voxels for " +
                    std::to_string(out.voxels.size()) + " voxels: " + shown.string());
    io->Read(raw.data());
    switch (type) {
      case C::UCHAR: convert<std::uint8_t>(raw, out.voxels); break;
      case C::CHAR: convert<std::int8_t>(raw, out.voxels); break;
      case C::USHORT: convert<std::uint16_t>(raw, out.voxels); break;
      case C::SHORT: convert<std::int16_t>(raw, out.voxels); break;
      case C::UINT: convert<std::uint32_t>(raw, out.voxels); break;
      case C::INT: convert<std::int32_t>(raw, out.voxels); break;
      case C::ULONG: convert<unsigned long>(raw, out.voxels); break;
      case C::LONG: convert<long>(raw, out.voxels); break;
      case C::ULONGLONG: convert<unsigned long long>(raw, out.voxels); break;
      case C::LONGLONG: convert<long long>(raw, out.voxels); break;
      case C::FLOAT: convert<float>(raw, out.voxels); break;
      case C::DOUBLE: convert<double>(raw, out.voxels); break;
      default:
        throw InvalidExam(std::string(what) + " has an unsupported voxel type " +
                          itk::ImageIOBase::GetComponentTypeAsString(type) + ": " + shown.string());
    }
  } catch (const itk::ExceptionObject& e) {
    throw IoError(std::string(what) + " cannot be read (truncated or corrupt?): " + shown.string() + ": " +
                  itk_bridge::one_line(e));
  }
  return out;
}

Modality guess_modality(const Volume& v) {
  // CT stores Hounsfield units, with air at about -1000; MR intensities are non-negative.
  const float lo = v.voxels.empty() ? 0.f : *std::min_element(v.voxels.begin(), v.voxels.end());
  return lo < -500.f ? Modality::CT : Modality::MR;
}

//! A file read with every psmesh check: exists, header sane, sizes match the file, no sibling confusion, and ITK's
//! own chatter captured.
template <class T>
struct Loaded {
  Image<T> image;
  std::string format, stored_pixel_type;
};

template <class T>
Loaded<T> load_checked(const std::filesystem::path& given, const char* what, const ExamHeaderCheck& check = {}) {
  check_readable(given, what);
  if (const std::string ext = lower_extension(given); ext == ".mha" || ext == ".mhd") {
    MetaImageRead<T> meta = read_metaimage<T>(given, what, check);  // psmesh's own reader, not MetaIO
    Loaded<T> out;
    out.image = std::move(meta.image);
    out.stored_pixel_type = std::move(meta.stored_pixel_type);
    out.format = "metaimage";
    return out;
  }
  const IsolatedPath isolated(given);
  const std::filesystem::path& file = isolated.path();
  const CerrCapture quiet;
  try {
    auto io = open_checked(file, given, what);
    check_nifti_length(file, given, what);
    Loaded<T> out;
    out.stored_pixel_type = itk::ImageIOBase::GetComponentTypeAsString(io->GetComponentType());
    out.format = format_of(io.GetPointer());
    out.image = read_voxels<T>(given, io.GetPointer(), what, check);
    validate_grid(out.image.grid, (std::string(what) + " " + given.string()).c_str());
    return out;
  } catch (const itk::ExceptionObject& e) {  // any ITK call the steps above do not wrap themselves
    throw IoError(std::string(what) + " cannot be read: " + given.string() + ": " + itk_bridge::one_line(e));
  }
}

}  // namespace

Exam read_image_file(const std::filesystem::path& given, const IngestOptions& options, const ExamHeaderCheck& check) {
  Loaded<float> loaded = load_checked<float>(given, "exam", check);
  Exam exam;
  exam.image = std::move(loaded.image);
  for (float v : exam.image.voxels)
    if (!std::isfinite(v)) throw InvalidExam("exam contains NaN or infinite intensities: " + given.string());
  exam.info.source_path = given.string();
  exam.info.format = loaded.format;
  exam.info.stored_pixel_type = loaded.stored_pixel_type;
  if (options.modality != Modality::Unknown) {
    exam.info.modality = options.modality;
    exam.info.modality_source = "option";
  } else {
    exam.info.modality = guess_modality(exam.image);
    exam.info.modality_source = "intensity-heuristic";
  }
  return exam;
}

Mask read_mask(const std::filesystem::path& given) { return load_checked<std::uint8_t>(given, "mask").image; }

}  // namespace psm
