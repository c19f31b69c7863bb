// Private to store/: the native shard reader. Every shard the store reads is parsed here, from
// verified bytes in memory, without OpenVDB. It reads exactly the subset of the OpenVDB file format
// (file format 222-224, as OpenVDB 10 writes it) that the codec module's EncodeShard produces: one
// FloatGrid ("data") or two ("max", "mean"), Tree_float_5_4_3, COMPRESS_ACTIVE_MASK only, full
// floats, 8^3 leaves with value masks and active 8^3 tiles in the level-1 internal nodes, all inside
// the shard's box. Every count, length and offset is checked against the bytes that remain before
// anything is allocated or read, so arbitrary bytes give DataLoss, never a crash or an allocation
// beyond a small multiple of the file's size. Files stay OpenVDB files (written by OpenVDB in the
// codec module); reading them needs no OpenVDB, so a read of one spectrum loads no libopenvdb.
#pragma once

#include <memory>
#include <string>

#include "vdb_codec.h"

namespace skybrick::detail {

// Parses the verified bytes of shard file `rel` (level, index s) of a store whose id is store_uuid
// (empty: a version 1 store, identity not checked). The result owns a compact copy of what it needs
// (leaf masks, the active values, tile values): `data` may be reused once it returns. Same contract
// as VdbCodec::ParseShard, the same identity messages. Errors: DataLoss "store file <rel> cannot be
// parsed: <what> at byte N", "... belongs to another store ...", "... is in the wrong place ...",
// "... has no float grid 'max'", "... holds voxels outside its shard". Cost: one pass over the bytes.
// Thread-safe (no shared state).
Result<std::unique_ptr<VdbShard>> ParseShardNative(const char* data, size_t size, const std::string& rel,
                                                   int level, Index3 s, const std::string& store_uuid,
                                                   const LevelGrid& grid);

}  // namespace skybrick::detail
