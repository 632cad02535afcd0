// SPDX-License-Identifier: GPL-3.0-or-later
// The archive loader against hand-crafted headers: every size is checked against the bytes
// left before anything is allocated, so no header (checksum valid or not) allocates more than
// the file holds; every failure is a facesketch::Error naming the file.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "archive_bytes.h"
#include "facesketch/error.h"
#include "facesketch/io/array_archive.h"

using namespace facesketch;
using test::Bytes;

namespace {

constexpr const char* kKind = "facesketch.model";

/// Little-endian model-file bytes, field by field.
struct FileBuilder {
  Bytes b;
  FileBuilder& raw(const void* p, size_t n) {
    const auto* c = static_cast<const unsigned char*>(p);
    b.insert(b.end(), c, c + n);
    return *this;
  }
  FileBuilder& u8(std::uint8_t v) { return raw(&v, 1); }
  FileBuilder& u32(std::uint32_t v) { return raw(&v, 4); }
  FileBuilder& u64(std::uint64_t v) { return raw(&v, 8); }
  FileBuilder& str(const std::string& s) {
    u32(static_cast<std::uint32_t>(s.size()));
    return raw(s.data(), s.size());
  }
  /// magic, version 2, kind, entry count
  FileBuilder& header(std::uint64_t count, std::uint32_t version = 2) {
    raw("FACESKCH", 8);
    u32(version);
    str(kKind);
    return u64(count);
  }
  FileBuilder& entry(const std::string& name, std::uint8_t type, std::uint64_t rows,
                     std::uint64_t cols) {
    str(name);
    u8(type);
    u64(rows);
    return u64(cols);
  }
  /// Append 8 checksum bytes, matching the loader's hash where the entries can be walked.
  Bytes checksummed() {
    Bytes out = b;
    out.resize(out.size() + 8);
    test::fix_checksum(out);
    return out;
  }
};

std::string write_temp(const Bytes& b, const std::string& name) {
  const std::string path =
      (std::filesystem::temp_directory_path() / ("facesketch_archive_" + name)).string();
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
  return path;
}

/// Loading fails with facesketch::Error naming the file and containing `fragment` (and with
/// nothing else: no std::bad_alloc, no std::length_error).
void expect_rejected(const Bytes& b, const std::string& fragment, const std::string& name) {
  const std::string path = write_temp(b, name);
  try {
    ArrayArchive::load(path, kKind, 2);
    ADD_FAILURE() << name << ": loaded, expected an error containing '" << fragment << "'";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(path), std::string::npos) << what;
    EXPECT_NE(what.find(fragment), std::string::npos) << name << ": " << what;
  } catch (const std::exception& e) {
    ADD_FAILURE() << name << ": " << typeid(e).name() << ": " << e.what();
  }
  std::remove(path.c_str());
}

}  // namespace

TEST(ArrayArchive, AHandBuiltFileLoads) {
  FileBuilder f;
  f.header(2).entry("m", 1, 1, 2);
  const double v[2] = {1.5, -2.0};
  f.raw(v, sizeof(v));
  f.entry("s", 3, 3, 1).raw("abc", 3);
  const std::string path = write_temp(f.checksummed(), "ok.fsm");
  const ArrayArchive a = ArrayArchive::load(path, kKind, 2);
  EXPECT_EQ(a.matrix("m")(0, 1), -2.0);
  EXPECT_EQ(a.string("s"), "abc");
  std::remove(path.c_str());
}

// The 62-byte file: a bytes entry uses rows as its length, but the old size check
// multiplied rows·cols, so cols = 0 let a terabyte string be allocated before any check.
TEST(ArrayArchive, The62ByteFileWithAHugeByteStringIsRejectedBeforeAllocating) {
  FileBuilder f;
  f.header(1).entry("x", 3, 1ULL << 40, 0);
  ASSERT_EQ(f.b.size(), 62u);
  expect_rejected(f.b, "entry 'x' of 1099511627776x0", "62bytes.fsm");
  FileBuilder g31;  // a length below the dimension cap: the byte string's cols must be 1
  g31.header(1).entry("x", 3, 0x7fffffff, 0);
  expect_rejected(g31.checksummed(), "byte string of 2147483647x0", "62bytes_2g.fsm");
  // also through the header scan of peek_string (the lazy loader's group names)
  const std::string path = write_temp(f.b, "62bytes_peek.fsm");
  EXPECT_THROW(ArrayArchive::peek_string(path, "x"), Error);
  std::remove(path.c_str());
  // and with a length that fits the file but cols other than 1
  FileBuilder g;
  g.header(1).entry("x", 3, 4, 2).raw("abcdefgh", 8);
  expect_rejected(g.checksummed(), "expected 4x1", "bytes_cols2.fsm");
}

TEST(ArrayArchive, SizesThatOverflowOrExceedTheFileAreRejected) {
  FileBuilder huge_rows;
  huge_rows.header(1).entry("m", 1, 1ULL << 40, 0);  // 0 values, but no such dimension
  expect_rejected(huge_rows.checksummed(), "exceeds 2^31 - 1", "huge_rows.fsm");
  FileBuilder overflow;  // (2^31 - 1)^2 · 8 wraps nothing: checked by division
  overflow.header(1).entry("m", 1, 0x7fffffff, 0x7fffffff);
  expect_rejected(overflow.checksummed(), "does not fit", "overflow.fsm");
  FileBuilder ints;  // 2 int32 fit the bytes, 3 do not
  ints.header(1).entry("i", 2, 1, 3).u64(0);
  expect_rejected(ints.checksummed(), "does not fit", "ints.fsm");
  FileBuilder into_checksum;  // the payload would need the checksum's 8 bytes
  into_checksum.header(1).entry("m", 1, 1, 2).u64(0);
  expect_rejected(into_checksum.checksummed(), "does not fit", "into_checksum.fsm");
}

TEST(ArrayArchive, CountsAndNameLengthsAreCapped) {
  FileBuilder count;
  count.header(1ULL << 60);
  expect_rejected(count.checksummed(), "entries cannot fit", "count.fsm");
  FileBuilder name;
  name.header(1).u32(0xffffffffu).u64(0).u64(0).u64(0);
  expect_rejected(name.b, "entry name of 4294967295 bytes", "name.fsm");
  FileBuilder kind;
  kind.raw("FACESKCH", 8).u32(2).u32(100000);
  kind.b.resize(kind.b.size() + 100000, 'k');
  expect_rejected(kind.b, "kind string of 100000 bytes", "kind.fsm");
}

TEST(ArrayArchive, DuplicateAndUnknownEntriesAreRejected) {
  FileBuilder dup;
  dup.header(2).entry("a", 3, 1, 1).raw("x", 1).entry("a", 2, 1, 1).u32(5);
  expect_rejected(dup.checksummed(), "duplicate entry 'a'", "dup.fsm");
  FileBuilder type;
  type.header(1).entry("t", 9, 1, 1).u64(0);
  expect_rejected(type.checksummed(), "unknown type 9", "type.fsm");
}

TEST(ArrayArchive, TheChecksumIsStillChecked) {
  FileBuilder f;
  f.header(1).entry("s", 3, 2, 1).raw("ok", 2);
  Bytes b = f.checksummed();
  b[b.size() - 10] ^= 1;  // the payload, after the checksum was computed
  expect_rejected(b, "checksum mismatch", "checksum.fsm");
}
