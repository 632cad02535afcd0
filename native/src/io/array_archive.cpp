// SPDX-License-Identifier: GPL-3.0-or-later
#include "facesketch/io/array_archive.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#ifdef __linux__
#include <sys/mman.h>
#endif
#include <fstream>
#include <set>
#include <vector>

#include "facesketch/error.h"

namespace facesketch {
namespace {

constexpr char kMagic[8] = {'F', 'A', 'C', 'E', 'S', 'K', 'C', 'H'};

constexpr std::uint64_t kFnvOffset = 1469598103934665603ULL;

// FNV-1a over 8-byte words (the tail byte-wise): a corruption check, not a cryptographic hash.
std::uint64_t fnv1a_update(std::uint64_t h, const char* data, size_t n) {
  size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    std::uint64_t w;
    std::memcpy(&w, data + i, 8);
    h ^= w;
    h *= 1099511628211ULL;
  }
  for (; i < n; ++i) {
    h ^= static_cast<unsigned char>(data[i]);
    h *= 1099511628211ULL;
  }
  return h;
}

// Hashes piece by piece exactly as StreamReader reads (the word-wise hash depends on chunking).
struct Writer {
  std::vector<char> buf;
  std::uint64_t hash = kFnvOffset;
  template <typename T>
  void pod(const T& v) {
    bytes(&v, sizeof(T));
  }
  void bytes(const void* p, size_t n) {
    const char* c = static_cast<const char*>(p);
    hash = fnv1a_update(hash, c, n);
    buf.insert(buf.end(), c, c + n);
  }
  void str(const std::string& s) {
    pod(static_cast<std::uint32_t>(s.size()));
    bytes(s.data(), s.size());
  }
};

// Large fresh allocations fault in 4 KiB pages one by one, which dominates loading time on
// virtual machines; asking for transparent huge pages on the interior of the block (before it is
// touched) makes the kernel fault 2 MiB at a time. Purely a hint: failures are ignored.
void advise_huge_pages(void* p, size_t n) {
#ifdef __linux__
  constexpr std::uintptr_t kHuge = 2u << 20;
  if (n < 2 * kHuge) return;
  const auto begin = (reinterpret_cast<std::uintptr_t>(p) + kHuge - 1) & ~(kHuge - 1);
  const auto end = (reinterpret_cast<std::uintptr_t>(p) + n) & ~(kHuge - 1);
  if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#else
  (void)p;
  (void)n;
#endif
}

class StreamReader {
 public:
  explicit StreamReader(const std::string& path) : path_(path) {
    in_.open(path, std::ios::binary | std::ios::ate);
    if (!in_) throw Error(path + ": cannot open model file");
    const std::streamoff size = in_.tellg();
    if (size < 0) throw Error(path + ": cannot read model file");
    size_ = static_cast<std::uint64_t>(size);
    in_.seekg(0);
  }
  std::uint64_t remaining() const { return size_ - pos_; }
  std::uint64_t hash() const { return hash_; }
  bool try_copy(void* dst, std::uint64_t n) {
    if (n > remaining()) return false;
    if (n && !in_.read(static_cast<char*>(dst), static_cast<std::streamsize>(n)))
      throw Error(path_ + ": read error");
    hash_ = fnv1a_update(hash_, static_cast<const char*>(dst), n);
    pos_ += n;
    return true;
  }
  void copy(void* dst, std::uint64_t n) {
    if (!try_copy(dst, n))
      throw Error(path_ + ": truncated model file (needs " + std::to_string(n) + " more bytes at " +
                  std::to_string(pos_) + ", file has " + std::to_string(size_) + ")");
  }
  /// Read and hash n bytes without keeping them (in word-aligned chunks, so the hash equals
  /// that of one copy() of the n bytes).
  /// With `doubles`, returns false if any of the float64 values read is not finite (a skipped
  /// entry is validated as far as that is possible without keeping it).
  bool skip(std::uint64_t n, bool doubles = false) {
    if (n > remaining()) copy(nullptr, n);      // throws "truncated"
    constexpr std::uint64_t kChunk = 1u << 20;  // a multiple of 8: doubles never straddle
    std::vector<char> buf(static_cast<size_t>(std::min(n, kChunk)));
    bool finite = true;
    while (n > 0) {
      const std::uint64_t k = std::min(n, kChunk);
      copy(buf.data(), k);
      if (doubles && finite)
        for (std::uint64_t i = 0; i + 8 <= k; i += 8) {
          double v;
          std::memcpy(&v, buf.data() + i, 8);
          if (!std::isfinite(v)) {
            finite = false;
            break;
          }
        }
      n -= k;
    }
    return finite;
  }
  /// Move n bytes on without reading or hashing them (header scans only).
  void seek_over(std::uint64_t n) {
    if (n > remaining()) throw Error(path_ + ": truncated model file");
    in_.seekg(static_cast<std::streamoff>(n), std::ios::cur);
    if (!in_) throw Error(path_ + ": read error");
    pos_ += n;
  }
  template <typename T>
  T pod() {
    T v;
    copy(&v, sizeof(T));
    return v;
  }
  /// A uint32 length + that many bytes; `what` names it when it is longer than `max_length`.
  std::string str(std::uint32_t max_length = 0xffffffffu, const char* what = "string") {
    const auto n = pod<std::uint32_t>();
    if (n > max_length)
      throw Error(path_ + ": corrupted model file (" + what + " of " + std::to_string(n) +
                  " bytes, at most " + std::to_string(max_length) + ")");
    if (n > remaining()) throw Error(path_ + ": truncated model file");
    std::string s(n, '\0');
    copy(s.data(), n);
    return s;
  }

 private:
  std::string path_;
  std::ifstream in_;
  std::uint64_t size_ = 0, pos_ = 0;
  std::uint64_t hash_ = kFnvOffset;
};

// Limits of a well-formed file, checked before anything is allocated: no crafted header makes
// the loader allocate more than the file holds.
constexpr std::uint32_t kMaxKindLength = 256;
constexpr std::uint32_t kMaxNameLength = 1024;
// name length + type + rows + cols: the fewest bytes an entry takes
constexpr std::uint64_t kMinEntryBytes = sizeof(std::uint32_t) + 1 + 2 * sizeof(std::uint64_t);
constexpr std::uint64_t kMaxDimension = 0x7fffffff;  // Eigen indices and int casts downstream

/// Validates one entry header against the `left` payload bytes (those before the checksum): a
/// known type, rows and cols at most 2^31 - 1, a bytes entry (type 3) of `rows` bytes with
/// cols = 1, and rows·cols·element size (computed without overflow) at most `left`.
void check_entry_header(const std::string& path, const std::string& name, std::uint8_t type,
                        std::uint64_t rows, std::uint64_t cols, std::uint64_t left) {
  const std::string entry = "entry '" + name + "'";
  if (type < 1 || type > 3)
    throw Error(path + ": corrupted model file (" + entry + " has unknown type " +
                std::to_string(type) + ")");
  const std::string shape = std::to_string(rows) + "x" + std::to_string(cols);
  if (rows > kMaxDimension || cols > kMaxDimension)
    throw Error(path + ": corrupted model file (" + entry + " of " + shape +
                ": a dimension exceeds 2^31 - 1)");
  if (type == 3 && cols != 1)
    throw Error(path + ": corrupted model file (" + entry + " is a byte string of " + shape +
                ", expected " + std::to_string(rows) + "x1)");
  const std::uint64_t elem = type == 1 ? sizeof(double) : type == 2 ? sizeof(int) : 1;
  if (rows != 0 && cols > left / elem / rows)
    throw Error(path + ": truncated or corrupted model file (" + entry + " of " + shape +
                " does not fit in the " + std::to_string(left) + " bytes left)");
}

}  // namespace

void ArrayArchive::put(const std::string& name, const MatrixXdR& value) { doubles_[name] = value; }
void ArrayArchive::put(const std::string& name, const MatrixXiR& value) { ints_[name] = value; }
void ArrayArchive::put_string(const std::string& name, const std::string& value) {
  strings_[name] = value;
}

bool ArrayArchive::skipped(const std::string& name, Eigen::Index* rows, Eigen::Index* cols) const {
  auto it = skipped_.find(name);
  if (it == skipped_.end()) return false;
  if (rows) *rows = it->second.first;
  if (cols) *cols = it->second.second;
  return true;
}

bool ArrayArchive::has(const std::string& name) const {
  return doubles_.count(name) || ints_.count(name) || strings_.count(name);
}

const MatrixXdR& ArrayArchive::matrix(const std::string& name) const {
  auto it = doubles_.find(name);
  if (it == doubles_.end()) throw Error("model file has no float64 array '" + name + "'");
  return it->second;
}

const MatrixXiR& ArrayArchive::int_matrix(const std::string& name) const {
  auto it = ints_.find(name);
  if (it == ints_.end()) throw Error("model file has no int32 array '" + name + "'");
  return it->second;
}

const std::string& ArrayArchive::string(const std::string& name) const {
  auto it = strings_.find(name);
  if (it == strings_.end()) throw Error("model file has no string '" + name + "'");
  return it->second;
}

MatrixXdR ArrayArchive::take_matrix(const std::string& name) {
  MatrixXdR out = std::move(const_cast<MatrixXdR&>(matrix(name)));
  doubles_.erase(name);
  return out;
}

MatrixXiR ArrayArchive::take_int_matrix(const std::string& name) {
  MatrixXiR out = std::move(const_cast<MatrixXiR&>(int_matrix(name)));
  ints_.erase(name);
  return out;
}

void ArrayArchive::save(const std::string& path, const std::string& kind,
                        std::uint32_t version) const {
  Writer w;
  w.bytes(kMagic, sizeof(kMagic));
  w.pod(version);
  w.str(kind);
  w.pod(static_cast<std::uint64_t>(doubles_.size() + ints_.size() + strings_.size()));
  for (const auto& [name, m] : doubles_) {
    w.str(name);
    w.pod(static_cast<std::uint8_t>(1));
    w.pod(static_cast<std::uint64_t>(m.rows()));
    w.pod(static_cast<std::uint64_t>(m.cols()));
    w.bytes(m.data(), sizeof(double) * static_cast<size_t>(m.size()));
  }
  for (const auto& [name, m] : ints_) {
    w.str(name);
    w.pod(static_cast<std::uint8_t>(2));
    w.pod(static_cast<std::uint64_t>(m.rows()));
    w.pod(static_cast<std::uint64_t>(m.cols()));
    w.bytes(m.data(), sizeof(int) * static_cast<size_t>(m.size()));
  }
  for (const auto& [name, s] : strings_) {
    w.str(name);
    w.pod(static_cast<std::uint8_t>(3));
    w.pod(static_cast<std::uint64_t>(s.size()));
    w.pod(static_cast<std::uint64_t>(1));
    w.bytes(s.data(), s.size());
  }
  const std::uint64_t h = w.hash;
  w.pod(h);
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw Error(path + ": cannot write model file");
    out.write(w.buf.data(), static_cast<std::streamsize>(w.buf.size()));
    if (!out) throw Error(path + ": write failed");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    throw Error(path + ": cannot move the written model file into place");
  }
}

std::string ArrayArchive::peek_string(const std::string& path, const std::string& name) {
  StreamReader r(path);
  char magic[sizeof(kMagic)];
  if (!r.try_copy(magic, sizeof(kMagic)) || std::memcmp(magic, kMagic, sizeof(kMagic)) != 0)
    throw Error(path + ": not a FaceSketch model file (bad magic)");
  r.pod<std::uint32_t>();
  r.str(kMaxKindLength, "kind string");
  const auto count = r.pod<std::uint64_t>();
  for (std::uint64_t e = 0; e < count; ++e) {
    const std::string entry = r.str(kMaxNameLength, "entry name");
    const auto type = r.pod<std::uint8_t>();
    const auto rows = r.pod<std::uint64_t>();
    const auto cols = r.pod<std::uint64_t>();
    const std::uint64_t elem = type == 1 ? sizeof(double) : type == 2 ? sizeof(int) : 1;
    check_entry_header(path, entry, type, rows, cols, r.remaining());
    if (entry == name && type == 3) {
      std::string s(rows, '\0');
      r.copy(s.data(), rows);
      return s;
    }
    r.seek_over(rows * cols * elem);
  }
  throw Error(path + ": model file has no string '" + name + "'");
}

std::uint32_t ArrayArchive::peek_version(const std::string& path) {
  StreamReader r(path);
  char magic[sizeof(kMagic)];
  if (!r.try_copy(magic, sizeof(kMagic)) || std::memcmp(magic, kMagic, sizeof(kMagic)) != 0)
    throw Error(path + ": not a FaceSketch model file (bad magic)");
  return r.pod<std::uint32_t>();
}

ArrayArchive ArrayArchive::load(const std::string& path, const std::string& kind,
                                std::uint32_t version) {
  return load(path, kind, version, nullptr);
}

ArrayArchive ArrayArchive::load(const std::string& path, const std::string& kind,
                                std::uint32_t version,
                                const std::function<bool(const std::string& name)>& skip) {
  // Streamed: every payload is read straight into its matrix (no whole-file buffer), and the
  // hash is updated over the bytes as they arrive.
  StreamReader r(path);
  char magic[sizeof(kMagic)];
  if (!r.try_copy(magic, sizeof(kMagic)) || std::memcmp(magic, kMagic, sizeof(kMagic)) != 0)
    throw Error(path + ": not a FaceSketch model file (bad magic)");
  const auto file_version = r.pod<std::uint32_t>();
  const std::string file_kind = r.str(kMaxKindLength, "kind string");
  if (file_kind != kind)
    throw Error(path + ": is a '" + file_kind + "' file, expected '" + kind + "'");
  if (file_version != version)
    throw Error(path + ": model format version " + std::to_string(file_version) +
                " is not supported (this FaceSketch reads version " + std::to_string(version) +
                "); rebuild it with `tools/facesketch build-model`");
  const auto count = r.pod<std::uint64_t>();
  if (count > r.remaining() / kMinEntryBytes)
    throw Error(path + ": truncated or corrupted model file (" + std::to_string(count) +
                " entries cannot fit in the " + std::to_string(r.remaining()) + " bytes left)");
  ArrayArchive a;
  std::set<std::string> names;
  for (std::uint64_t e = 0; e < count; ++e) {
    const std::string name = r.str(kMaxNameLength, "entry name");
    if (!names.insert(name).second)
      throw Error(path + ": corrupted model file (duplicate entry '" + name + "')");
    const auto type = r.pod<std::uint8_t>();
    const auto rows = r.pod<std::uint64_t>();
    const auto cols = r.pod<std::uint64_t>();
    const std::uint64_t elem = type == 1 ? sizeof(double) : type == 2 ? sizeof(int) : 1;
    check_entry_header(path, name, type, rows, cols, r.remaining() > 8 ? r.remaining() - 8 : 0);
    if (type >= 1 && type <= 3 && skip && skip(name)) {
      if (!r.skip(rows * cols * elem, type == 1))
        throw Error(path + ": entry '" + name + "' holds values that are not finite");
      a.skipped_[name] = {static_cast<Eigen::Index>(rows), static_cast<Eigen::Index>(cols)};
    } else if (type == 1) {
      MatrixXdR m(static_cast<Eigen::Index>(rows), static_cast<Eigen::Index>(cols));
      advise_huge_pages(m.data(), sizeof(double) * rows * cols);
      r.copy(m.data(), sizeof(double) * rows * cols);
      a.doubles_[name] = std::move(m);
    } else if (type == 2) {
      MatrixXiR m(static_cast<Eigen::Index>(rows), static_cast<Eigen::Index>(cols));
      r.copy(m.data(), sizeof(int) * rows * cols);
      a.ints_[name] = std::move(m);
    } else if (type == 3) {
      std::string str(rows, '\0');
      r.copy(str.data(), rows);
      a.strings_[name] = std::move(str);
    } else {
      throw Error(path + ": corrupted model file (entry '" + name + "' has unknown type " +
                  std::to_string(type) + ")");
    }
  }
  const std::uint64_t computed = r.hash();
  std::uint64_t stored = 0;
  if (!r.try_copy(&stored, sizeof(stored)))
    throw Error(path + ": truncated model file (no checksum)");
  if (r.remaining() != 0)
    throw Error(path + ": corrupted model file (" + std::to_string(r.remaining()) +
                " unexpected trailing bytes)");
  if (computed != stored) throw Error(path + ": corrupted model file (checksum mismatch)");
  return a;
}

}  // namespace facesketch
