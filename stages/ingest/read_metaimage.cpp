// MetaImage (.mha, .mhd) reading without ITK's MetaIO: strict header parsing, sizes checked against the files
// before any allocation, raw or zlib-compressed voxels read here. See read_metaimage.h for why.
#include "stages/ingest/read_metaimage.h"

#include <zlib.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cctype>
#include <charconv>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <type_traits>

#include "pipeline/errors.h"

namespace psm {
namespace {

namespace fs = std::filesystem;

constexpr std::size_t kMaxHeaderBytes = 64 * 1024;      //!< a header (without a LIST of files) fits in 64 KiB
constexpr std::uint64_t kMaxListBytes = 16 << 20;      //!< a header with its LIST of slice files
constexpr int kMaxHeaderLines = 1000;
constexpr std::size_t kMaxFieldName = 200;  //!< ITK writes metadata keys as field names ("0008|0060", ...)
constexpr std::int64_t kMaxVoxels = std::int64_t{1} << 40;
constexpr std::int64_t kMaxPatternFiles = 100000;

std::string trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string_view::npos) return {};
  const auto e = s.find_last_not_of(" \t\r");
  return std::string(s.substr(b, e - b + 1));
}

//! A value quoted for a message: at most 60 characters.
std::string quote_value(std::string_view v) {
  std::string s(v.substr(0, 60));
  for (char& c : s)
    if (static_cast<unsigned char>(c) >= 0x7f) c = '?';  // messages stay printable ASCII
  if (v.size() > 60) s += "...";
  return "'" + s + "'";
}

std::string number_text(double v) {
  std::ostringstream t;
  t << v;
  return t.str();
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::vector<std::string> words(std::string_view s) {
  std::vector<std::string> w;
  std::size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t')) ++i;
    const std::size_t b = i;
    while (i < s.size() && s[i] != ' ' && s[i] != '\t') ++i;
    if (i > b) w.emplace_back(s.substr(b, i - b));
  }
  return w;
}

bool to_integer(const std::string& t, std::int64_t& v) {
  const char* b = t.data();
  if (!t.empty() && t[0] == '+') ++b;
  const auto r = std::from_chars(b, t.data() + t.size(), v);
  return !t.empty() && r.ec == std::errc() && r.ptr == t.data() + t.size();
}

bool to_number(const std::string& t, double& v) {
  const char* b = t.data();
  if (!t.empty() && t[0] == '+') ++b;
  const auto r = std::from_chars(b, t.data() + t.size(), v);
  return !t.empty() && r.ec == std::errc() && r.ptr == t.data() + t.size() && std::isfinite(v);
}

struct Field {
  std::string value;
  int line = 0;
};

struct ElementType {
  const char* met;
  int bytes;
  const char* itk_name;  //!< itk::ImageIOBase::GetComponentTypeAsString on LP64 Linux (MetaIO's MET_LONG is 4 bytes)
};
constexpr std::array<ElementType, 12> kElementTypes{{
    {"MET_UCHAR", 1, "unsigned_char"},
    {"MET_CHAR", 1, "char"},
    {"MET_USHORT", 2, "unsigned_short"},
    {"MET_SHORT", 2, "short"},
    {"MET_UINT", 4, "unsigned_int"},
    {"MET_INT", 4, "int"},
    {"MET_ULONG", 4, "unsigned_int"},
    {"MET_LONG", 4, "int"},
    {"MET_ULONG_LONG", 8, "unsigned_long"},
    {"MET_LONG_LONG", 8, "long"},
    {"MET_FLOAT", 4, "float"},
    {"MET_DOUBLE", 8, "double"},
}};

const ElementType* element_type(const std::string& met) {
  for (const auto& t : kElementTypes)
    if (met == t.met) return &t;
  return nullptr;
}

//! The fields of a header, checked one by one.
class Fields {
 public:
  Fields(std::map<std::string, Field> f, const fs::path& shown, const char* what)
      : f_(std::move(f)), shown_(shown.string()), what_(what) {}

  const Field* get(const std::string& name) const {
    const auto it = f_.find(name);
    return it == f_.end() ? nullptr : &it->second;
  }
  //! The one present of several synonyms (MetaIO: Offset = Position = Origin), nullptr when none is.
  const Field* synonym(std::initializer_list<const char*> names, std::string& used) const {
    const Field* found = nullptr;
    for (const char* n : names)
      if (const Field* x = get(n)) {
        if (found)
          throw IoError(std::string(what_) + " " + shown_ + " has both " + used + " and " + n +
                        " (synonyms in MetaImage; a header holds one)");
        found = x;
        used = n;
      }
    return found;
  }
  std::int64_t integer(const std::string& name, const Field& x, std::int64_t lo, std::int64_t hi) const {
    const auto w = words(x.value);
    std::int64_t v = 0;
    if (w.size() != 1 || !to_integer(w[0], v) || v < lo || v > hi)
      throw InvalidExam(std::string(what_) + " " + shown_ + " has " + name + " = " + quote_value(x.value) +
                        " (expected a whole number from " + std::to_string(lo) + " to " + std::to_string(hi) + ")");
    return v;
  }
  std::vector<double> numbers(const std::string& name, const Field& x, std::size_t count) const {
    const auto w = words(x.value);
    std::vector<double> v(w.size());
    bool ok = w.size() == count;
    for (std::size_t i = 0; ok && i < w.size(); ++i) ok = to_number(w[i], v[i]);
    if (!ok)
      throw InvalidExam(std::string(what_) + " " + shown_ + " has " + name + " = " + quote_value(x.value) + " (expected " +
                        std::to_string(count) + " finite numbers)");
    return v;
  }
  bool boolean(const std::string& name, const Field& x) const {
    const std::string v = lower(x.value);
    if (v == "true" || v == "t" || v == "1") return true;
    if (v == "false" || v == "f" || v == "0") return false;
    throw IoError(std::string(what_) + " " + shown_ + " has " + name + " = " + quote_value(x.value) +
                  " (expected True or False)");
  }
  std::string where() const { return std::string(what_) + " " + shown_; }

 private:
  std::map<std::string, Field> f_;
  std::string shown_;
  const char* what_;
};

bool field_name(std::string_view n) { return !n.empty() && n.size() <= kMaxFieldName; }

//! The first `limit` bytes of a file.
std::string read_head(const fs::path& file, std::uint64_t limit, const std::string& what) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw IoError("cannot open " + what + " for reading: " + file.string());
  std::string text(static_cast<std::size_t>(limit), '\0');
  in.read(text.data(), static_cast<std::streamsize>(limit));
  text.resize(static_cast<std::size_t>(in.gcount()));
  return text;
}

struct Source {
  fs::path path;
  std::uint64_t offset = 0;
  std::uint64_t bytes = 0;  //!< stored bytes: the compressed stream's length when compressed
};

fs::path data_path(const fs::path& header, const std::string& name) {
  const fs::path p(name);
  return p.is_absolute() ? p : header.parent_path() / p;
}

// `what` in the messages below: what the file is ("exam", "mask", ...), as read_metaimage was given it.
std::uint64_t regular_file_size(const fs::path& p, const std::string& named_by, const std::string& what) {
  std::error_code ec;
  if (!fs::exists(p, ec)) throw IoError(what + " data file " + p.string() + " named by " + named_by + " does not exist");
  if (!fs::is_regular_file(p, ec))
    throw IoError(what + " data file " + p.string() + " named by " + named_by + " is not a regular file");
  const auto size = fs::file_size(p, ec);
  if (ec) throw IoError(what + " data file " + p.string() + " cannot be read: " + ec.message());
  return size;
}

[[noreturn]] void truncated(const std::string& what, const std::string& data_file, std::uint64_t have,
                            std::uint64_t need) {
  throw IoError(what + " is truncated or corrupt: " + data_file + " holds " + std::to_string(have) +
                " bytes of voxel data, its header announces " + std::to_string(need));
}

//! The files of a pattern "name%03d.raw first last step" (one integer conversion, width up to 3 digits).
std::vector<fs::path> pattern_files(const MetaImageHeader& h, const fs::path& file, const std::string& where) {
  const auto w = words(h.data_file);
  auto one_integer_conversion = [](const std::string& name) {
    const auto pct = name.find('%');
    if (pct == std::string::npos || name.find('%', pct + 1) != std::string::npos) return false;
    std::size_t q = pct + 1;
    while (q < name.size() && q - pct <= 3 && std::isdigit(static_cast<unsigned char>(name[q]))) ++q;
    return q < name.size() && (name[q] == 'd' || name[q] == 'i');
  };
  std::int64_t lo = 0, hi = 0, step = 0;
  if (w.size() != 4 || !one_integer_conversion(w[0]) || !to_integer(w[1], lo) || !to_integer(w[2], hi) ||
      !to_integer(w[3], step) || step == 0 || std::abs(lo) > INT_MAX / 2 || std::abs(hi) > INT_MAX / 2 ||
      std::abs(step) > INT_MAX / 2 || (hi - lo) / step < 0 || (hi - lo) / step >= kMaxPatternFiles)
    throw IoError(where + " has a malformed ElementDataFile pattern " + quote_value(h.data_file) +
                  " (expected: name%d.raw first last step, step not 0)");
  const auto pct = w[0].find('%');
  const auto conv = w[0].find_first_of("di", pct);
  const std::string flags = w[0].substr(pct + 1, conv - pct - 1);  // digits: a width, with a leading 0 zero-padded
  const int width = flags.empty() ? 0 : std::stoi(flags);
  std::vector<fs::path> files;
  for (std::int64_t i = lo; step > 0 ? i <= hi : i >= hi; i += step) {
    char number[32];
    std::snprintf(number, sizeof number, !flags.empty() && flags[0] == '0' ? "%0*d" : "%*d", width,
                  static_cast<int>(i));
    files.push_back(data_path(file, w[0].substr(0, pct) + number + w[0].substr(conv + 1)));
  }
  return files;
}

//! The slice files of "ElementDataFile = LIST": the non-empty lines after the header.
std::vector<fs::path> list_files(const MetaImageHeader& h, const fs::path& file, const std::string& where) {
  std::error_code ec;
  const auto size = fs::file_size(file, ec);
  if (size > kMaxListBytes) throw IoError(where + " is a LIST header of more than 16 MiB");
  const std::string text = read_head(file, size, where);
  std::vector<fs::path> files;
  std::size_t pos = static_cast<std::size_t>(h.header_bytes);
  while (pos < text.size()) {
    auto eol = text.find('\n', pos);
    if (eol == std::string::npos) eol = text.size();
    const std::string name = trim(std::string_view(text).substr(pos, eol - pos));
    pos = eol + 1;
    if (name.empty()) continue;
    for (const char c : name)
      if (static_cast<unsigned char>(c) < 0x20 && c != '\t')
        throw IoError(where + " has a control character in a file name of its LIST");
    files.push_back(data_path(file, name));
  }
  return files;
}

//! Where the stored voxels are: one source per data file.
std::vector<Source> data_sources(const MetaImageHeader& h, const fs::path& file, const std::string& where,
                                 std::uint64_t need, const std::string& what) {
  const std::string kind = lower(words(h.data_file).empty() ? std::string() : words(h.data_file)[0]);
  // one data file: the header file itself (LOCAL) or the file ElementDataFile names
  if (kind != "list" && h.data_file.find('%') == std::string::npos) {
    const bool local = lower(h.data_file) == "local";
    Source s;
    s.path = local ? file : data_path(file, h.data_file);
    const std::uint64_t size = local ? fs::file_size(s.path) : regular_file_size(s.path, file.string(), what);
    const std::uint64_t start = local ? h.header_bytes : 0;
    const std::uint64_t have = size > start ? size - start : 0;
    if (h.compressed) {
      const std::uint64_t skip = h.header_size > 0 ? static_cast<std::uint64_t>(h.header_size) : 0;
      s.offset = start + skip;
      const std::uint64_t rest = have > skip ? have - skip : 0;
      s.bytes = h.compressed_size >= 0 ? static_cast<std::uint64_t>(h.compressed_size) : rest;
      if (s.bytes > rest)
        throw IoError(what + " is truncated or corrupt: " + s.path.string() + " holds " + std::to_string(rest) +
                      " bytes of compressed voxel data, its header announces " + std::to_string(s.bytes));
      if (s.bytes == 0 || s.bytes * kMaxDeflateRatio < need)
        throw IoError(what + " is truncated or corrupt: " + s.path.string() + " holds " + std::to_string(s.bytes) +
                      " bytes of compressed voxel data, too few for the " + std::to_string(need) +
                      " bytes its header announces");
      return {s};
    }
    s.bytes = need;
    if (h.header_size == -1) {
      if (have < need) truncated(what, s.path.string(), have, need);
      s.offset = size - need;
    } else {
      const auto skip = static_cast<std::uint64_t>(h.header_size);
      if (have < skip || have - skip < need) truncated(what, s.path.string(), have > skip ? have - skip : 0, need);
      s.offset = start + skip;
    }
    return {s};
  }
  // one file per slice
  if (h.ndims != 3)
    throw InvalidExam(where + " lists one data file per slice for a " + std::to_string(h.ndims) +
                      "-D image (psmesh reads slice files of 3-D images)");
  if (h.compressed)
    throw IoError(where + " has CompressedData = True with one data file per slice (not supported: store one "
                          "compressed data file or uncompressed slices)");
  if (kind == "list") {
    const auto w = words(h.data_file);
    if (w.size() > 2 || (w.size() == 2 && lower(w[1]) != "2d"))
      throw IoError(where + " has ElementDataFile = " + quote_value(h.data_file) + " (psmesh reads LIST and LIST 2D)");
  }
  const std::vector<fs::path> files = kind == "list" ? list_files(h, file, where) : pattern_files(h, file, where);
  const auto slices = static_cast<std::uint64_t>(h.grid.size[2]);
  if (files.size() != slices)
    throw IoError(where + " names " + std::to_string(files.size()) + " slice files for its " +
                  std::to_string(slices) + " slices");
  const std::uint64_t per_slice = need / slices;
  std::vector<Source> sources;
  for (const fs::path& p : files) {
    std::error_code ec;
    if (!fs::is_regular_file(p, ec))
      throw IoError(what + " data file " + p.string() + " named by the " + (kind == "list" ? "list" : "pattern") +
                    " of " + file.string() + " does not exist or is not a regular file");
    const std::uint64_t size = fs::file_size(p, ec);
    Source s;
    s.path = p;
    s.bytes = per_slice;
    if (h.header_size == -1) {
      if (size < per_slice) truncated(what, p.string(), size, per_slice);
      s.offset = size - per_slice;
    } else {
      const auto skip = static_cast<std::uint64_t>(h.header_size);
      if (size < skip || size - skip < per_slice) truncated(what, p.string(), size > skip ? size - skip : 0, per_slice);
      s.offset = skip;
    }
    sources.push_back(s);
  }
  return sources;
}

void read_bytes(const Source& s, char* out, const std::string& where, const std::string& what) {
  std::ifstream in(s.path, std::ios::binary);
  if (!in) throw IoError("cannot open exam data file " + s.path.string() + " of " + where);
  in.seekg(static_cast<std::streamoff>(s.offset));
  in.read(out, static_cast<std::streamsize>(s.bytes));
  if (static_cast<std::uint64_t>(in.gcount()) != s.bytes)
    truncated(what, s.path.string(), static_cast<std::uint64_t>(std::max<std::streamsize>(in.gcount(), 0)), s.bytes);
}

//! Inflates a zlib or gzip stream (MetaIO writes zlib) into exactly `need` bytes at `out`. The stream must end
//! there, its checksum intact: a shorter, longer or damaged stream is refused.
void inflate_into(const Source& s, char* out, std::uint64_t need, const std::string& where, const std::string& what) {
  std::ifstream in(s.path, std::ios::binary);
  if (!in) throw IoError("cannot open " + what + " data file " + s.path.string() + " of " + where);
  in.seekg(static_cast<std::streamoff>(s.offset));
  z_stream z{};
  if (inflateInit2(&z, 15 + 32) != Z_OK) throw IoError("zlib cannot start inflating " + where);
  std::vector<char> chunk(1 << 20);
  char spill = 0;
  std::uint64_t left_in = s.bytes, produced = 0;
  bool ended = false, more = false;
  std::string problem;
  while (true) {
    if (z.avail_in == 0 && left_in > 0) {
      const auto n = static_cast<std::size_t>(std::min<std::uint64_t>(left_in, chunk.size()));
      in.read(chunk.data(), static_cast<std::streamsize>(n));
      if (static_cast<std::size_t>(in.gcount()) != n) {
        problem = "the file ends early";
        break;
      }
      left_in -= n;
      z.next_in = reinterpret_cast<Bytef*>(chunk.data());
      z.avail_in = static_cast<uInt>(n);
    }
    const bool full = produced >= need;
    const auto room = full ? 1 : std::min<std::uint64_t>(need - produced, UINT_MAX);
    z.next_out = reinterpret_cast<Bytef*>(full ? &spill : out + produced);
    z.avail_out = static_cast<uInt>(room);
    const int rc = inflate(&z, Z_NO_FLUSH);
    if (full && z.avail_out == 0) {
      more = true;
      break;
    }
    if (!full) produced += room - z.avail_out;
    if (rc == Z_STREAM_END) {
      ended = true;
      break;
    }
    if (rc == Z_OK) continue;
    if (rc == Z_BUF_ERROR && z.avail_in == 0 && left_in > 0) continue;
    if (rc != Z_BUF_ERROR) problem = z.msg ? z.msg : "zlib error " + std::to_string(rc);
    break;
  }
  inflateEnd(&z);
  if (more)
    throw IoError(what + " is truncated or corrupt: the compressed voxels of " + s.path.string() + " give more than the " +
                  std::to_string(need) + " bytes its header announces");
  if (produced < need || !ended)
    throw IoError(what + " is truncated or corrupt: the compressed voxels of " + s.path.string() + " give " +
                  std::to_string(produced) + " bytes, its header announces " + std::to_string(need) +
                  (ended ? std::string() : produced < need ? " (the stream stops" + (problem.empty() ? std::string() : ": " + problem) + ")"
                                                           : " (the stream does not end there" + (problem.empty() ? std::string() : ": " + problem) + ")"));
}

template <int N>
void swap_bytes(char* p, std::uint64_t count) {
  for (std::uint64_t i = 0; i < count; ++i, p += N) std::reverse(p, p + N);
}

//! A stored value as T without undefined behaviour: doubles beyond float's range become infinite (refused later as
//! non-finite intensities); mask labels keep the low byte of integers (as a cast does) and clamp floating values
//! to [0, 255] (NaN: 0).
template <class T, class S>
T to_voxel(S v) {
  if constexpr (std::is_same_v<T, float> && std::is_same_v<S, double>) {
    if (v > std::numeric_limits<float>::max()) return std::numeric_limits<float>::infinity();
    if (v < -std::numeric_limits<float>::max()) return -std::numeric_limits<float>::infinity();
    return static_cast<float>(v);
  } else if constexpr (std::is_same_v<T, std::uint8_t> && std::is_floating_point_v<S>) {
    if (!(v > 0)) return 0;
    return v >= 255 ? std::uint8_t{255} : static_cast<std::uint8_t>(v);
  } else {
    return static_cast<T>(v);
  }
}

template <class S, class T>
void convert(const char* raw, std::vector<T>& out) {
  for (std::size_t i = 0; i < out.size(); ++i) {
    S v;
    std::memcpy(&v, raw + i * sizeof(S), sizeof(S));
    out[i] = to_voxel<T>(v);
  }
}

}  // namespace

MetaImageHeader parse_metaimage_header(std::string_view text, const fs::path& shown, const char* what) {
  const std::string where = std::string(what) + " " + shown.string();
  std::map<std::string, Field> raw;
  std::size_t pos = 0;
  int line_no = 0;
  bool ended = false;
  MetaImageHeader h;
  while (pos < text.size() && !ended) {
    if (line_no >= kMaxHeaderLines)
      throw IoError(where + " has no ElementDataFile line in its first " + std::to_string(kMaxHeaderLines) +
                    " lines (a MetaImage header ends with it)");
    auto eol = text.find('\n', pos);
    const bool last = eol == std::string_view::npos;
    if (last) eol = text.size();
    const std::string_view line = text.substr(pos, eol - pos);
    pos = last ? text.size() : eol + 1;
    ++line_no;
    const std::string content = trim(line);
    if (content.empty()) continue;
    for (const char c : content)
      if (static_cast<unsigned char>(c) < 0x20 && c != '\t')
        throw IoError(where + " has a control character in its MetaImage header line " + std::to_string(line_no));
    const auto sep = content.find_first_of("=:");
    if (sep == std::string::npos)
      throw IoError(where + " has a MetaImage header line " + std::to_string(line_no) + " that is not 'Name = Value': " +
                    quote_value(content));
    const std::string name = trim(std::string_view(content).substr(0, sep));
    if (!field_name(name))
      throw IoError(where + " has a MetaImage header line " + std::to_string(line_no) + " whose field name " +
                    quote_value(name) + " is empty or longer than " + std::to_string(kMaxFieldName) +
                    " characters");
    if (const auto it = raw.find(name); it != raw.end())
      throw IoError(where + " has the MetaImage field " + name + " twice (lines " + std::to_string(it->second.line) +
                    " and " + std::to_string(line_no) + ")");
    raw[name] = Field{trim(std::string_view(content).substr(sep + 1)), line_no};
    if (name == "ElementDataFile") {
      ended = true;
      h.header_bytes = pos;
    }
  }
  if (!ended)
    throw IoError(where + " has no 'ElementDataFile = ...' line" +
                  (text.size() >= kMaxHeaderBytes ? " in its first 64 KiB" : "") + " (a MetaImage header ends with it)");
  const Fields f(std::move(raw), shown, what);

  if (const Field* o = f.get("ObjectType"); o && lower(o->value) != "image")
    throw InvalidExam(where + " is a MetaImage " + quote_value(o->value) + " object, not an Image");
  const Field* nd = f.get("NDims");
  if (!nd) throw InvalidExam(where + " has no NDims field");
  h.ndims = static_cast<int>(f.integer("NDims", *nd, 1, 16));
  if (h.ndims < 3)
    throw InvalidExam(std::string(what) + " is a " + std::to_string(h.ndims) + "-D image, psmesh needs a 3-D volume: " +
                      shown.string());
  const auto n = static_cast<std::size_t>(h.ndims);
  const Field* ds = f.get("DimSize");
  if (!ds) throw InvalidExam(where + " has no DimSize field");
  {
    const auto w = words(ds->value);
    bool ok = w.size() == n;
    h.dim_size.resize(w.size());
    for (std::size_t i = 0; ok && i < w.size(); ++i)
      ok = to_integer(w[i], h.dim_size[i]) && h.dim_size[i] >= 1 && h.dim_size[i] <= kMaxVoxels;
    if (!ok)
      throw InvalidExam(where + " has DimSize = " + quote_value(ds->value) + " (expected " + std::to_string(n) +
                        " whole numbers >= 1)");
  }
  for (std::size_t a = 3; a < n; ++a)
    if (h.dim_size[a] > 1)
      throw InvalidExam(std::string(what) + " is " + std::to_string(n) + "-D with " + std::to_string(h.dim_size[a]) +
                        " samples along axis " + std::to_string(a) + " (time series?): psmesh needs one 3-D volume: " +
                        shown.string());
  std::int64_t voxels = 1;
  for (std::size_t a = 0; a < 3; ++a)
    if (__builtin_mul_overflow(voxels, h.dim_size[a], &voxels) || voxels > kMaxVoxels)
      throw InvalidExam(std::string(what) + " header announces " + std::to_string(h.dim_size[0]) + " x " +
                        std::to_string(h.dim_size[1]) + " x " + std::to_string(h.dim_size[2]) +
                        " voxels (more than 2^40): " + shown.string());
  if (const Field* ch = f.get("ElementNumberOfChannels")) {
    const auto c = f.integer("ElementNumberOfChannels", *ch, 1, 16);
    if (c != 1)
      throw InvalidExam(std::string(what) + " has " + std::to_string(c) +
                        " components per voxel, psmesh needs scalar voxels: " + shown.string());
  }
  const Field* et = f.get("ElementType");
  if (!et) throw InvalidExam(where + " has no ElementType field");
  const ElementType* type = element_type(et->value);
  if (!type)
    throw InvalidExam(std::string(what) + " has an unknown voxel type " + quote_value(et->value) +
                      " (psmesh reads MET_CHAR, MET_UCHAR, MET_SHORT, MET_USHORT, MET_INT, MET_UINT, MET_LONG, "
                      "MET_ULONG, MET_LONG_LONG, MET_ULONG_LONG, MET_FLOAT, MET_DOUBLE): " + shown.string());
  h.element_type = type->met;
  h.element_bytes = type->bytes;

  std::string used;
  std::vector<double> spacing(n, 1.0);
  if (const Field* sp = f.get("ElementSpacing"))
    spacing = f.numbers("ElementSpacing", *sp, n);
  else if (const Field* es = f.get("ElementSize"))  // MetaIO takes the element size when the spacing is missing
    spacing = f.numbers("ElementSize", *es, n);
  for (std::size_t a = 0; a < 3; ++a)
    if (!(spacing[a] > 0.0))
      throw InvalidExam(std::string(what) + " has spacing " + number_text(spacing[a]) + " mm along axis " +
                        std::to_string(a) + " (must be finite and > 0): " + shown.string());
  std::vector<double> origin(n, 0.0);
  if (const Field* o = f.synonym({"Offset", "Position", "Origin"}, used)) origin = f.numbers(used, *o, n);
  std::vector<double> matrix(n * n, 0.0);
  for (std::size_t a = 0; a < n; ++a) matrix[a * n + a] = 1.0;
  used.clear();
  if (const Field* m = f.synonym({"TransformMatrix", "Rotation", "Orientation"}, used))
    matrix = f.numbers(used, *m, n * n);

  Grid& g = h.grid;
  for (std::size_t a = 0; a < 3; ++a) {
    g.size[a] = h.dim_size[a];
    g.spacing_mm[a] = spacing[a];
    g.origin_mm[a] = origin[a];
    // MetaIO stores the direction of axis a as row a of TransformMatrix (ITK: SetDirection(a, row a))
    for (std::size_t r = 0; r < 3; ++r) g.direction[r][a] = matrix[a * n + r];
  }

  const Field* msb = f.get("BinaryDataByteOrderMSB");
  const Field* emsb = f.get("ElementByteOrderMSB");
  if (msb) h.big_endian = f.boolean("BinaryDataByteOrderMSB", *msb);
  if (emsb) {
    const bool e = f.boolean("ElementByteOrderMSB", *emsb);
    if (msb && e != h.big_endian)
      throw IoError(where + " has BinaryDataByteOrderMSB and ElementByteOrderMSB that disagree");
    h.big_endian = e;
  }
  if (const Field* b = f.get("BinaryData"); b && !f.boolean("BinaryData", *b))
    throw InvalidExam(where + " stores its voxels as text (BinaryData = False): psmesh reads binary MetaImage data");
  if (const Field* c = f.get("CompressedData")) h.compressed = f.boolean("CompressedData", *c);
  if (const Field* cs = f.get("CompressedDataSize"))
    h.compressed_size = f.integer("CompressedDataSize", *cs, 1, std::int64_t{1} << 50);
  if (const Field* hs = f.get("HeaderSize")) h.header_size = f.integer("HeaderSize", *hs, -1, std::int64_t{1} << 50);
  if (h.compressed && h.header_size == -1)
    throw IoError(where + " has CompressedData = True with HeaderSize = -1 (the compressed length is unknown)");
  h.data_file = f.get("ElementDataFile")->value;
  if (h.data_file.empty()) throw IoError(where + " has an empty ElementDataFile");
  return h;
}

template <class T>
MetaImageRead<T> read_metaimage(const fs::path& file, const char* what, const ExamHeaderCheck& check) {
  const std::string where = std::string(what) + " " + file.string();
  const MetaImageHeader h = parse_metaimage_header(read_head(file, kMaxHeaderBytes, where), file, what);
  MetaImageRead<T> out;
  Image<T>& image = out.image;
  image.grid = h.grid;
  validate_grid(image.grid, where.c_str());
  if (check) check(image.grid, h.element_bytes);
  const auto count = static_cast<std::uint64_t>(image.grid.voxel_count());
  const std::uint64_t need = count * static_cast<std::uint64_t>(h.element_bytes);
  const std::vector<Source> sources = data_sources(h, file, where, need, what);
  out.stored_pixel_type = element_type(h.element_type)->itk_name;

  image.voxels.resize(static_cast<std::size_t>(count));
  const bool direct = (std::is_same_v<T, float> && h.element_type == "MET_FLOAT") ||
                      (std::is_same_v<T, std::uint8_t> && h.element_type == "MET_UCHAR");
  std::vector<char> stored;
  char* bytes = nullptr;
  if (direct) {
    bytes = reinterpret_cast<char*>(image.voxels.data());
  } else {
    stored.resize(static_cast<std::size_t>(need));
    bytes = stored.data();
  }
  if (h.compressed) {
    inflate_into(sources.front(), bytes, need, where, what);
  } else {
    std::uint64_t at = 0;
    for (const Source& s : sources) {
      read_bytes(s, bytes + at, where, what);
      at += s.bytes;
    }
  }
  if (h.element_bytes > 1 && h.big_endian != (std::endian::native == std::endian::big)) {
    if (h.element_bytes == 2) swap_bytes<2>(bytes, count);
    if (h.element_bytes == 4) swap_bytes<4>(bytes, count);
    if (h.element_bytes == 8) swap_bytes<8>(bytes, count);
  }
  if (direct) return out;
  const std::string& t = h.element_type;
  if (t == "MET_UCHAR") convert<std::uint8_t>(bytes, image.voxels);
  else if (t == "MET_CHAR") convert<std::int8_t>(bytes, image.voxels);
  else if (t == "MET_USHORT") convert<std::uint16_t>(bytes, image.voxels);
  else if (t == "MET_SHORT") convert<std::int16_t>(bytes, image.voxels);
  else if (t == "MET_UINT" || t == "MET_ULONG") convert<std::uint32_t>(bytes, image.voxels);
  else if (t == "MET_INT" || t == "MET_LONG") convert<std::int32_t>(bytes, image.voxels);
  else if (t == "MET_ULONG_LONG") convert<std::uint64_t>(bytes, image.voxels);
  else if (t == "MET_LONG_LONG") convert<std::int64_t>(bytes, image.voxels);
  else if (t == "MET_FLOAT") convert<float>(bytes, image.voxels);
  else if (t == "MET_DOUBLE") convert<double>(bytes, image.voxels);
  return out;
}

template MetaImageRead<float> read_metaimage<float>(const fs::path&, const char*, const ExamHeaderCheck&);
template MetaImageRead<std::uint8_t> read_metaimage<std::uint8_t>(const fs::path&, const char*,
                                                                  const ExamHeaderCheck&);

}  // namespace psm
