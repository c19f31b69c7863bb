// The store manifest (manifest.json): what a store holds, its statistics, header and checksums.
// The format is documented in docs/store-format.md.
#pragma once

#include <cstdint>
#include <array>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "skybrick/store/box.h"
#include "skybrick/core/status.h"

namespace skybrick {

// Version 2 adds the manifest's own checksum ("manifest_crc32c") and the store's identity
// ("store_uuid", also written into every shard with the shard's level and index). Version 1 stores
// (no checksum, no identity) are still read, with every file's size and CRC-32C verified; see
// docs/store-format.md.
constexpr int kStoreFormatVersion = 2;
constexpr const char* kManifestName = "manifest.json";

// Statistics of the finite level-0 voxels, accumulated in double.
struct CubeStats {
  double min = 0, max = 0, mean = 0, std = 0, sum = 0;
  int64_t finite = 0, blank = 0;
};

// Histogram of finite level-0 values: bins equal-width over [lo, hi]; the last bin is closed.
// lo == hi (a constant cube) puts every value in bin 0.
struct Histogram {
  double lo = 0, hi = 0;
  std::vector<int64_t> counts;
};

struct FileEntry {
  int64_t size = 0;
  uint32_t crc32c = 0;  // CRC-32C of the whole file (checksum.h)
};

struct LevelInfo {
  int level = 0;
  Index3 dims;
  int64_t shards_stored = 0;  // shard files present (blank shards are not stored)
};

struct Manifest {
  int format_version = kStoreFormatVersion;
  Index3 dims;
  int brick = 32;
  int shard_xy = 256;
  std::string source_type;  // f32, f64, i16, i32, u8, u16, or fits BITPIX n
  std::vector<LevelInfo> levels;
  CubeStats stats;
  Histogram histogram;
  double robust_min = 0, robust_max = 0;  // 0.5 and 99.5 percentiles of finite values
  // The source FITS header, 80-character cards (trailing blanks dropped), byte for byte: a card
  // need not be UTF-8 (manifest.json then holds it in "header_raw", see docs/store-format.md).
  std::vector<std::string> header_cards;
  int axes[3] = {1, 2, 3};  // the source FITS axis numbers of x, y and z
  std::map<std::string, std::string> provenance;
  std::map<std::string, FileEntry> files;  // store-relative path -> size and checksum
  std::string store_uuid;  // written at ingest; every shard carries it (empty in version 1 stores)
  // Set by ManifestFromJson: whether the text carried a manifest_crc32c (always, from version 2).
  bool self_checked = false;

  int level_count() const { return static_cast<int>(levels.size()); }
};

// Serialise and parse. Parse validates shape and ranges; a bad manifest is DataLoss naming the field.
// The text carries "manifest_crc32c": the CRC-32C of the compact JSON of every other member (keys
// sorted), written by ManifestToJson and checked by ManifestFromJson (a mismatch is DataLoss).
std::string ManifestToJson(const Manifest& m, int indent = 1);

// The value of the source header's card `key` (a quoted string without its quotes, or the value
// before any comment), trimmed; nullopt when there is no such card.
std::optional<std::string> HeaderValue(const Manifest& m, const std::string& key);
// HeaderValue as a number; nullopt when absent or not a number.
std::optional<double> HeaderNumber(const Manifest& m, const std::string& key);
Result<Manifest> ManifestFromJson(const std::string& text);

}  // namespace skybrick
