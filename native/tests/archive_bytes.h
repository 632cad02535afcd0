// SPDX-License-Identifier: GPL-3.0-or-later
// Model files as bytes, for the tests and the fuzzers: a walker that follows the layout exactly
// as ArrayArchive::load reads it (without its checks), so a corrupted file can get a correct
// checksum again: the checksum is an FNV-1a that anyone can recompute, and validation, not the
// checksum, has to stop a crafted file.
#pragma once

#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

namespace facesketch::test {

using Bytes = std::vector<unsigned char>;

constexpr std::uint64_t kFnvOffset = 1469598103934665603ULL;

/// The loader's hash step (FNV-1a over 8-byte words, the tail byte-wise), per read piece.
inline std::uint64_t fnv1a_update(std::uint64_t h, const unsigned char* data, size_t n) {
  size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    std::uint64_t w;
    std::memcpy(&w, data + i, 8);
    h ^= w;
    h *= 1099511628211ULL;
  }
  for (; i < n; ++i) {
    h ^= data[i];
    h *= 1099511628211ULL;
  }
  return h;
}

/// One field of a model file: a header value or one payload element.
struct ArchiveField {
  enum Kind { version, kind_length, count, name_length, type, rows, cols, f64, i32, byte };
  Kind kind;
  size_t offset;
  size_t size;
};

struct ArchiveLayout {
  std::vector<ArchiveField> fields;
  std::uint64_t hash = kFnvOffset;  ///< over every byte before `end`, chunked as the loader reads
  size_t end = 0;                   ///< where the checksum goes (when `complete`)
  bool complete = false;            ///< every entry the header announces was walked
};

/// Walk the bytes as the loader reads them; stops where a field does not fit. With
/// `payload_fields`, every payload element becomes a field too.
inline ArchiveLayout walk_archive(const Bytes& b, bool payload_fields = true) {
  ArchiveLayout out;
  size_t pos = 0;
  auto take = [&](size_t n, ArchiveField::Kind kind, bool field) {
    if (n > b.size() - pos) return false;
    out.hash = fnv1a_update(out.hash, b.data() + pos, n);
    if (field) out.fields.push_back({kind, pos, n});
    pos += n;
    return true;
  };
  auto u = [&](size_t offset, size_t n) {
    std::uint64_t v = 0;
    std::memcpy(&v, b.data() + offset, n);  // little-endian host, as the loader
    return v;
  };
  if (!take(8, ArchiveField::byte, false) || !take(4, ArchiveField::version, true)) return out;
  if (!take(4, ArchiveField::kind_length, true)) return out;
  if (!take(u(pos - 4, 4), ArchiveField::byte, false)) return out;
  if (!take(8, ArchiveField::count, true)) return out;
  const std::uint64_t count = u(pos - 8, 8);
  for (std::uint64_t e = 0; e < count; ++e) {
    if (!take(4, ArchiveField::name_length, true)) return out;
    if (!take(u(pos - 4, 4), ArchiveField::byte, false)) return out;
    if (!take(1, ArchiveField::type, true) || !take(8, ArchiveField::rows, true) ||
        !take(8, ArchiveField::cols, true))
      return out;
    const std::uint64_t type = b[pos - 17], rows = u(pos - 16, 8), cols = u(pos - 8, 8);
    if (type < 1 || type > 3) return out;
    const std::uint64_t elem = type == 1 ? 8 : type == 2 ? 4 : 1;
    const std::uint64_t left = b.size() - pos;
    if (rows != 0 && cols > left / elem / rows) return out;
    const size_t n = static_cast<size_t>(rows * cols * elem);
    const size_t start = pos;
    if (!take(n, ArchiveField::byte, false)) return out;
    if (payload_fields) {
      const auto kind = type == 1   ? ArchiveField::f64
                        : type == 2 ? ArchiveField::i32
                                    : ArchiveField::byte;
      for (size_t o = 0; o < n; o += elem) out.fields.push_back({kind, start + o, elem});
    }
  }
  out.end = pos;
  out.complete = true;
  return out;
}

/// Write the checksum the loader expects after the last entry (when the walk completes and
/// 8 bytes are there; anything after them stays). Returns whether it was written.
inline bool fix_checksum(Bytes& b) {
  const ArchiveLayout l = walk_archive(b, false);
  if (!l.complete || b.size() - l.end < 8) return false;
  std::memcpy(b.data() + l.end, &l.hash, 8);
  return true;
}

}  // namespace facesketch::test
