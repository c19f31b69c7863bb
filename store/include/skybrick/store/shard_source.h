// Where a store's files come from. The reader asks for whole files by store-relative name and
// verifies every byte itself (size and CRC-32C against the manifest) before parsing, so a source
// only has to deliver bytes: a local folder today; a shared filesystem or an object store (one GET
// per shard) can be added behind this interface without touching the decoder.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "skybrick/core/status.h"
#include "skybrick/core/uninit_allocator.h"

namespace skybrick {

using ByteBuffer = std::vector<char, UninitAllocator<char>>;

class ShardSource {
 public:
  virtual ~ShardSource() = default;

  // Reads the whole of `rel` (e.g. "L0/z00000/x0000_y0000.vdb" or "manifest.json") into *out.
  // With expected_size >= 0 at most expected_size + 1 bytes are read, so a file that grew is seen
  // without reading all of it; the caller compares sizes. Errors: NotFound when it does not exist,
  // IoError naming it otherwise.
  virtual Status ReadWhole(const std::string& rel, int64_t expected_size,
                           ByteBuffer* out) const = 0;

  // Size of `rel`, NotFound when absent.
  virtual Result<int64_t> Size(const std::string& rel) const = 0;

  // Every entry under the store (store-relative, '/'-separated), folders excluded; anything that
  // is not a plain file (a symlink, a device, ...) is listed too, so that it shows as damage.
  virtual Result<std::vector<std::string>> List() const = 0;

  // How messages name the store ("/data/cube.skyb", "s3://bucket/cube.skyb").
  virtual const std::string& where() const = 0;
};

// Files of a local folder, read with pread (never memory-mapped: a file cut under a reader gives a
// short read, not SIGBUS). Symlinks are not followed (O_NOFOLLOW on the file itself).
std::shared_ptr<ShardSource> LocalShardSource(const std::string& dir);

}  // namespace skybrick
