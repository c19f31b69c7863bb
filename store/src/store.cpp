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
#include <openvdb/io/File.h>
#include <sstream>
#include <unordered_map>

#include "skybrick/store/writer.h"
#include "vdb.h"

namespace skybrick {

namespace fs = std::filesystem;

std::string StoreIdFromPath(const std::string& path) {
  std::string p = path;
  while (p.size() > 1 && p.back() == '/') p.pop_back();
  return fs::path(p).stem().string();
}

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr int kLeaf = 8;
std::atomic<uint64_t> g_store_counter{1};

int GridIndex(Method m) { return m == Method::kData ? 0 : (m == Method::kMax ? 1 : 2); }

// One open shard file. Its topology is in memory; voxel buffers are decoded by OpenVDB on first
// touch, copied into a Brick, and then stolen from the tree so the tree never holds decoded data:
// decoded data lives only in the BrickCache, under its byte budget. A brick needed again after that
// re-reads the grid's topology (cheap) and decodes again.
class Shard {
 public:
  Shard(std::string path, std::string rel, int level, Index3 shard, const LevelGrid& grid, int64_t expected_size)
      : path_(std::move(path)), rel_(std::move(rel)), level_(level), shard_(shard), grid_(grid),
        expected_size_(expected_size) {}

  // The file must still have the size the manifest records: a file truncated under a memory
  // mapping raises SIGBUS on access instead of an error, so decoding checks before touching it.
  // (A truncation racing a decode already under way is not caught; see docs/operations.md.)
  Status CheckSize() const {
    struct stat st;
    if (::stat(path_.c_str(), &st) != 0)
      return DataLoss("store file " + rel_ + " is missing: " + std::strerror(errno));
    if (expected_size_ >= 0 && st.st_size != expected_size_)
      return DataLoss("store file " + rel_ + " changed on disk: " + std::to_string(st.st_size) +
                      " bytes, the manifest records " + std::to_string(expected_size_));
    return Status::Ok();
  }

  Status Open() {
    SKYBRICK_RETURN_IF_ERROR(CheckSize());
    try {
      file_ = std::make_unique<openvdb::io::File>(path_);
      // Files under the copy limit are otherwise first copied to a temporary file.
      file_->setCopyMaxBytes(0);
      file_->open(/*delayLoad=*/true);
    } catch (const std::exception& e) {
      return DataLoss("store file " + rel_ + " is corrupt: " + e.what());
    }
    return Status::Ok();
  }

  // Fills `brick` (global brick index) into `out`; returns false when the brick is blank.
  Result<bool> Decode(Method method, Index3 brick, Brick* out) {
    std::lock_guard<std::mutex> lock(mu_);
    SKYBRICK_RETURN_IF_ERROR(CheckSize());
    SKYBRICK_RETURN_IF_ERROR(EnsureGrid(method));
    const int g = GridIndex(method);
    const int64_t local = LocalBrick(brick);
    if (!occupied_[g][static_cast<size_t>(local)]) return false;
    if (consumed_[g][static_cast<size_t>(local)]) {
      grids_[g].reset();
      SKYBRICK_RETURN_IF_ERROR(EnsureGrid(method));
    }
    const int b = grid_.brick;
    out->values.assign(static_cast<size_t>(b) * b * b, kNaN);
    const Box3 box = grid_.BrickBox(brick);
    const Index3 o = {brick.x * b, brick.y * b, brick.z * b};
    auto& tree = grids_[g]->tree();
    try {
      for (int64_t z = box.inclusive_min().z; z < box.exclusive_max().z; z += kLeaf)
        for (int64_t y = box.inclusive_min().y; y < box.exclusive_max().y; y += kLeaf)
          for (int64_t x = box.inclusive_min().x; x < box.exclusive_max().x; x += kLeaf) {
            const openvdb::Coord c(static_cast<int>(x), static_cast<int>(y), static_cast<int>(z));
            auto* leaf = tree.probeLeaf(c);
            if (leaf) {
              const float* data = leaf->buffer().data();  // decodes from the mapped file
              for (int i = 0; i < 512; ++i) {
                if (!leaf->isValueOn(static_cast<openvdb::Index>(i))) continue;
                const int lx = i >> 6, ly = (i >> 3) & 7, lz = i & 7;
                out->values[static_cast<size_t>(((z - o.z + lz) * b + (y - o.y + ly)) * b +
                                                (x - o.x + lx))] = data[i];
              }
              delete tree.stealNode<openvdb::FloatTree::LeafNodeType>(c, 0.f, false);
            } else {
              float v;
              if (!tree.probeValue(c, v)) continue;
              for (int lz = 0; lz < kLeaf; ++lz)
                for (int ly = 0; ly < kLeaf; ++ly)
                  for (int lx = 0; lx < kLeaf; ++lx)
                    out->values[static_cast<size_t>(((z - o.z + lz) * b + (y - o.y + ly)) * b +
                                                    (x - o.x + lx))] = v;
            }
          }
    } catch (const std::exception& e) {
      grids_[g].reset();
      return DataLoss("store file " + rel_ + " is corrupt: " + e.what());
    }
    consumed_[g][static_cast<size_t>(local)] = 1;
    bytes_ += static_cast<int64_t>(b) * b * b * 4;
    return true;
  }

  // Topology of the grids read so far plus the mapped file bytes decoding touched: what this shard
  // costs in RSS while open.
  int64_t Bytes() const { return bytes_.load(); }

  Result<bool> IsOccupied(Method method, Index3 brick) {
    std::lock_guard<std::mutex> lock(mu_);
    SKYBRICK_RETURN_IF_ERROR(EnsureGrid(method));
    return occupied_[GridIndex(method)][static_cast<size_t>(LocalBrick(brick))] != 0;
  }

 private:
  int64_t PerSide() const { return grid_.shard_xy / grid_.brick; }
  int64_t LocalBrick(Index3 b) const {
    const int64_t per = PerSide();
    return (b.y % per) * per + (b.x % per);
  }

  Status EnsureGrid(Method method) {
    const int g = GridIndex(method);
    if (grids_[g]) return Status::Ok();
    try {
      if (!file_->hasGrid(MethodName(method)))
        return DataLoss("store file " + rel_ + " has no grid '" + MethodName(method) + "'");
      grids_[g] = openvdb::gridPtrCast<openvdb::FloatGrid>(file_->readGrid(MethodName(method)));
      if (!grids_[g])
        return DataLoss("store file " + rel_ + ": grid '" + MethodName(method) + "' is not float");
      bytes_ += static_cast<int64_t>(grids_[g]->tree().memUsage());
    } catch (const std::exception& e) {
      return DataLoss("store file " + rel_ + " is corrupt: " + e.what());
    }
    const int64_t per = PerSide();
    auto& occ = occupied_[g];
    if (occ.empty()) {
      occ.assign(static_cast<size_t>(per * per), 0);
      const auto& tree = grids_[g]->tree();
      const Box3 sbox = grid_.ShardBox(shard_);
      auto mark = [&](const openvdb::CoordBBox& bb) {
        for (int64_t y = bb.min().y(); y <= bb.max().y(); y += grid_.brick)
          for (int64_t x = bb.min().x(); x <= bb.max().x(); x += grid_.brick) {
            if (!sbox.Contains(Index3{x, y, sbox.inclusive_min().z})) continue;
            occ[static_cast<size_t>(LocalBrick({x / grid_.brick, y / grid_.brick, 0}))] = 1;
          }
      };
      for (auto it = tree.cbeginLeaf(); it; ++it) {
        openvdb::CoordBBox bb(it->origin(), it->origin().offsetBy(kLeaf - 1));
        mark(bb);
      }
      auto vit = tree.cbeginValueOn();
      vit.setMaxDepth(openvdb::FloatTree::RootNodeType::LEVEL - 1);  // tiles only: no buffer loads
      for (; vit; ++vit) {
        openvdb::CoordBBox bb;
        vit.getBoundingBox(bb);
        mark(bb);
      }
    }
    consumed_[g].assign(static_cast<size_t>(per * per), 0);
    return Status::Ok();
  }

  std::mutex mu_;
  std::string path_, rel_;
  int level_;
  Index3 shard_;
  LevelGrid grid_;
  int64_t expected_size_;  // from the manifest; -1 when it lists none
  std::unique_ptr<openvdb::io::File> file_;
  openvdb::FloatGrid::Ptr grids_[3];
  std::vector<uint8_t> occupied_[3], consumed_[3];
  std::atomic<int64_t> bytes_{0};
};

class StoreImpl final : public Store {
 public:
  StoreImpl(std::string path, Manifest m, StoreOptions opt)
      : path_(std::move(path)), id_(StoreIdFromPath(path_)), m_(std::move(m)), opt_(std::move(opt)) {
    if (!opt_.cache) opt_.cache = std::make_shared<BrickCache>(opt_.default_cache_bytes);
    number_ = g_store_counter.fetch_add(1);
    for (const auto& l : m_.levels) grids_.push_back(LevelGrid{l.dims, m_.brick, m_.shard_xy});
    present_.resize(m_.levels.size());
  }

  Status Init() {
    for (const auto& [rel, entry] : m_.files) {
      int level;
      long long sz, sx, sy;
      char tail;
      if (std::sscanf(rel.c_str(), "L%d/z%lld/x%lld_y%lld.vd%c", &level, &sz, &sx, &sy, &tail) != 5)
        continue;
      if (level < 0 || level >= m_.level_count() || ShardPath(level, {sx, sy, sz}) != rel)
        return DataLoss("manifest lists an unexpected file " + rel);
      present_[static_cast<size_t>(level)][grids_[static_cast<size_t>(level)].ShardLinear(
          {sx, sy, sz})] = &entry;
    }
    for (const auto& [rel, entry] : m_.files) {
      struct stat st;
      const std::string full = path_ + "/" + rel;
      if (::stat(full.c_str(), &st) != 0) return DataLoss("store file " + rel + " is missing");
      if (st.st_size != entry.size)
        return DataLoss("store file " + rel + " is truncated or altered: " +
                        std::to_string(st.st_size) + " bytes, the manifest says " +
                        std::to_string(entry.size));
    }
    return Status::Ok();
  }

  const Manifest& manifest() const override { return m_; }
  const std::string& path() const override { return path_; }
  const std::string& id() const override { return id_; }
  CacheStats cache_stats() const override { return opt_.cache->Stats(); }

  BrickKey DerivedKey(uint32_t kind, int level, Method method, Index3 brick) const override {
    return CacheKey(uint64_t{kind} + 1, level, method, brick);
  }
  std::shared_ptr<const CacheEntry> FindDerived(const BrickKey& key) const override { return opt_.cache->Find(key); }
  void KeepDerived(const BrickKey& key, std::shared_ptr<const CacheEntry> derived) const override {
    opt_.cache->Insert(key, std::move(derived));
  }

  OpenShardStats open_shard_stats() const override {
    std::lock_guard<std::mutex> lock(shards_mu_);
    OpenShardStats s;
    for (const auto& e : shard_lru_) {
      ++s.shards;
      s.bytes += e.second->Bytes();
    }
    return s;
  }

  Status Verify() const override {
    for (const auto& [rel, entry] : m_.files) {
      auto actual = ChecksumFile(path_ + "/" + rel);
      if (!actual.ok()) return DataLoss("store file " + rel + " cannot be read: " + actual.status().message());
      if (actual->size != entry.size || actual->crc32c != entry.crc32c)
        return DataLoss("store file " + rel + " is corrupt: its checksum differs from the manifest");
    }
    return Status::Ok();
  }

  Status ReadBox(int level, Method method, const Box3& box, float* out,
                 ReadStats* stats) const override {
    SKYBRICK_RETURN_IF_ERROR(CheckLevel(level, method));
    const LevelGrid& grid = grids_[static_cast<size_t>(level)];
    if (!Box3::FromDims(grid.dims).Contains(box) || box.IsEmpty())
      return InvalidArgument("box " + box.ToString() + " is empty or outside level " +
                             std::to_string(level) + " (dims " + grid.dims.ToString() + ")");
    const Index3 shape = box.shape();
    const int b = grid.brick;
    std::vector<Index3> bricks;
    for (int64_t z = box.inclusive_min().z / b; z <= (box.exclusive_max().z - 1) / b; ++z)
      for (int64_t y = box.inclusive_min().y / b; y <= (box.exclusive_max().y - 1) / b; ++y)
        for (int64_t x = box.inclusive_min().x / b; x <= (box.exclusive_max().x - 1) / b; ++x)
          bricks.push_back({x, y, z});
    std::atomic<int64_t> touched{0}, loaded{0}, opened{0};
    std::mutex err_mu;
    Status err;
    tbb::parallel_for(size_t{0}, bricks.size(), [&](size_t i) {
      ReadStats local;
      auto r = GetBrick(level, method, bricks[i], &local);
      touched += local.bricks_touched;
      loaded += local.bricks_loaded;
      opened += local.shards_opened;
      if (!r.ok()) {
        std::lock_guard<std::mutex> lock(err_mu);
        if (err.ok()) err = r.status();
        return;
      }
      const Box3 part = grid.BrickBox(bricks[i]).Intersect(box);
      const Brick* brick = r.value().get();
      const Index3 bo{bricks[i].x * b, bricks[i].y * b, bricks[i].z * b};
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
    });
    if (stats) {
      stats->bricks_touched += touched;
      stats->bricks_loaded += loaded;
      stats->shards_opened += opened;
    }
    return err;
  }

  Result<std::shared_ptr<const Brick>> ReadBrick(int level, Method method, Index3 brick,
                                                 ReadStats* stats) const override {
    SKYBRICK_RETURN_IF_ERROR(CheckLevel(level, method));
    Index3 n = grids_[static_cast<size_t>(level)].BrickCount();
    if (!Box3::FromDims(n).Contains(brick))
      return InvalidArgument("brick " + brick.ToString() + " is outside level " +
                             std::to_string(level));
    ReadStats local;
    auto r = GetBrick(level, method, brick, &local);
    if (stats) {
      stats->bricks_touched += local.bricks_touched;
      stats->bricks_loaded += local.bricks_loaded;
      stats->shards_opened += local.shards_opened;
    }
    return r;
  }

  Result<bool> IsBrickStored(int level, Method method, Index3 brick,
                             ReadStats* stats) const override {
    SKYBRICK_RETURN_IF_ERROR(CheckLevel(level, method));
    const LevelGrid& grid = grids_[static_cast<size_t>(level)];
    if (!Box3::FromDims(grid.BrickCount()).Contains(brick))
      return InvalidArgument("brick " + brick.ToString() + " is outside level " +
                             std::to_string(level));
    const Index3 s = grid.ShardOfBrick(brick);
    if (!FindEntry(level, s)) return false;
    ReadStats local;
    SKYBRICK_ASSIGN_OR_RETURN(auto shard, GetShard(level, s, &local));
    if (stats) stats->shards_opened += local.shards_opened;
    return shard->IsOccupied(EffectiveMethod(level, method), brick);
  }

 private:
  static Method EffectiveMethod(int level, Method m) {
    if (level == 0) return Method::kData;
    return m == Method::kData ? Method::kMax : m;
  }

  Status CheckLevel(int level, Method) const {
    if (level < 0 || level >= m_.level_count())
      return InvalidArgument("level " + std::to_string(level) + " does not exist (levels 0.." +
                             std::to_string(m_.level_count() - 1) + ")");
    return Status::Ok();
  }

  const FileEntry* FindEntry(int level, Index3 s) const {
    const auto& map = present_[static_cast<size_t>(level)];
    auto it = map.find(grids_[static_cast<size_t>(level)].ShardLinear(s));
    return it == map.end() ? nullptr : it->second;
  }

  void Demote(int level, Method method, Index3 brick) const override {
    if (level < 0 || level >= m_.level_count()) return;
    opt_.cache->Demote(CacheKey(0, level, method, brick));
  }

  // The cache key of a brick: this store's number; the kind of entry (0: the decoded brick, k + 1:
  // a user's derived kind k), the level and the grid; the brick's linear index in its level.
  BrickKey CacheKey(uint64_t kind, int level, Method method, Index3 brick) const {
    const Index3 nb = grids_[static_cast<size_t>(level)].BrickCount();
    BrickKey k;
    k.words[0] = number_;
    k.words[1] = (kind << 16) | (static_cast<uint64_t>(level) << 8) |
                 static_cast<uint64_t>(GridIndex(EffectiveMethod(level, method)));
    k.words[2] = static_cast<uint64_t>((brick.z * nb.y + brick.y) * nb.x + brick.x);
    return k;
  }

  Result<std::shared_ptr<const Brick>> GetBrick(int level, Method method, Index3 brick,
                                                ReadStats* stats) const {
    method = EffectiveMethod(level, method);
    const LevelGrid& grid = grids_[static_cast<size_t>(level)];
    const Index3 s = grid.ShardOfBrick(brick);
    if (!FindEntry(level, s)) return std::shared_ptr<const Brick>();
    const BrickKey key = CacheKey(0, level, method, brick);
    if (auto hit = opt_.cache->Find(key)) {
      ++stats->bricks_touched;
      return std::static_pointer_cast<const Brick>(hit);  // only decoded bricks live under kind 0
    }
    SKYBRICK_ASSIGN_OR_RETURN(auto shard, GetShard(level, s, stats));
    auto out = std::make_shared<Brick>();
    SKYBRICK_ASSIGN_OR_RETURN(bool stored, shard->Decode(method, brick, out.get()));
    {
      std::lock_guard<std::mutex> lock(shards_mu_);
      TrimShards();
    }
    if (!stored) return std::shared_ptr<const Brick>();
    ++stats->bricks_touched;
    ++stats->bricks_loaded;
    float lo = std::numeric_limits<float>::infinity(), hi = -lo;
    int64_t n = 0;
    for (float v : out->values) {
      if (v == v) {
        lo = std::min(lo, v);
        hi = std::max(hi, v);
        ++n;
      }
    }
    out->min = lo;
    out->max = hi;
    out->finite_count = n;
    opt_.cache->Insert(key, out);
    return std::shared_ptr<const Brick>(out);
  }

  // Closes least recently used shards beyond the count or byte limit (never the newest). A shard
  // still in use by a reader stays alive through its shared_ptr until that read ends.
  void TrimShards() const {
    int64_t bytes = 0;
    for (const auto& e : shard_lru_) bytes += e.second->Bytes();
    while (shard_lru_.size() > 1 &&
           (static_cast<int>(shard_lru_.size()) > std::max(1, opt_.max_open_shards) ||
            bytes > opt_.max_open_shard_bytes)) {
      bytes -= shard_lru_.back().second->Bytes();
      shard_index_.erase(shard_lru_.back().first);
      shard_lru_.pop_back();
    }
  }

  Result<std::shared_ptr<Shard>> GetShard(int level, Index3 s, ReadStats* stats) const {
    const auto key = std::make_pair(level, grids_[static_cast<size_t>(level)].ShardLinear(s));
    {
      std::lock_guard<std::mutex> lock(shards_mu_);
      auto it = shard_index_.find(key);
      if (it != shard_index_.end()) {
        shard_lru_.splice(shard_lru_.begin(), shard_lru_, it->second);
        return it->second->second;
      }
    }
    const std::string rel = ShardPath(level, s);
    const auto f = m_.files.find(rel);
    auto shard = std::make_shared<Shard>(path_ + "/" + rel, rel, level, s, grids_[static_cast<size_t>(level)],
                                         f == m_.files.end() ? -1 : f->second.size);
    SKYBRICK_RETURN_IF_ERROR(shard->Open());
    ++stats->shards_opened;
    std::lock_guard<std::mutex> lock(shards_mu_);
    auto it = shard_index_.find(key);
    if (it != shard_index_.end()) return it->second->second;  // another thread won the race
    shard_lru_.emplace_front(key, shard);
    shard_index_[key] = shard_lru_.begin();
    TrimShards();
    return shard;
  }

  std::string path_, id_;
  Manifest m_;
  StoreOptions opt_;
  uint64_t number_ = 0;
  std::vector<LevelGrid> grids_;
  std::vector<std::unordered_map<int64_t, const FileEntry*>> present_;
  using ShardKey = std::pair<int, int64_t>;
  mutable std::mutex shards_mu_;
  mutable std::list<std::pair<ShardKey, std::shared_ptr<Shard>>> shard_lru_;
  mutable std::map<ShardKey, std::list<std::pair<ShardKey, std::shared_ptr<Shard>>>::iterator>
      shard_index_;
};

}  // namespace

Result<std::shared_ptr<Store>> Store::Open(const std::string& path_text, StoreOptions options) {
  detail::InitVdb();
  std::string path = path_text;
  while (path.size() > 1 && path.back() == '/') path.pop_back();
  std::error_code ec;
  if (!fs::is_directory(path, ec)) return NotFound("no store at " + path);
  const std::string mpath = path + "/" + kManifestName;
  std::ifstream in(mpath, std::ios::binary);
  if (!in) return NotFound(path + " is not a skybrick store (no " + kManifestName + ")");
  std::stringstream ss;
  ss << in.rdbuf();
  auto m = ManifestFromJson(ss.str());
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
