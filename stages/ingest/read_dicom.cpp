// DICOM series reading. GDCM's Scanner reads the header tags of every file (it stops before the pixel data); psmesh
// groups, checks and sorts the slices itself, then decodes each slice's pixels once with gdcm::ImageReader and applies
// the slice's rescale slope/intercept. The geometry is built the way ITK's GDCMImageIO + ImageSeriesReader build it
// (orthogonalised IOP, origin at the first slice along the normal), with the median slice step as spacing[2].
#include <gdcmImageReader.h>
#include <gdcmScanner.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "pipeline/errors.h"
#include "pipeline/geometry.h"
#include "pipeline/isolated.h"
#include "stages/ingest/read_exam.h"

namespace psm {
namespace {

namespace fs = std::filesystem;

const gdcm::Tag kModality(0x0008, 0x0060), kManufacturer(0x0008, 0x0070), kSeriesDescription(0x0008, 0x103e),
    kPatientId(0x0010, 0x0020), kStudyUid(0x0020, 0x000d), kSeriesUid(0x0020, 0x000e), kPosition(0x0020, 0x0032),
    kOrientation(0x0020, 0x0037), kFrames(0x0028, 0x0008), kRows(0x0028, 0x0010), kColumns(0x0028, 0x0011),
    kPixelSpacing(0x0028, 0x0030), kIntercept(0x0028, 0x1052), kSlope(0x0028, 0x1053);

//! Header of one DICOM image file, as far as psmesh needs it.
struct SliceHeader {
  fs::path file;
  std::string modality, manufacturer, description, patient_id, study_uid, series_uid;
  std::string position, orientation, pixel_spacing;  //!< raw DS strings ("" when absent)
  long frames = 1, rows = 0, columns = 0;
  double slope = 1.0, intercept = 0.0;
};

struct ScanResult {
  std::size_t dicom_files = 0;                             //!< any readable DICOM file, images or not
  std::map<std::string, std::vector<SliceHeader>> series;  //!< image files by SeriesInstanceUID
};

std::string trim(const char* s) {
  if (!s) return {};
  std::string v(s);
  const auto first = v.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) return {};
  const auto last = v.find_last_not_of(" \t\r\n");
  return v.substr(first, last - first + 1);
}

std::string fmt(double v) {
  std::ostringstream s;
  s.precision(6);
  s << v;
  return s.str();
}

//! Backslash-separated decimal string ("1\0\0") with exactly `count` values, or throws InvalidDicom.
std::vector<double> parse_ds(const std::string& text, std::size_t count, const char* tag_name, const fs::path& file) {
  std::vector<double> values;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, '\\')) {
    const std::string t = trim(item.c_str());
    char* end = nullptr;
    const double v = std::strtod(t.c_str(), &end);
    if (t.empty() || end != t.c_str() + t.size() || !std::isfinite(v))
      throw InvalidDicom("malformed " + std::string(tag_name) + " '" + text + "' in " + file.string());
    values.push_back(v);
  }
  if (values.size() != count)
    throw InvalidDicom(std::string(tag_name) + " '" + text + "' in " + file.string() + " has " +
                       std::to_string(values.size()) + " values, expected " + std::to_string(count));
  return values;
}

double parse_number(const std::string& text, double fallback) {
  if (text.empty()) return fallback;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  return (end == text.c_str() || !std::isfinite(v)) ? fallback : v;
}

//! "(0020,0032)"
std::string tag_text(std::uint32_t group, std::uint32_t element) {
  std::ostringstream s;
  s << "(" << std::hex << std::setfill('0') << std::setw(4) << group << "," << std::setw(4) << element << ")";
  return s.str();
}

//! GDCM allocates an element's declared value length before it reads the value, so a file of a few bytes declaring a
//! 4 GB element takes 4 GB, and a lying length after the pixel data trips an assert() in gdcm::ImageReader
//! (fuzz/regressions/exam_dicom/). This walks the element headers of a DICOM file (the meta group, then the data set in
//! its transfer syntax, into sequences and items, over the pixel data's fragments, to the end of the file) and rejects
//! a value length beyond the end of the file with IoError, as it does a file that ends inside its meta group (GDCM
//! assert()s) and an explicit VR that DICOM does not define (GDCM's Scanner then reads on misaligned and takes the
//! bytes of a later value as a length: 1.5 GB for a 730-byte file). Where an explicit VR is missing (not two capital
//! letters) it reads on as implicit VR, as GDCM does. It returns quietly where it cannot follow (no "DICM" and no
//! group 0008 first, deflated data sets, a malformed fragment list): GDCM then reads or rejects the file itself.
void check_value_lengths(const fs::path& file) {
  std::error_code ec;
  const std::uint64_t size = fs::file_size(file, ec);
  std::ifstream in(file, std::ios::binary);
  if (ec || !in) return;
  std::uint64_t pos = 0;
  auto read_at = [&](std::uint64_t at, unsigned char* p, std::size_t n) {
    if (at + n > size) return false;
    in.seekg(static_cast<std::streamoff>(at));
    in.read(reinterpret_cast<char*>(p), static_cast<std::streamsize>(n));
    return static_cast<bool>(in);
  };
  unsigned char h[12];
  bool meta = read_at(128, h, 4) && std::memcmp(h, "DICM", 4) == 0;
  bool explicit_vr = true, big = false;
  if (meta) {
    pos = 132;
  } else if (!read_at(0, h, 6) || h[0] != 0x08 || h[1] != 0x00) {
    return;  // not a DICOM file as GDCM reads it without a preamble: GDCM decides
  } else {
    explicit_vr = std::isupper(h[4]) && std::isupper(h[5]);
  }
  auto u16 = [&](const unsigned char* b) {
    return static_cast<std::uint32_t>(big ? (b[0] << 8) | b[1] : b[0] | (b[1] << 8));
  };
  auto u32 = [&](const unsigned char* b) {
    return big ? (std::uint32_t{b[0]} << 24) | (std::uint32_t{b[1]} << 16) | (std::uint32_t{b[2]} << 8) | b[3]
               : std::uint32_t{b[0]} | (std::uint32_t{b[1]} << 8) | (std::uint32_t{b[2]} << 16) |
                     (std::uint32_t{b[3]} << 24);
  };
  std::string syntax;
  auto corrupt = [&](const std::string& what) {
    return IoError("DICOM file " + file.string() + " is corrupt: " + what + " (byte " + std::to_string(pos) + ")");
  };
  while (pos < size) {
    if (pos + 8 > size || !read_at(pos, h, 8)) {
      if (meta) throw corrupt("it ends inside its file meta information");
      return;
    }
    if (meta && (h[0] | (h[1] << 8)) != 0x0002) {  // the data set starts: its transfer syntax applies
      meta = false;
      while (!syntax.empty() && (syntax.back() == '\0' || syntax.back() == ' ')) syntax.pop_back();
      if (syntax == "1.2.840.10008.1.2.1.99") return;  // deflated: GDCM inflates it
      explicit_vr = syntax != "1.2.840.10008.1.2";
      big = syntax == "1.2.840.10008.1.2.2";
    }
    const std::uint32_t group = u16(h), element = u16(h + 2);
    std::uint64_t length = 0;
    bool sequence = false;
    if (group == 0xFFFE) {  // item and delimiters: a tag and a length, no VR, in every transfer syntax
      pos += 8;
      if (element == 0xE000 && u32(h + 4) != 0xFFFFFFFFu && u32(h + 4) > size - pos) length = u32(h + 4);
      else continue;  // the item's elements follow
    } else if (explicit_vr && !(std::isupper(h[4]) && std::isupper(h[5]))) {
      explicit_vr = false;  // no VR where one belongs: GDCM reads on as implicit VR, and so does this walk
      length = u32(h + 4);
      pos += 8;
    } else if (explicit_vr) {
      const std::string vr{static_cast<char>(h[4]), static_cast<char>(h[5])};
      static const std::string kKnown =
          "AE AS AT CS DA DS DT FD FL IS LO LT OB OD OF OL OV OW PN SH SL SQ SS ST SV TM UC UI UL UN UR US UT UV";
      if (kKnown.find(vr) == std::string::npos || kKnown.find(vr) % 3 != 0)
        throw corrupt("unknown value representation '" + vr + "' " +
                      (meta ? std::string("in its file meta information") : "in element " + tag_text(group, element)));
      static const char* const kLong[] = {"OB", "OD", "OF", "OL", "OV", "OW", "SQ", "SV", "UC", "UN", "UR", "UT", "UV"};
      if (std::find_if(std::begin(kLong), std::end(kLong), [&](const char* v) { return vr == v; }) != std::end(kLong)) {
        if (!read_at(pos + 8, h + 8, 4)) {
          if (meta) throw corrupt("it ends inside its file meta information");
          return;
        }
        length = u32(h + 8);
        pos += 12;
      } else {
        length = u16(h + 6);
        pos += 8;
      }
      sequence = vr == "SQ";
    } else {
      length = u32(h + 4);
      pos += 8;
    }
    if (group == 0x7FE0 && element == 0x0010 && length == 0xFFFFFFFFu) {
      // Encapsulated pixel data: fragments (items of compressed bytes, not elements) up to the sequence delimiter.
      for (;;) {
        if (!read_at(pos, h, 8) || u16(h) != 0xFFFE) return;
        pos += 8;
        if (u16(h + 2) == 0xE0DD) break;
        if (u16(h + 2) != 0xE000 || u32(h + 4) > size - pos) {
          if (u16(h + 2) != 0xE000) return;
          length = u32(h + 4);
          break;  // reported below
        }
        pos += u32(h + 4);
      }
      if (length == 0xFFFFFFFFu) continue;  // the elements after the pixel data follow
    }
    if (length == 0xFFFFFFFFu) continue;  // undefined length: the nested items follow
    if (length > size - pos)
      throw IoError("DICOM file " + file.string() + " is corrupt: element " + tag_text(group, element) + " at byte " +
                    std::to_string(pos) + " declares " + std::to_string(length) + " bytes, the file has " +
                    std::to_string(size - pos) + " left");
    if (meta && group == 0x0002 && element == 0x0010 && length <= 64) {
      syntax.assign(static_cast<std::size_t>(length), '\0');
      if (!read_at(pos, reinterpret_cast<unsigned char*>(syntax.data()), syntax.size())) return;
    }
    if (!explicit_vr && length >= 4 && read_at(pos, h, 4))  // implicit VR: a value made of items is a sequence
      sequence = u16(h) == 0xFFFE && u16(h + 2) == 0xE000;
    if (!sequence) pos += length;
  }
}

//! GDCM's Scanner over `files` (every file already through check_value_lengths).
ScanResult scan_headers(const gdcm::Directory::FilenamesType& files) {
  gdcm::Scanner scanner;
  for (const gdcm::Tag& t : {kModality, kManufacturer, kSeriesDescription, kPatientId, kStudyUid, kSeriesUid, kPosition,
                             kOrientation, kFrames, kRows, kColumns, kPixelSpacing, kIntercept, kSlope})
    scanner.AddTag(t);
  ScanResult result;
  if (!scanner.Scan(files)) return result;

  for (const std::string& name : files) {
    if (!scanner.IsKey(name.c_str())) continue;
    ++result.dicom_files;
    auto get = [&](const gdcm::Tag& t) { return trim(scanner.GetValue(name.c_str(), t)); };
    SliceHeader h;
    h.series_uid = get(kSeriesUid);
    h.rows = std::lround(parse_number(get(kRows), 0));
    h.columns = std::lround(parse_number(get(kColumns), 0));
    if (h.rows <= 0 || h.columns <= 0) continue;  // DICOMDIR, SR, RTSTRUCT, ...: no pixels
    h.file = name;
    h.modality = get(kModality);
    h.manufacturer = get(kManufacturer);
    h.description = get(kSeriesDescription);
    h.patient_id = get(kPatientId);
    h.study_uid = get(kStudyUid);
    h.position = get(kPosition);
    h.orientation = get(kOrientation);
    h.pixel_spacing = get(kPixelSpacing);
    h.frames = std::lround(parse_number(get(kFrames), 1));
    h.slope = parse_number(get(kSlope), 1.0);
    h.intercept = parse_number(get(kIntercept), 0.0);
    result.series[h.series_uid].push_back(std::move(h));
  }
  return result;
}

//! What a child may allocate while reading headers or decoding slices (beyond what it inherits), MiB: GDCM holds one
//! file's elements, one slice's pixel data and its decoded copy; a batch of decoded slices goes to a SharedBuffer.
constexpr std::size_t kReaderMemoryMiB = 2048;

//! The scan's answer through the child's pipe: length-prefixed fields ("5:liver"), numbers as text (%.17g: exact).
void put(std::string& out, const std::string& field) {
  out += std::to_string(field.size());
  out += ':';
  out += field;
}
std::string number(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}
std::string take(const std::string& in, std::size_t& pos) {
  const std::size_t colon = in.find(':', pos);
  if (colon == std::string::npos) throw InternalError("malformed DICOM scan answer");
  const std::size_t n = std::stoul(in.substr(pos, colon - pos));
  if (colon + 1 + n > in.size()) throw InternalError("malformed DICOM scan answer");
  pos = colon + 1 + n;
  return in.substr(colon + 1, n);
}

std::string encode(const ScanResult& scan) {
  std::string out;
  put(out, std::to_string(scan.dicom_files));
  for (const auto& [uid, slices] : scan.series)
    for (const SliceHeader& h : slices)
      for (const std::string& f : {h.file.string(), h.modality, h.manufacturer, h.description, h.patient_id,
                                   h.study_uid, h.series_uid, h.position, h.orientation, h.pixel_spacing,
                                   std::to_string(h.frames), std::to_string(h.rows), std::to_string(h.columns),
                                   number(h.slope), number(h.intercept)})
        put(out, f);
  return out;
}

ScanResult decode(const std::string& in) {
  ScanResult scan;
  std::size_t pos = 0;
  scan.dicom_files = std::stoul(take(in, pos));
  while (pos < in.size()) {
    SliceHeader h;
    h.file = take(in, pos);
    for (std::string* f : {&h.modality, &h.manufacturer, &h.description, &h.patient_id, &h.study_uid, &h.series_uid,
                           &h.position, &h.orientation, &h.pixel_spacing})
      *f = take(in, pos);
    h.frames = std::stol(take(in, pos));
    h.rows = std::stol(take(in, pos));
    h.columns = std::stol(take(in, pos));
    h.slope = std::strtod(take(in, pos).c_str(), nullptr);
    h.intercept = std::strtod(take(in, pos).c_str(), nullptr);
    scan.series[h.series_uid].push_back(std::move(h));
  }
  return scan;
}

ScanResult scan_folder(const fs::path& folder) {
  std::error_code ec;
  if (!fs::exists(folder, ec)) throw InputNotFound("DICOM folder " + folder.string() + " does not exist");
  if (!fs::is_directory(folder, ec)) throw IoError(folder.string() + " is not a folder (expected a DICOM series)");

  gdcm::Directory::FilenamesType files;
  for (auto it = fs::recursive_directory_iterator(folder, fs::directory_options::skip_permission_denied, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec))
    if (it->is_regular_file(ec)) files.push_back(it->path().string());
  if (ec) throw IoError("cannot list DICOM folder " + folder.string() + ": " + ec.message());
  std::sort(files.begin(), files.end());
  for (const std::string& name : files) check_value_lengths(name);
  ScanResult result;
  if (files.empty()) return result;
  // GDCM's Scanner runs in a child process: a file it assert()s on or over-allocates for ends the child, not psmesh.
  const std::string answer = run_isolated([&] { return encode(scan_headers(files)); },
                                          {.what = "reading the DICOM headers in " + folder.string(),
                                           .memory_limit_mib = kReaderMemoryMiB});
  return decode(answer);
}

void require_images(const ScanResult& scan, const fs::path& folder) {
  if (scan.dicom_files == 0) throw InvalidDicom("no DICOM files in " + folder.string());
  if (scan.series.empty())
    throw InvalidDicom("no DICOM image files in " + folder.string() + " (" + std::to_string(scan.dicom_files) +
                       " DICOM files without pixel data)");
}

//! Anonymised exports may blank the SeriesInstanceUID; their files form one series with an empty UID.
std::string series_label(const std::string& uid) { return uid.empty() ? "(no SeriesInstanceUID)" : uid; }

std::vector<DicomSeriesInfo> summarise(const ScanResult& scan) {
  std::vector<DicomSeriesInfo> out;
  for (const auto& [uid, slices] : scan.series)
    out.push_back({uid, slices.front().modality, slices.front().description, static_cast<std::int64_t>(slices.size())});
  return out;
}

std::string describe(const std::vector<DicomSeriesInfo>& series) {
  std::string s;
  for (const auto& info : series) {
    if (!s.empty()) s += "; ";
    s += series_label(info.series_instance_uid) + " (" + (info.modality.empty() ? "no modality" : info.modality) +
         ", '" + info.description + "', " + std::to_string(info.file_count) + " files)";
  }
  return s;
}

const std::vector<SliceHeader>& pick_series(const ScanResult& scan, const fs::path& folder, const std::string& uid) {
  require_images(scan, folder);
  if (uid.empty()) {
    if (scan.series.size() == 1) return scan.series.begin()->second;
    throw InvalidDicom(folder.string() + " holds " + std::to_string(scan.series.size()) +
                       " DICOM series; pass --series UID to pick one: " + describe(summarise(scan)));
  }
  const auto it = scan.series.find(uid);
  if (it == scan.series.end())
    throw InvalidDicom("DICOM series '" + uid + "' is not in " + folder.string() +
                       "; available: " + describe(summarise(scan)));
  return it->second;
}

Vec3 normalised(const Vec3& v) { return (1.0 / norm(v)) * v; }

//! A slice of the chosen series with its parsed geometry.
struct Slice {
  const SliceHeader* header = nullptr;
  Vec3 position{};
  double along_normal = 0.0;  //!< position projected on the slice normal, mm
};

//! Rejects multi-frame files, modalities other than CT/MR and single-slice series.
void check_files(const std::vector<SliceHeader>& files) {
  const SliceHeader& first = files.front();
  const std::string uid = series_label(first.series_uid);
  for (const SliceHeader& h : files)
    if (h.frames > 1)
      throw InvalidDicom("multi-frame DICOM file " + h.file.string() + " (NumberOfFrames " + std::to_string(h.frames) +
                         ") in DICOM series " + uid + ": psmesh reads series of single-frame slices only");
  for (const SliceHeader& h : files) {
    if (h.modality != "CT" && h.modality != "MR")
      throw InvalidDicom("DICOM series " + uid + " has modality '" + h.modality + "' (file " + h.file.string() +
                         "); psmesh reads CT and MR only");
    if (h.modality != first.modality)
      throw InvalidDicom("DICOM series " + uid + " mixes modalities " + first.modality + " and " + h.modality);
  }
  if (files.size() < 2)
    throw InvalidExam("DICOM series " + uid + " has a single slice (" + first.file.string() +
                      "): a 3-D volume needs at least 2 slices");
}

std::vector<double> required_ds(const SliceHeader& h, const std::string& value, std::size_t count, const char* name) {
  if (value.empty()) throw InvalidDicom("missing " + std::string(name) + " in " + h.file.string());
  return parse_ds(value, count, name, h.file);
}

//! Checks that all slices share size, orientation and pixel spacing and sorts them along the slice normal. Fills
//! everything of `grid` but spacing_mm[2].
std::vector<Slice> stack_slices(const std::vector<SliceHeader>& files, Grid& grid) {
  const SliceHeader& first = files.front();
  const std::string uid = series_label(first.series_uid);
  const char* kIop = "Image Orientation (Patient) (0020,0037)";
  const char* kIpp = "Image Position (Patient) (0020,0032)";
  const char* kPs = "Pixel Spacing (0028,0030)";
  const std::vector<double> iop = required_ds(first, first.orientation, 6, kIop);
  const std::vector<double> ps = required_ds(first, first.pixel_spacing, 2, kPs);
  const Vec3 row{iop[0], iop[1], iop[2]}, col{iop[3], iop[4], iop[5]};
  if (!(norm(row) > 0.5 && norm(col) > 0.5) || std::abs(dot(normalised(row), normalised(col))) > 1e-3)
    throw InvalidDicom("Image Orientation (Patient) '" + first.orientation + "' in " + first.file.string() +
                       " is not two orthogonal unit vectors");
  // Orthogonalised as itk::GDCMImageIO does, so psmesh's grid equals ITK's.
  const Vec3 normal = normalised(cross(row, col));
  const Vec3 row_dir = normalised(cross(col, normal));
  const Vec3 col_dir = cross(normal, row_dir);

  std::vector<Slice> slices;
  for (const SliceHeader& h : files) {
    if (h.rows != first.rows || h.columns != first.columns)
      throw InvalidDicom("DICOM series " + uid + " mixes slice sizes: " + std::to_string(first.columns) + "x" +
                         std::to_string(first.rows) + " in " + first.file.string() + " and " +
                         std::to_string(h.columns) + "x" + std::to_string(h.rows) + " in " + h.file.string());
    const auto o = required_ds(h, h.orientation, 6, kIop);
    for (int c = 0; c < 6; ++c)
      if (std::abs(o[c] - iop[c]) > 1e-4)
        throw InvalidDicom("inconsistent slice orientation in DICOM series " + uid + ": '" + first.orientation +
                           "' in " + first.file.string() + " but '" + h.orientation + "' in " + h.file.string());
    const auto p = required_ds(h, h.pixel_spacing, 2, kPs);
    if (std::abs(p[0] - ps[0]) > 1e-4 * ps[0] || std::abs(p[1] - ps[1]) > 1e-4 * ps[1])
      throw InvalidDicom("inconsistent Pixel Spacing in DICOM series " + uid + ": '" + first.pixel_spacing + "' in " +
                         first.file.string() + " but '" + h.pixel_spacing + "' in " + h.file.string());
    const auto q = required_ds(h, h.position, 3, kIpp);
    const Vec3 pos{q[0], q[1], q[2]};
    slices.push_back({&h, pos, dot(normal, pos)});
  }
  std::stable_sort(slices.begin(), slices.end(),
                   [](const Slice& a, const Slice& b) { return a.along_normal < b.along_normal; });

  grid.size = {first.columns, first.rows, static_cast<std::int64_t>(slices.size())};
  grid.origin_mm = slices.front().position;
  grid.spacing_mm = {ps[1], ps[0], 0.0};  // Pixel Spacing is (between rows, between columns)
  for (int r = 0; r < 3; ++r) grid.direction[r] = {row_dir[r], col_dir[r], normal[r]};
  return slices;
}

double median(std::vector<double> v) {
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  if (v.size() % 2 == 1) return *mid;
  return 0.5 * (*mid + *std::max_element(v.begin(), mid));
}

//! Rejects duplicate positions, gantry tilt, missing slices and uneven steps; returns the median slice step (mm).
double check_stacking(const std::vector<Slice>& slices, const Vec3& normal, const IngestOptions& options,
                      const std::string& uid) {
  for (std::size_t k = 1; k < slices.size(); ++k)
    if (slices[k].along_normal - slices[k - 1].along_normal < 1e-3)
      throw InvalidDicom("duplicate slice position " + fmt(slices[k].along_normal) +
                         " mm along the slice normal in DICOM series " + uid + ": " +
                         slices[k - 1].header->file.string() + " and " + slices[k].header->file.string() +
                         " (several acquisitions or echoes in one series?)");

  const Vec3 advance = slices.back().position - slices.front().position;
  const double cos_tilt = std::clamp(dot(normal, advance) / norm(advance), -1.0, 1.0);
  const double tilt_deg = std::acos(cos_tilt) * 180.0 / std::numbers::pi;
  if (tilt_deg > options.max_gantry_tilt_deg)
    throw InvalidDicom("gantry tilt in DICOM series " + uid + ": slice positions advance at " + fmt(tilt_deg) +
                       " deg to the slice normal (limit max_gantry_tilt_deg = " + fmt(options.max_gantry_tilt_deg) +
                       "); resample the series to an untilted grid first");

  std::vector<double> steps;
  for (std::size_t k = 1; k < slices.size(); ++k) steps.push_back(slices[k].along_normal - slices[k - 1].along_normal);
  const double step = median(steps);
  for (std::size_t k = 0; k < steps.size(); ++k) {
    if (std::abs(steps[k] - step) <= options.slice_step_tolerance_rel * step) continue;
    const bool gap = steps[k] > 1.5 * step;
    const std::string what =
        gap ? "missing slice(s) (about " + std::to_string(std::lround(steps[k] / step) - 1) + " missing)"
            : "uneven slice steps";
    throw InvalidDicom(what + " in DICOM series " + uid + ": step " + fmt(steps[k]) + " mm between slice positions " +
                       fmt(slices[k].along_normal) + " and " + fmt(slices[k + 1].along_normal) +
                       " mm along the slice normal (" + slices[k].header->file.filename().string() + ", " +
                       slices[k + 1].header->file.filename().string() + "), expected " + fmt(step) +
                       " mm (median step, tolerance " + fmt(100.0 * options.slice_step_tolerance_rel) + "%)");
  }
  return step;
}

const char* scalar_name(gdcm::PixelFormat::ScalarType t) {
  switch (t) {
    case gdcm::PixelFormat::INT8:
      return "int8";
    case gdcm::PixelFormat::UINT8:
      return "uint8";
    case gdcm::PixelFormat::INT12:
    case gdcm::PixelFormat::INT16:
      return "int16";
    case gdcm::PixelFormat::UINT12:
    case gdcm::PixelFormat::UINT16:
      return "uint16";
    case gdcm::PixelFormat::INT32:
      return "int32";
    case gdcm::PixelFormat::UINT32:
      return "uint32";
    case gdcm::PixelFormat::FLOAT32:
      return "float32";
    case gdcm::PixelFormat::FLOAT64:
      return "float64";
    default:
      return nullptr;
  }
}

template <class T>
void rescale_into(const std::vector<char>& buffer, double slope, double intercept, float* out, std::size_t count) {
  for (std::size_t n = 0; n < count; ++n) {
    T v;
    std::memcpy(&v, buffer.data() + n * sizeof(T), sizeof(T));
    out[n] = static_cast<float>(static_cast<double>(v) * slope + intercept);
  }
}

//! Decodes one slice (any transfer syntax GDCM supports) into `out` (columns x rows floats, rescale applied).
//! Returns the stored pixel type's name.
std::string read_slice(const SliceHeader& h, float* out, std::size_t count) {
  gdcm::ImageReader reader;
  reader.SetFileName(h.file.string().c_str());
  if (!reader.Read()) throw IoError("cannot read the DICOM image " + h.file.string());
  const gdcm::Image& image = reader.GetImage();
  const gdcm::PixelFormat& pf = image.GetPixelFormat();
  const auto pi = image.GetPhotometricInterpretation();
  if (pf.GetSamplesPerPixel() != 1 ||
      (pi != gdcm::PhotometricInterpretation::MONOCHROME1 && pi != gdcm::PhotometricInterpretation::MONOCHROME2))
    throw InvalidExam("DICOM image " + h.file.string() + " is not greyscale (photometric interpretation " +
                      std::string(pi.GetString() ? pi.GetString() : "?") + ", " +
                      std::to_string(pf.GetSamplesPerPixel()) + " samples per pixel)");
  const char* name = scalar_name(pf.GetScalarType());
  if (!name)
    throw InvalidExam("unsupported DICOM pixel format " + std::string(pf.GetScalarTypeAsString()) + " in " +
                      h.file.string());
  const unsigned* dims = image.GetDimensions();
  if (dims[0] != static_cast<unsigned>(h.columns) || dims[1] != static_cast<unsigned>(h.rows))
    throw InvalidDicom("pixel data of " + h.file.string() + " is " + std::to_string(dims[0]) + "x" +
                       std::to_string(dims[1]) + " but its header says " + std::to_string(h.columns) + "x" +
                       std::to_string(h.rows));
  std::vector<char> buffer(image.GetBufferLength());
  if (!image.GetBuffer(buffer.data())) throw IoError("cannot decode the DICOM pixel data of " + h.file.string());
  const std::size_t bytes = buffer.size() / count;
  if (buffer.size() != bytes * count) throw IoError("unexpected pixel data length in " + h.file.string());
  const std::string stored = name;
  auto convert = [&](auto tag) {
    using T = decltype(tag);
    if (bytes != sizeof(T)) throw IoError("unexpected pixel data length in " + h.file.string());
    rescale_into<T>(buffer, h.slope, h.intercept, out, count);
  };
  if (stored == "int8")
    convert(std::int8_t{});
  else if (stored == "uint8")
    convert(std::uint8_t{});
  else if (stored == "int16")
    convert(std::int16_t{});
  else if (stored == "uint16")
    convert(std::uint16_t{});
  else if (stored == "int32")
    convert(std::int32_t{});
  else if (stored == "uint32")
    convert(std::uint32_t{});
  else if (stored == "float32")
    convert(float{});
  else
    convert(double{});
  return stored;
}

}  // namespace

std::vector<DicomSeriesInfo> list_dicom_series(const std::filesystem::path& folder) {
  const ScanResult scan = scan_folder(folder);
  require_images(scan, folder);
  return summarise(scan);
}

Exam read_dicom_series(const std::filesystem::path& folder, const IngestOptions& options,
                       const ExamHeaderCheck& check) {
  const ScanResult scan = scan_folder(folder);
  const std::vector<SliceHeader>& files = pick_series(scan, folder, options.series_uid);

  check_files(files);
  const std::string uid = series_label(files.front().series_uid);
  Exam exam;
  Grid& grid = exam.image.grid;
  const std::vector<Slice> slices = stack_slices(files, grid);
  grid.spacing_mm[2] =
      check_stacking(slices, {grid.direction[0][2], grid.direction[1][2], grid.direction[2][2]}, options, uid);
  validate_grid(grid, ("DICOM series " + uid).c_str());
  std::int64_t voxels = 1;  // Rows/Columns parsed from text can be huge: voxel_count() must not overflow
  for (std::int64_t n : grid.size)
    if (__builtin_mul_overflow(voxels, n, &voxels) || voxels > (std::int64_t{1} << 40))
      throw InvalidDicom("DICOM series " + uid + " announces " + std::to_string(grid.size[0]) + " x " +
                         std::to_string(grid.size[1]) + " x " + std::to_string(grid.size[2]) +
                         " voxels (more than 2^40)");
  if (check) check(grid, 2);  // CT and MR slices store 16 bits (read_slice converts each slice on its own)
  exam.image.voxels.resize(static_cast<std::size_t>(grid.voxel_count()));
  const std::size_t per_slice = static_cast<std::size_t>(grid.size[0] * grid.size[1]);
  std::string stored;  // the first slice's; each slice is converted with its own pixel format and rescale
  // GDCM decodes in child processes too, a batch of slices (up to 64 MiB of floats) each, through shared memory.
  const std::size_t slice_bytes = per_slice * sizeof(float);
  const std::size_t batch = std::max<std::size_t>(1, (std::size_t{64} << 20) / slice_bytes);
  SharedBuffer shared(std::min(batch, slices.size()) * slice_bytes);
  for (std::size_t k0 = 0; k0 < slices.size(); k0 += batch) {
    const std::size_t k1 = std::min(slices.size(), k0 + batch);
    const std::string types = run_isolated(
        [&] {
          std::string t;
          for (std::size_t k = k0; k < k1; ++k)
            t += read_slice(*slices[k].header, static_cast<float*>(shared.data()) + (k - k0) * per_slice, per_slice) +
                 "\n";
          return t;
        },
        {.what = "decoding the DICOM pixel data of " + slices[k0].header->file.string() +
                 (k1 - k0 > 1 ? " and the next " + std::to_string(k1 - k0 - 1) + " slices" : std::string()),
         .memory_limit_mib = kReaderMemoryMiB});
    std::memcpy(exam.image.voxels.data() + k0 * per_slice, shared.data(), (k1 - k0) * slice_bytes);
    if (k0 == 0) stored = types.substr(0, types.find('\n'));
  }

  const SliceHeader& first = *slices.front().header;
  ExamInfo& info = exam.info;
  info.source_path = folder.string();
  info.format = "dicom";
  info.modality = first.modality == "CT" ? Modality::CT : Modality::MR;
  info.stored_pixel_type = stored;
  info.rescale_slope = first.slope;  // applied per slice; these are the first slice's
  info.rescale_intercept = first.intercept;
  info.series_instance_uid = first.series_uid;
  info.study_instance_uid = first.study_uid;
  info.patient_id = first.patient_id;
  info.manufacturer = first.manufacturer;
  info.series_description = first.description;
  info.file_count = static_cast<std::int64_t>(files.size());
  return exam;
}

}  // namespace psm
