#include "skybrick/store/store.h"

#include <sys/stat.h>
#include <tbb/parallel_for.h>

#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <list>
#include <map>
#include <mutex>
#include <functional>
#include <set>
#include <tbb/task_arena.h>
#include <sstream>
#include <unordered_map>

#include "skybrick/core/checksum.h"
#include "skybrick/store/shard_source.h"
#include "skybrick/store/writer.h"
#include "shard_reader.h"
#include "vdb_codec.h"

namespace skybrick {

namespace fs = std::filesystem;

std::string StoreIdFromPath(const std::string& path) {
  std::string p = path;
  while (p.size() > 1 && p.back() == '/') p.pop_back();
  return fs::path(p).stem().string();
}

uint32_t NewDerivedKindId() {
  static std::atomic<uint32_t> next{1};  // 0 is the decoded bricks'
  return next.fetch_add(1);
}

namespace detail {
// How a store fills in the views it makes (ShardView's fields are private).
struct ShardViewAccess {
  template <class Slot>
  static ShardView Make(const Store* store, const LevelGrid* grid, int level, Method method, Index3 shard,
                        const Slot* slot, int g) {
    ShardView v;
    v.store_ = store;
    v.grid_ = grid;
    v.level_ = level;
    v.method_ = method;
    v.index_ = shard;
    if (slot) {
      v.known_ = &slot->occupancy_known;
      v.occupied_ = &slot->occupied[g];
    }
    return v;
  }
  static void SetParsed(ShardView* v, std::shared_ptr<const void> parsed, const VdbShard* vdb) {
    v->parsed_ = std::move(parsed);
    v->vdb_ = vdb;
  }
  static const Store* Owner(const ShardView& v) { return v.store_; }
};
}  // namespace detail

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
std::atomic<uint64_t> g_store_counter{1};

int GridIndex(Method m) { return m == Method::kData ? 0 : (m == Method::kMax ? 1 : 2); }

// A store-relative path of the shard form (L<level>/z<z>/x<x>_y<y>.vd?) as its level and shard
// index; false for any other file (the manifest's other entries). Not checked against the grid.
bool ParseShardRel(const std::string& rel, int* level, Index3* shard) {
  long long sz, sx, sy;
  char tail;
  if (std::sscanf(rel.c_str(), "L%d/z%lld/x%lld_y%lld.vd%c", level, &sz, &sx, &sy, &tail) != 5) return false;
  *shard = {sx, sy, sz};
  return true;
}

std::string Hex32(uint32_t v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "%08x", v);
  return buf;
}

// One shard file, read whole, verified and parsed: its grids (every voxel decoded, nothing loaded
// later) and which of its brick columns hold data. Immutable once made, so any number of threads
// decode bricks from it at once.
struct ParsedShard {
  std::unique_ptr<const detail::VdbShard> vdb;  // its grids (shard_reader.cpp)
  int64_t bytes = 0;  // what the parsed shard holds in memory
};

// Per shard, for the store's lifetime: the load lock (one parse of a shard at a time), the parsed
// shard while someone holds it or the open-shard LRU keeps it, and its occupancy (a byte per brick
// column and grid, kept after the parsed shard is dropped: IsBrickStored and blank bricks then need
// no read).
struct ShardSlot {
  std::mutex mu;
  std::weak_ptr<const ParsedShard> parsed;
  std::atomic<bool> occupancy_known{false};
  std::vector<uint8_t> occupied[3];
};

class StoreImpl final : public Store {
 public:
  StoreImpl(std::string path, Manifest m, StoreOptions opt)
      : path_(std::move(path)), id_(StoreIdFromPath(path_)), m_(std::move(m)), opt_(std::move(opt)) {
    if (!opt_.cache) opt_.cache = std::make_shared<BrickCache>(opt_.default_cache_bytes);
    if (!opt_.source) opt_.source = LocalShardSource(path_);
    number_ = g_store_counter.fetch_add(1);
    for (const auto& l : m_.levels) grids_.push_back(LevelGrid{l.dims, m_.brick, m_.shard_xy});
    present_.resize(m_.levels.size());
    slots_.resize(m_.levels.size());
    if (m_.format_version < 2 || m_.store_uuid.empty())
      health_.warning = "store format version " + std::to_string(m_.format_version) +
                        " has no manifest checksum and no shard identity (every file's size and "
                        "CRC-32C are still checked); re-ingest it to add them";
  }

  // Checks what can be checked without reading voxel data: the manifest's file list against the
  // shard naming, every listed file present with its recorded size, no file the manifest does not
  // list. Errors: DataLoss naming the first file at fault.
  Status Init() {
    if (m_.format_version >= 2 && m_.store_uuid.empty())
      return DataLoss("manifest.json of format version " + std::to_string(m_.format_version) +
                      " has no store_uuid");
    // A version 1 manifest has its smallest shard probed below.
    const FileEntry* probe = nullptr;
    int probe_level = 0;
    Index3 probe_shard;
    for (const auto& [rel, entry] : m_.files) {
      int level;
      Index3 s;
      if (!ParseShardRel(rel, &level, &s)) continue;
      if (level < 0 || level >= m_.level_count() || ShardPath(level, s) != rel ||
          !Box3::FromDims(grids_[static_cast<size_t>(level)].ShardCount()).Contains(s))
        return DataLoss("manifest lists an unexpected file " + rel);
      const int64_t linear = grids_[static_cast<size_t>(level)].ShardLinear(s);
      present_[static_cast<size_t>(level)][linear] = &entry;
      slots_[static_cast<size_t>(level)][linear] = std::make_unique<ShardSlot>();
      if (!probe || entry.size < probe->size) probe = &entry, probe_level = level, probe_shard = s;
    }
    for (const auto& [rel, entry] : m_.files) {
      auto size = opt_.source->Size(rel);
      if (!size.ok()) {
        if (size.status().code() == StatusCode::kNotFound)
          return DataLoss("store file " + rel + " is missing");
        return DataLoss(size.status().message());
      }
      if (*size != entry.size)
        return DataLoss("store file " + rel + " is truncated or altered: " + std::to_string(*size) +
                        " bytes, the manifest says " + std::to_string(entry.size));
    }
    SKYBRICK_RETURN_IF_ERROR(CheckUnlisted(/*all=*/nullptr));
    // Each level's count of stored shards against the files listed for it (a shard deleted with its
    // entry, the manifest re-checksummed, leaves the count behind).
    for (size_t l = 0; l < m_.levels.size(); ++l)
      if (static_cast<int64_t>(present_[l].size()) != m_.levels[l].shards_stored)
        return DataLoss("manifest.json lists " + std::to_string(present_[l].size()) + " shard files for level " +
                        std::to_string(l) + ", but its levels entry says " +
                        std::to_string(m_.levels[l].shards_stored) + " are stored");
    // A version 1 manifest: one shard (the smallest) is read, verified and parsed now, so that a
    // later store's manifest rewritten as version 1 (checksum and identity removed, which would
    // let its metadata be edited) is damage at open, not at the first read of voxels.
    if (m_.store_uuid.empty() && probe) {
      auto r = LoadShard(probe_level, probe_shard, *probe);
      if (!r.ok()) return r.status();
    }
    return Status::Ok();
  }

  const Manifest& manifest() const override { return m_; }
  const std::string& path() const override { return path_; }
  const std::string& id() const override { return id_; }
  CacheStats cache_stats() const override { return opt_.cache->Stats(); }

  StoreHealth Health() const override {
    std::lock_guard<std::mutex> lock(health_mu_);
    return health_;
  }

  Result<ShardView> Shard(int level, Method method, Index3 shard) const override {
    SKYBRICK_RETURN_IF_ERROR(CheckLevel(level, method));
    method = EffectiveMethod(level, method);
    const LevelGrid& grid = grids_[static_cast<size_t>(level)];
    if (!Box3::FromDims(grid.ShardCount()).Contains(shard))
      return InvalidArgument("shard " + shard.ToString() + " is outside level " + std::to_string(level));
    return detail::ShardViewAccess::Make(this, &grid, level, method, shard, FindSlot(level, shard),
                                         GridIndex(method));
  }

  // Reads the view's shard (ShardView::Load).
  Status LoadView(ShardView* view, ReadStats* stats) const {
    if (!view->stored() || view->loaded()) return Status::Ok();
    ReadStats local;
    SKYBRICK_ASSIGN_OR_RETURN(auto parsed, GetParsed(view->level(), view->index(), stats ? stats : &local));
    detail::ShardViewAccess::SetParsed(view, parsed, parsed->vdb.get());
    return Status::Ok();
  }

  std::shared_ptr<const Brick> CachedBrick(const ShardView& view, Index3 brick) const {
    return FindBrick(CacheKey(0, view.level(), view.method(), brick));
  }

  // ShardView::ReadBrick: the brick and the bricks `with` decoded on a miss (GetBricks), the
  // asked brick kept even if the cache is too small to hold it.
  Result<std::shared_ptr<const Brick>> ReadBrickIn(const ShardView& view, Index3 brick, const std::vector<Index3>& with,
                                                   ReadStats* stats) const {
    const int level = view.level();
    const Method method = view.method();
    const LevelGrid& grid = view.grid();
    if (!(grid.ShardOfBrick(brick) == view.index()) || !Box3::FromDims(grid.BrickCount()).Contains(brick))
      return InvalidArgument("brick " + brick.ToString() + " is not in shard " + view.index().ToString() +
                             " of level " + std::to_string(level));
    std::vector<Index3> row;
    const std::vector<Index3>* all = &with;
    if (with.empty()) {
      const Box3 sb = grid.ShardBox(view.index());
      for (int64_t y = sb.inclusive_min().y / grid.brick; y <= (sb.exclusive_max().y - 1) / grid.brick; ++y)
        for (int64_t x = sb.inclusive_min().x / grid.brick; x <= (sb.exclusive_max().x - 1) / grid.brick; ++x)
          row.push_back({x, y, brick.z});
      all = &row;
    } else {
      bool listed = false;
      const Box3 bricks = Box3::FromDims(grid.BrickCount());
      for (const Index3& b : with) {
        if (!(grid.ShardOfBrick(b) == view.index()) || !bricks.Contains(b))
          return InvalidArgument("brick " + b.ToString() + " is not in shard " + view.index().ToString() +
                                 " of level " + std::to_string(level));
        listed = listed || b == brick;
      }
      if (!listed) return InvalidArgument("brick " + brick.ToString() + " is not among the bricks to decode with it");
    }
    const BrickKey key = CacheKey(0, level, method, brick);
    std::shared_ptr<const Brick> result;
    ReadStats bulk;
    Status st = GetBricks(level, method, *all, &bulk, [&](size_t i, const Brick* b) {
      if ((*all)[i] == brick && b && !result) result = FindBrick(key);
    }, /*keep=*/&result, brick);
    if (!st.ok()) return st;
    if (stats) {
      stats->bricks_loaded += bulk.bricks_loaded;
      stats->shards_opened += bulk.shards_opened;
      if (result) ++stats->bricks_touched;
    }
    return result;
  }

  OpenShardStats open_shard_stats() const override {
    std::lock_guard<std::mutex> lock(shards_mu_);
    OpenShardStats s;
    for (const auto& e : shard_lru_) {
      ++s.shards;
      s.bytes += e.second->bytes;
    }
    return s;
  }

  Status Verify() const override {
    auto problems = VerifyAll();
    return problems.empty() ? Status::Ok() : DataLoss(problems.front());
  }

  std::vector<std::string> VerifyAll() const override {
    std::vector<std::string> problems;
    Status st = CheckUnlisted(&problems);
    if (!st.ok() && problems.empty()) problems.push_back(st.message());
    std::vector<std::pair<std::string, const FileEntry*>> files;
    for (const auto& [rel, entry] : m_.files) files.emplace_back(rel, &entry);
    std::vector<std::string> found(files.size());
    tbb::parallel_for(size_t{0}, files.size(), [&](size_t i) {
      int level;
      Index3 s;
      const std::string& rel = files[i].first;
      if (ParseShardRel(rel, &level, &s)) {
        auto r = LoadShard(level, s, *files[i].second);  // size, CRC, parse, identity
        if (!r.ok()) found[i] = r.status().message();
      } else {
        ByteBuffer buf;
        Status s = ReadVerified(rel, *files[i].second, &buf);
        if (!s.ok()) found[i] = s.message();
      }
    });
    for (auto& f : found)
      if (!f.empty()) problems.push_back(std::move(f));
    return problems;
  }

  Status ReadBox(int level, Method method, const Box3& box, float* out,
                 ReadStats* stats) const override {
    SKYBRICK_RETURN_IF_ERROR(CheckLevel(level, method));
    method = EffectiveMethod(level, method);
    const LevelGrid& grid = grids_[static_cast<size_t>(level)];
    if (!Box3::FromDims(grid.dims).Contains(box) || box.IsEmpty())
      return InvalidArgument("box " + box.ToString() + " is empty or outside level " +
                             std::to_string(level) + " (dims " + grid.dims.ToString() + ")");
    const Index3 shape = box.shape();
    const int b = grid.brick;
    // The bricks the box needs, grouped by shard: each shard is read, verified and parsed once,
    // shards in parallel, the bricks of one shard decoded in parallel from the parsed shard.
    std::map<int64_t, std::vector<Index3>> by_shard;
    for (int64_t z = box.inclusive_min().z / b; z <= (box.exclusive_max().z - 1) / b; ++z)
      for (int64_t y = box.inclusive_min().y / b; y <= (box.exclusive_max().y - 1) / b; ++y)
        for (int64_t x = box.inclusive_min().x / b; x <= (box.exclusive_max().x - 1) / b; ++x)
          by_shard[grid.ShardLinear(grid.ShardOfBrick({x, y, z}))].push_back({x, y, z});
    std::vector<const std::vector<Index3>*> groups;
    for (const auto& [k, v] : by_shard) groups.push_back(&v);
    std::atomic<int64_t> touched{0}, loaded{0}, opened{0};
    std::mutex err_mu;
    Status err;
    auto copy_brick = [&](Index3 bi, const Brick* brick) {
      // Every decoded brick is brick^3 values (edges NaN-filled), whichever decoder or cache entry
      // it came from. Its memory is mostly the brick pool's (brick_memory.h), where
      // AddressSanitizer sees no bounds: the rows read below are checked here, once per brick.
      if (brick) SKYBRICK_CHECK_EQ(brick->values.size(), static_cast<size_t>(b) * b * b);
      const Box3 part = grid.BrickBox(bi).Intersect(box);
      const Index3 bo{bi.x * b, bi.y * b, bi.z * b};
      const Index3 lo = part.inclusive_min(), hi = part.exclusive_max();
      const int64_t row = hi.x - lo.x;
      for (int64_t z = lo.z; z < hi.z; ++z)
        for (int64_t y = lo.y; y < hi.y; ++y) {
          float* dst = out + ((z - box.inclusive_min().z) * shape.y + (y - box.inclusive_min().y)) *
                                 shape.x +
                       (lo.x - box.inclusive_min().x);
          if (!brick) {
            std::fill(dst, dst + row, kNaN);
          } else {
            const float* src =
                brick->values.data() + ((z - bo.z) * b + (y - bo.y)) * b + (lo.x - bo.x);
            std::copy(src, src + row, dst);
          }
        }
    };
    tbb::parallel_for(size_t{0}, groups.size(), [&](size_t gi) {
      const std::vector<Index3>& bricks = *groups[gi];
      ReadStats local;
      auto r = GetBricks(level, method, bricks, &local, [&](size_t i, const Brick* brick) {
        copy_brick(bricks[i], brick);
      });
      touched += local.bricks_touched;
      loaded += local.bricks_loaded;
      opened += local.shards_opened;
      if (!r.ok()) {
        std::lock_guard<std::mutex> lock(err_mu);
        if (err.ok()) err = r;
      }
    });
    if (stats) {
      stats->bricks_touched += touched;
      stats->bricks_loaded += loaded;
      stats->shards_opened += opened;
    }
    return err;
  }

 private:
  static Method EffectiveMethod(int level, Method m) {
    if (level == 0) return Method::kData;
    return m == Method::kData ? Method::kMax : m;
  }

  Status CheckLevel(int level, Method) const {
    return skybrick::CheckLevel(level, m_.level_count());
  }

  static int64_t LocalBrick(const LevelGrid& grid, Index3 b) {
    const int64_t per = grid.shard_xy / grid.brick;
    return (b.y % per) * per + (b.x % per);
  }

  const FileEntry* FindEntry(int level, Index3 s) const {
    const auto& map = present_[static_cast<size_t>(level)];
    auto it = map.find(grids_[static_cast<size_t>(level)].ShardLinear(s));
    return it == map.end() ? nullptr : it->second;
  }
  ShardSlot* FindSlot(int level, Index3 s) const {
    const auto& map = slots_[static_cast<size_t>(level)];
    auto it = map.find(grids_[static_cast<size_t>(level)].ShardLinear(s));
    return it == map.end() ? nullptr : it->second.get();
  }

  // A decoded brick from the cache: only decoded bricks live under kind 0.
  std::shared_ptr<const Brick> FindBrick(const BrickKey& key) const {
    return std::static_pointer_cast<const Brick>(opt_.cache->Find(key));
  }

  std::shared_ptr<const CacheEntry> FindDerivedEntry(uint32_t kind, int level, Method method, Index3 at) const override {
    return opt_.cache->Find(CacheKey(kind, level, method, at));
  }
  void KeepDerivedEntry(uint32_t kind, int level, Method method, Index3 at,
                        std::shared_ptr<const CacheEntry> entry) const override {
    opt_.cache->Insert(CacheKey(kind, level, method, at), std::move(entry));
  }

  // The cache key of a brick: this store's number; the kind of entry (0: the decoded brick, k:
  // a user's derived kind k, DerivedKind::id()), the level and the grid; the brick's linear index
  // in its level (or another Index3 of the level's brick grid, for a derived kind).
  BrickKey CacheKey(uint64_t kind, int level, Method method, Index3 brick) const {
    const Index3 nb = grids_[static_cast<size_t>(level)].BrickCount();
    BrickKey k;
    k.words[0] = number_;
    k.words[1] = (kind << 16) | (static_cast<uint64_t>(level) << 8) |
                 static_cast<uint64_t>(GridIndex(EffectiveMethod(level, method)));
    k.words[2] = static_cast<uint64_t>((brick.z * nb.y + brick.y) * nb.x + brick.x);
    return k;
  }

  // Remembers the first damage found, for Health(); returns it.
  Status Damaged(Status st) const {
    if (st.code() == StatusCode::kDataLoss) {
      std::lock_guard<std::mutex> lock(health_mu_);
      if (!health_.damaged) {
        health_.damaged = true;
        health_.reason = st.message();
      }
    }
    return st;
  }

  // The whole file, checked against its manifest entry: only bytes that pass reach a parser.
  Status ReadVerified(const std::string& rel, const FileEntry& entry, ByteBuffer* buf) const {
    Status st = opt_.source->ReadWhole(rel, entry.size, buf);
    if (st.code() == StatusCode::kNotFound) return DataLoss("store file " + rel + " is missing");
    SKYBRICK_RETURN_IF_ERROR(st);
    if (static_cast<int64_t>(buf->size()) != entry.size)
      return DataLoss("store file " + rel + " is truncated or altered: " +
                      (static_cast<int64_t>(buf->size()) > entry.size
                           ? std::string("more than ") + std::to_string(entry.size)
                           : std::to_string(buf->size())) +
                      " bytes, the manifest says " + std::to_string(entry.size));
    const uint32_t crc = Crc32c(0, buf->data(), buf->size());
    if (crc != entry.crc32c)
      return DataLoss("store file " + rel + " is corrupt: its CRC-32C is " + Hex32(crc) +
                      ", the manifest records " + Hex32(entry.crc32c));
    return Status::Ok();
  }

  // Reads, verifies and parses one shard, and checks it is the shard it should be.
  Result<std::shared_ptr<ParsedShard>> LoadShard(int level, Index3 s, const FileEntry& entry) const {
    // Isolated: should the parse run parallel work, this thread must not take an outer task that
    // would load another shard into the same per-thread buffer.
    Result<std::shared_ptr<ParsedShard>> r = Internal("not loaded");
    tbb::this_task_arena::isolate([&] { r = LoadShardIsolated(level, s, entry); });
    return r;
  }
  Result<std::shared_ptr<ParsedShard>> LoadShardIsolated(int level, Index3 s, const FileEntry& entry) const {
    const std::string rel = ShardPath(level, s);
    // One buffer per thread, kept: its pages are faulted in once, not for every shard.
    thread_local ByteBuffer buf;
    SKYBRICK_RETURN_IF_ERROR(ReadVerified(rel, entry, &buf));
    // The native reader (shard_reader.cpp): bounds-checked, and no OpenVDB to load.
    SKYBRICK_ASSIGN_OR_RETURN(auto vdb, detail::ParseShardNative(buf.data(), buf.size(), rel, level, s,
                                                                 m_.store_uuid, grids_[static_cast<size_t>(level)]));
    auto parsed = std::make_shared<ParsedShard>();
    parsed->bytes = vdb->MemoryBytes();
    parsed->vdb = std::move(vdb);
    return parsed;
  }

  // Occupancy of every grid of a parsed shard: which brick columns hold an active leaf or tile.
  void MarkOccupancy(const LevelGrid& grid, Index3 s, const ParsedShard& p, ShardSlot* slot) const {
    p.vdb->MarkOccupancy(grid, s, slot->occupied);
    slot->occupancy_known.store(true, std::memory_order_release);
  }

  // The parsed shard: from the open-shard LRU or read now (one reader per shard at a time).
  Result<std::shared_ptr<const ParsedShard>> GetParsed(int level, Index3 s, ReadStats* stats) const {
    ShardSlot* slot = FindSlot(level, s);
    const FileEntry* entry = FindEntry(level, s);
    if (!slot || !entry) return Internal("no shard " + ShardPath(level, s));
    const ShardKey key{level, grids_[static_cast<size_t>(level)].ShardLinear(s)};
    std::lock_guard<std::mutex> load_lock(slot->mu);
    if (auto p = slot->parsed.lock()) {
      // Its bytes were verified when read; a file changed since (cut, replaced in place) is damage
      // all the same, seen by one stat.
      const std::string rel = ShardPath(level, s);
      auto size = opt_.source->Size(rel);
      if (!size.ok() || *size != entry->size) {
        slot->parsed.reset();
        {
          std::lock_guard<std::mutex> lock(shards_mu_);
          auto it = shard_index_.find(key);
          if (it != shard_index_.end()) {
            shard_lru_.erase(it->second);
            shard_index_.erase(it);
          }
        }
        return Damaged(DataLoss("store file " + rel + " changed on disk: " +
                                (size.ok() ? std::to_string(*size) + " bytes, the manifest says " +
                                                 std::to_string(entry->size)
                                           : size.status().message())));
      }
      std::lock_guard<std::mutex> lock(shards_mu_);
      auto it = shard_index_.find(key);
      if (it != shard_index_.end()) shard_lru_.splice(shard_lru_.begin(), shard_lru_, it->second);
      return p;
    }
    auto loaded = LoadShard(level, s, *entry);
    if (!loaded.ok()) return Damaged(loaded.status());
    std::shared_ptr<const ParsedShard> p = std::move(loaded).value();
    // Once known, occupancy is read without the lock: never rewritten (a re-read shard has the
    // same bytes, verified).
    if (!slot->occupancy_known.load(std::memory_order_acquire))
      MarkOccupancy(grids_[static_cast<size_t>(level)], s, *p, slot);
    slot->parsed = p;
    ++stats->shards_opened;
    std::lock_guard<std::mutex> lock(shards_mu_);
    auto it = shard_index_.find(key);
    if (it != shard_index_.end()) {
      it->second->second = p;
      shard_lru_.splice(shard_lru_.begin(), shard_lru_, it->second);
    } else {
      shard_lru_.emplace_front(key, p);
      shard_index_[key] = shard_lru_.begin();
    }
    TrimShards();
    return p;
  }

  // The bricks `bricks` (all in one shard) of grid `method`: each from the cache, blank from the
  // shard's occupancy, or decoded (in parallel) from the shard read once. Calls fn(i, brick or null)
  // once per brick, from any thread. `wanted` (with keep) is a brick the caller needs even if the
  // cache is too small to keep it.
  Status GetBricks(int level, Method method, const std::vector<Index3>& bricks, ReadStats* stats,
                   const std::function<void(size_t, const Brick*)>& fn,
                   std::shared_ptr<const Brick>* keep = nullptr, Index3 wanted = {}) const {
    const LevelGrid& grid = grids_[static_cast<size_t>(level)];
    const Index3 s = grid.ShardOfBrick(bricks.front());
    ShardSlot* slot = FindSlot(level, s);
    if (!slot) {  // a blank shard is not stored
      for (size_t i = 0; i < bricks.size(); ++i) fn(i, nullptr);
      return Status::Ok();
    }
    const int g = GridIndex(method);
    std::vector<size_t> missing;
    for (size_t i = 0; i < bricks.size(); ++i) {
      if (slot->occupancy_known.load(std::memory_order_acquire)) {
        const auto& occ = slot->occupied[g];
        if (occ.empty() || !occ[static_cast<size_t>(LocalBrick(grid, bricks[i]))]) {
          fn(i, nullptr);
          continue;
        }
      }
      if (auto hit = FindBrick(CacheKey(0, level, method, bricks[i]))) {
        ++stats->bricks_touched;
        fn(i, hit.get());
        continue;
      }
      missing.push_back(i);
    }
    if (missing.empty()) return Status::Ok();
    SKYBRICK_ASSIGN_OR_RETURN(auto parsed, GetParsed(level, s, stats));
    const detail::VdbShard& vdb = *parsed->vdb;
    std::atomic<int64_t> touched{0}, loaded{0};
    std::mutex keep_mu;
    // Isolated: a worker waiting here must not pick up an outer task that needs this shard's lock.
    tbb::this_task_arena::isolate([&] {
      tbb::parallel_for(size_t{0}, missing.size(), [&](size_t k) {
        const size_t i = missing[k];
        std::shared_ptr<Brick> brick = vdb.DecodeBrick(g, grid, bricks[i]);
        if (brick) {
          ++touched;
          ++loaded;
          const BrickKey key = CacheKey(0, level, method, bricks[i]);
          opt_.cache->Insert(key, brick);
          if (keep && bricks[i] == wanted) {
            std::lock_guard<std::mutex> lock(keep_mu);
            *keep = brick;
          } else if (keep) {
            // Decoded ahead of a single-brick read: evicted first, so that a small cache keeps
            // what its users asked for (the renderer's padded bricks) over the guesses.
            opt_.cache->Demote(key);
          }
        }
        fn(i, brick.get());
      });
    });
    stats->bricks_touched += touched;
    stats->bricks_loaded += loaded;
    std::lock_guard<std::mutex> lock(shards_mu_);
    TrimShards();
    return Status::Ok();
  }

  // Drops least recently used parsed shards beyond the count or byte limit (never the newest). A
  // shard still in use by a reader stays alive through its shared_ptr until that read ends.
  void TrimShards() const {
    int64_t bytes = 0;
    for (const auto& e : shard_lru_) bytes += e.second->bytes;
    while (shard_lru_.size() > 1 &&
           (static_cast<int>(shard_lru_.size()) > std::max(1, opt_.max_open_shards) ||
            bytes > opt_.max_open_shard_bytes)) {
      bytes -= shard_lru_.back().second->bytes;
      shard_index_.erase(shard_lru_.back().first);
      shard_lru_.pop_back();
    }
  }

  // Every store entry that is not manifest.json and not listed: damage (a stray, a leftover, a
  // shard whose entry was removed, a symlink). Appends all to *all when given; else the first is
  // the error.
  Status CheckUnlisted(std::vector<std::string>* all) const {
    auto listed = opt_.source->List();
    if (!listed.ok()) {
      if (all) all->push_back(listed.status().message());
      return listed.status();
    }
    for (const std::string& rel : *listed) {
      if (rel == kManifestName || m_.files.count(rel)) continue;
      const std::string why = "store holds a file the manifest does not list: " + rel;
      if (!all) return DataLoss(why);
      all->push_back(why);
    }
    if (all) {
      std::set<std::string> on_disk(listed->begin(), listed->end());
      for (const auto& [rel, e] : m_.files)
        if (!on_disk.count(rel)) all->push_back("store file " + rel + " is missing");
    }
    return Status::Ok();
  }

  std::string path_, id_;
  Manifest m_;
  StoreOptions opt_;
  uint64_t number_ = 0;
  std::vector<LevelGrid> grids_;
  std::vector<std::unordered_map<int64_t, const FileEntry*>> present_;
  std::vector<std::unordered_map<int64_t, std::unique_ptr<ShardSlot>>> slots_;
  using ShardKey = std::pair<int, int64_t>;
  mutable std::mutex shards_mu_;
  mutable std::list<std::pair<ShardKey, std::shared_ptr<const ParsedShard>>> shard_lru_;
  mutable std::map<ShardKey, std::list<std::pair<ShardKey, std::shared_ptr<const ParsedShard>>>::iterator>
      shard_index_;
  mutable std::mutex health_mu_;
  mutable StoreHealth health_;
};

// Every view is made by a StoreImpl (Store::Shard), the only Store there is.
const StoreImpl& ImplOf(const ShardView& view) {
  return *static_cast<const StoreImpl*>(detail::ShardViewAccess::Owner(view));
}

}  // namespace

Status ShardView::Load(ReadStats* stats) { return ImplOf(*this).LoadView(this, stats); }

void ShardView::DecodeInto(const BoxInto* parts, size_t n, int64_t sy, int64_t sz) const {
  const int g = GridIndex(method_);
  for (size_t i = 0; i < n; ++i) vdb_->DecodeBoxInto(g, *grid_, parts[i].box, parts[i].out, sy, sz);
}

std::shared_ptr<const Brick> ShardView::CachedBrick(Index3 brick) const { return ImplOf(*this).CachedBrick(*this, brick); }

Result<std::shared_ptr<const Brick>> ShardView::ReadBrick(Index3 brick, const std::vector<Index3>& with,
                                                          ReadStats* stats) const {
  return ImplOf(*this).ReadBrickIn(*this, brick, with, stats);
}

namespace {
// The view of the shard holding `brick`, after the level and brick checks ReadBrick and
// IsBrickStored make.
Result<ShardView> ShardOfBrick(const Store& store, int level, Method method, Index3 brick) {
  const Manifest& m = store.manifest();
  SKYBRICK_RETURN_IF_ERROR(CheckLevel(level, m.level_count()));
  const LevelGrid grid{m.levels[static_cast<size_t>(level)].dims, m.brick, m.shard_xy};
  if (!Box3::FromDims(grid.BrickCount()).Contains(brick))
    return InvalidArgument("brick " + brick.ToString() + " is outside level " + std::to_string(level));
  return store.Shard(level, method, grid.ShardOfBrick(brick));
}
}  // namespace

Result<std::shared_ptr<const Brick>> Store::ReadBrick(int level, Method method, Index3 brick, ReadStats* stats) const {
  SKYBRICK_ASSIGN_OR_RETURN(const ShardView view, ShardOfBrick(*this, level, method, brick));
  if (auto hit = view.CachedBrick(brick)) {
    if (stats) ++stats->bricks_touched;
    return hit;
  }
  return view.ReadBrick(brick, {}, stats);
}

Result<bool> Store::IsBrickStored(int level, Method method, Index3 brick, ReadStats* stats) const {
  SKYBRICK_ASSIGN_OR_RETURN(ShardView view, ShardOfBrick(*this, level, method, brick));
  if (!view.stored()) return false;
  if (!view.topology_known()) {
    ReadStats local;
    SKYBRICK_RETURN_IF_ERROR(view.Load(&local));
    if (stats) stats->shards_opened += local.shards_opened;
  }
  return view.KnownStored(brick);
}

Result<std::shared_ptr<Store>> Store::Open(const std::string& path_text, StoreOptions options) {
  std::string path = path_text;
  while (path.size() > 1 && path.back() == '/') path.pop_back();
  std::error_code ec;
  if (!fs::is_directory(path, ec)) return NotFound("no store at " + path);
  if (!options.source) options.source = LocalShardSource(path);
  // A manifest lists one entry per file: even a 2^40-voxel cube's is well under this.
  constexpr int64_t kMaxManifestBytes = int64_t{1} << 30;
  if (auto size = options.source->Size(kManifestName); size.ok() && *size > kMaxManifestBytes)
    return DataLoss(path + ": manifest.json is " + std::to_string(*size) + " bytes, more than any store needs");
  ByteBuffer text;
  Status read = options.source->ReadWhole(kManifestName, -1, &text);
  if (read.code() == StatusCode::kNotFound)
    return NotFound(path + " is not a skybrick store (no " + kManifestName + ")");
  if (!read.ok()) return DataLoss(path + ": " + read.message());
  auto m = ManifestFromJson(std::string(text.data(), text.size()));
  if (!m.ok()) return DataLoss(path + ": " + m.status().message());
  if (m->level_count() != LevelCount(m->dims, m->brick))
    return DataLoss(path + ": manifest has " + std::to_string(m->level_count()) +
                    " levels, the pyramid convention gives " +
                    std::to_string(LevelCount(m->dims, m->brick)));
  auto impl = std::make_shared<StoreImpl>(path, std::move(m).value(), std::move(options));
  Status st = impl->Init();
  if (!st.ok()) return DataLoss(path + ": " + st.message());
  return std::shared_ptr<Store>(impl);
}

}  // namespace skybrick
