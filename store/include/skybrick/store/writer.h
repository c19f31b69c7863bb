// Writing a store: shard files from dense level buffers, then an atomic commit of the folder.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "skybrick/store/box.h"
#include "skybrick/store/manifest.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/core/status.h"

namespace skybrick {

// A read-only dense view of a region of one level: values[(z*ny + y)*nx + x] for the region's
// origin-relative (x, y, z). NaN (or any non-finite value) means blank.
struct DenseView {
  const float* values = nullptr;
  Box3 region;  // in voxels of the level
};

// Builds one shard (a standard OpenVDB file) from dense views of each grid it holds and writes it
// under `store_dir`. Blank 8^3 leaves are not stored, constant ones become tiles, and a shard with no
// finite voxel is not written at all (returns size 0). Thread-safe (call concurrently for different
// shards). `store_uuid` (StoreBuilder::uuid()) is written into the file's metadata with the shard's
// level and index ("skybrick_store", "skybrick_level", "skybrick_shard_x/y/z"), so that a reader
// can tell a shard of another store or another place from the one it asked for. Errors: IoError
// naming the file.
struct ShardWriteResult {
  std::string relative_path;  // empty when the shard was blank
  FileEntry entry;
};
Result<ShardWriteResult> WriteShard(const std::string& store_dir, int level, Index3 shard,
                                    const LevelGrid& grid,
                                    const std::vector<std::pair<Method, DenseView>>& grids,
                                    const std::string& store_uuid = {});

// Decodes grid `method` of a shard file in full and calls `fn` with runs of its finite values
// (each leaf's active values, or a tile's value repeated). For a pass over what was just written.
// Errors: DataLoss naming the file.
Status ScanShardValues(const std::string& file, Method method,
                       const std::function<void(const float* values, size_t n)>& fn);

// CRC-32C and size of a whole file.
Result<FileEntry> ChecksumFile(const std::string& path);

// A store being written: a hidden sibling folder ".<name>.partial-<host>.<pid namespace>~<pid>" that
// becomes OUTPUT only in Commit(). Destroying it without Commit() removes the partial folder, so a
// failed ingest leaves nothing; a killed one leaves only the hidden folder, which never opens as a
// store and is removed by the next ingest to the same OUTPUT on the same host and PID namespace
// (a partial folder of another node of a shared filesystem is never judged from here). Commit
// refuses when a file the manifest lists is missing or has another size.
class StoreBuilder {
 public:
  // Errors: AlreadyExists when OUTPUT exists and !force; InvalidArgument when OUTPUT exists but is not
  // a store (never deleted, even with force); IoError when the folder cannot be made.
  static Result<std::unique_ptr<StoreBuilder>> Create(const std::string& output, bool force);
  ~StoreBuilder();

  const std::string& dir() const { return partial_; }
  // A random id for the store being written (RFC 4122 version 4 text): pass it to WriteShard;
  // Commit writes it into the manifest when the manifest has none.
  const std::string& uuid() const { return uuid_; }
  // Writes manifest.json (after every other file), syncs, and renames the folder into place; with
  // force an existing store is replaced only after the new one is complete.
  Status Commit(const Manifest& manifest);

 private:
  StoreBuilder(std::string output, std::string partial, bool force, std::string uuid)
      : output_(std::move(output)), partial_(std::move(partial)), force_(force), uuid_(std::move(uuid)) {}
  std::string output_, partial_;
  bool force_ = false;
  bool committed_ = false;
  std::string uuid_;
};

// A fresh random RFC 4122 version 4 id from the kernel's generator.
std::string NewStoreUuid();

}  // namespace skybrick
