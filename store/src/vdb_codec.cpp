// The OpenVDB codec module (libskybrick_vdb_codec.so): the only code that links OpenVDB. The store
// loads it with dlopen on the first shard it parses or writes (vdb_codec_loader.cpp); the seam is
// vdb_codec.h. The code here was moved as it was from store.cpp (shard parse, occupancy, brick
// decode) and writer.cpp (shard encode, value scan).
#include <cmath>
#include <cstring>
#include <exception>
#include <limits>
#include <openvdb/io/File.h>
#include <openvdb/io/Stream.h>
#include <openvdb/openvdb.h>

#include "vdb.h"
#include "vdb_codec.h"

namespace skybrick::detail {

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr int kLeaf = 8;  // OpenVDB's leaf edge (FloatTree is Tree4<float, 5, 4, 3>)

int GridIndex(Method m) { return m == Method::kData ? 0 : (m == Method::kMax ? 1 : 2); }

// A read-only, seekable istream buffer over verified bytes in memory (OpenVDB's io::Stream parses
// from any istream; nothing is memory-mapped or loaded later from the file).
class MemoryInBuf : public std::streambuf {
 public:
  MemoryInBuf(const char* data, size_t size) {
    char* p = const_cast<char*>(data);
    setg(p, p, p + size);
  }

 protected:
  pos_type seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode) override {
    const off_type base = dir == std::ios_base::beg   ? 0
                          : dir == std::ios_base::cur ? static_cast<off_type>(gptr() - eback())
                                                      : static_cast<off_type>(egptr() - eback());
    const off_type p = base + off;
    if (p < 0 || p > egptr() - eback()) return pos_type(off_type(-1));
    setg(eback(), eback() + p, egptr());
    return pos_type(p);
  }
  pos_type seekpos(pos_type p, std::ios_base::openmode m) override {
    return seekoff(off_type(p), std::ios_base::beg, m);
  }
};


// Gathers one 8^3 leaf block from a dense view (blank outside the view) and adds it to the tree:
// nothing when blank, a tile when every voxel is finite with identical bits, a leaf otherwise.
// Returns whether anything was added. The source is walked row by row (x fastest) and scattered
// into OpenVDB's z-fastest leaf order, which stays in L1.
bool AddLeafBlock(openvdb::FloatTree& tree, const DenseView& view, Index3 origin) {
  alignas(64) float block[kLeaf * kLeaf * kLeaf];
  uint64_t mask[kLeaf] = {0};  // OpenVDB's NodeMask<3> words: word x holds bit (y << 3 | z)
  const Index3 vmin = view.region.inclusive_min();
  const Index3 vshape = view.region.shape();
  const int64_t ox = origin.x - vmin.x, oy = origin.y - vmin.y, oz = origin.z - vmin.z;
  const bool inside = ox >= 0 && oy >= 0 && oz >= 0 && ox + kLeaf <= vshape.x &&
                      oy + kLeaf <= vshape.y && oz + kLeaf <= vshape.z;
  int finite = 0;
  for (int z = 0; z < kLeaf; ++z) {
    for (int y = 0; y < kLeaf; ++y) {
      const int64_t gy = oy + y, gz = oz + z;
      const bool row_in = inside || (gy >= 0 && gz >= 0 && gy < vshape.y && gz < vshape.z);
      const float* row = row_in ? view.values + (gz * vshape.y + gy) * vshape.x + ox : nullptr;
      for (int x = 0; x < kLeaf; ++x) {
        float v = std::numeric_limits<float>::quiet_NaN();
        if (row && (inside || (ox + x >= 0 && ox + x < vshape.x))) v = row[x];
        const bool ok = std::isfinite(v);
        finite += ok;
        mask[x] |= static_cast<uint64_t>(ok) << ((y << 3) | z);
        block[(x << 6) | (y << 3) | z] = ok ? v : 0.f;
      }
    }
  }
  if (finite == 0) return false;
  const openvdb::Coord c(static_cast<openvdb::Int32>(origin.x), static_cast<openvdb::Int32>(origin.y),
                         static_cast<openvdb::Int32>(origin.z));
  if (finite == kLeaf * kLeaf * kLeaf) {
    uint32_t first;
    std::memcpy(&first, &block[0], 4);
    bool constant = true;
    for (int i = 1; i < 512 && constant; ++i) {
      uint32_t b;
      std::memcpy(&b, &block[i], 4);
      constant = (b == first);
    }
    if (constant) {
      tree.addTile(1, c, block[0], true);
      return true;
    }
  }
  auto* leaf = new openvdb::FloatTree::LeafNodeType(c, 0.f, false);
  std::memcpy(leaf->buffer().data(), block, sizeof block);
  auto& vm = leaf->getValueMask();
  for (int w = 0; w < kLeaf; ++w) vm.template getWord<uint64_t>(static_cast<openvdb::Index>(w)) = mask[w];
  tree.addLeaf(leaf);
  return true;
}

// A seekable output buffer (OpenVDB patches grid offsets after writing them) that keeps its
// capacity between shards, so writing a shard allocates and faults in no new memory.
class MemoryStreamBuf : public std::streambuf {
 public:
  void Reset() { size_ = pos_ = 0; }
  const char* data() const { return buf_.data(); }
  char* mutable_data() { return buf_.data(); }
  size_t size() const { return size_; }

 protected:
  std::streamsize xsputn(const char* s, std::streamsize n) override {
    const size_t end = pos_ + static_cast<size_t>(n);
    if (end > buf_.size()) buf_.resize(std::max(end, buf_.size() * 3 / 2 + 4096));
    std::memcpy(buf_.data() + pos_, s, static_cast<size_t>(n));
    pos_ = end;
    size_ = std::max(size_, pos_);
    return n;
  }
  int_type overflow(int_type c) override {
    if (c == traits_type::eof()) return traits_type::not_eof(c);
    const char ch = traits_type::to_char_type(c);
    xsputn(&ch, 1);
    return c;
  }
  pos_type seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode) override {
    const off_type base = dir == std::ios_base::beg   ? 0
                          : dir == std::ios_base::cur ? static_cast<off_type>(pos_)
                                                      : static_cast<off_type>(size_);
    const off_type p = base + off;
    if (p < 0) return pos_type(off_type(-1));
    pos_ = static_cast<size_t>(p);
    return pos_type(p);
  }
  pos_type seekpos(pos_type p, std::ios_base::openmode m) override {
    return seekoff(off_type(p), std::ios_base::beg, m);
  }

 private:
  std::vector<char> buf_;
  size_t size_ = 0, pos_ = 0;
};

// io::File::write is an ofstream around Archive::write(os, grids, seekable=true, meta); this is the
// same call on a memory buffer, so the file is byte-identical and its checksum needs no re-read.
class MemoryArchive : public openvdb::io::Archive {
 public:
  void WriteTo(std::ostream& os, const openvdb::GridCPtrVec& grids, const openvdb::MetaMap& meta) {
    write(os, grids, /*seekable=*/true, meta);
  }
};

// One shard file parsed: its grids (every voxel decoded, nothing loaded later).
class ParsedVdbShard final : public VdbShard {
 public:
  bool HasGrid(int g) const override { return grids[g] != nullptr; }
  int64_t MemoryBytes() const override { return bytes; }

  static int64_t LocalBrick(const LevelGrid& grid, Index3 b) {
    const int64_t per = grid.shard_xy / grid.brick;
    return (b.y % per) * per + (b.x % per);
  }

  // Occupancy of every grid of a parsed shard: which brick columns hold an active leaf or tile.
  void MarkOccupancy(const LevelGrid& grid, Index3 s, std::vector<uint8_t> occupied[3]) const override {
    const int64_t per = grid.shard_xy / grid.brick;
    const Box3 sbox = grid.ShardBox(s);
    for (int g = 0; g < 3; ++g) {
      if (!grids[g]) continue;
      auto& occ = occupied[g];
      occ.assign(static_cast<size_t>(per * per), 0);
      const auto& tree = grids[g]->tree();
      auto mark = [&](const openvdb::CoordBBox& bb) {
        for (int64_t y = bb.min().y(); y <= bb.max().y(); y += grid.brick)
          for (int64_t x = bb.min().x(); x <= bb.max().x(); x += grid.brick) {
            if (!sbox.Contains(Index3{x, y, sbox.inclusive_min().z})) continue;
            occ[static_cast<size_t>(LocalBrick(grid, {x / grid.brick, y / grid.brick, 0}))] = 1;
          }
      };
      for (auto it = tree.cbeginLeaf(); it; ++it)
        mark(openvdb::CoordBBox(it->origin(), it->origin().offsetBy(kLeaf - 1)));
      auto vit = tree.cbeginValueOn();
      vit.setMaxDepth(openvdb::FloatTree::RootNodeType::LEVEL - 1);  // tiles only
      for (; vit; ++vit) {
        openvdb::CoordBBox bb;
        vit.getBoundingBox(bb);
        mark(bb);
      }
    }
  }

  // One brick into a new Brick; null when it holds no finite voxel.
  // OpenVDB leaves are z fastest, bricks x fastest: each leaf is transposed into place. A brick
  // made only of full leaves and tiles (the common case inside a cube) is written once, without
  // the NaN fill first.
  std::shared_ptr<Brick> DecodeBrick(int g, const LevelGrid& grid, Index3 brick) const override {
    const openvdb::FloatTree& tree = grids[g]->tree();
    const int b = grid.brick;
    const Box3 box = grid.BrickBox(brick);
    const Index3 o = {brick.x * b, brick.y * b, brick.z * b};
    const Index3 lo = box.inclusive_min(), hi = box.exclusive_max();
    // First pass: what covers each 8^3 block (a leaf, a tile, or nothing).
    struct Part {
      const openvdb::FloatTree::LeafNodeType* leaf;
      float tile;
      int kind;  // 0 blank, 1 tile, 2 full leaf, 3 partial leaf
      int64_t x, y, z;
    };
    thread_local std::vector<Part> parts;
    parts.clear();
    bool full = box.shape() == Index3{b, b, b};
    bool any = false;
    for (int64_t z = lo.z; z < hi.z; z += kLeaf)
      for (int64_t y = lo.y; y < hi.y; y += kLeaf)
        for (int64_t x = lo.x; x < hi.x; x += kLeaf) {
          const openvdb::Coord c(static_cast<int>(x), static_cast<int>(y), static_cast<int>(z));
          Part p{nullptr, 0.f, 0, x, y, z};
          if (const auto* leaf = tree.probeConstLeaf(c)) {
            const auto& mask = leaf->getValueMask();
            if (!mask.isOff()) p = Part{leaf, 0.f, mask.isOn() ? 2 : 3, x, y, z};
          } else if (tree.probeValue(c, p.tile)) {
            p.kind = 1;
          }
          full &= p.kind == 1 || p.kind == 2;
          any |= p.kind != 0;
          parts.push_back(p);
        }
    if (!any) return nullptr;
    auto out = std::make_shared<Brick>();
    const size_t n3 = static_cast<size_t>(b) * b * b;
    if (full) out->values.resize(n3);
    else out->values.assign(n3, kNaN);
    float* v = out->values.data();
    for (const Part& p : parts) {
      if (p.kind == 0) continue;
      float* base = v + ((p.z - o.z) * b + (p.y - o.y)) * b + (p.x - o.x);
      if (p.kind == 1) {
        for (int lz = 0; lz < kLeaf; ++lz)
          for (int ly = 0; ly < kLeaf; ++ly) std::fill_n(base + (lz * b + ly) * b, kLeaf, p.tile);
        continue;
      }
      const float* data = p.leaf->buffer().data();
      if (p.kind == 2) {
        for (int lz = 0; lz < kLeaf; ++lz)
          for (int ly = 0; ly < kLeaf; ++ly) {
            float* row = base + (lz * b + ly) * b;
            for (int lx = 0; lx < kLeaf; ++lx) row[lx] = data[(lx << 6) | (ly << 3) | lz];
          }
        continue;
      }
      const auto& mask = p.leaf->getValueMask();
      for (auto it = mask.beginOn(); it; ++it) {
        const openvdb::Index i = it.pos();
        const int lx = static_cast<int>(i >> 6), ly = static_cast<int>((i >> 3) & 7), lz = static_cast<int>(i & 7);
        base[(lz * b + ly) * b + lx] = data[i];
      }
    }
    if (!SetBrickRange(out.get())) return nullptr;
    return out;
  }

  openvdb::FloatGrid::ConstPtr grids[3];
  int64_t bytes = 0;  // what the parsed trees hold in memory
};

class Codec final : public VdbCodec {
 public:
  Result<std::unique_ptr<VdbShard>> ParseShard(const char* data, size_t size, const std::string& rel, int level,
                                              Index3 s, const std::string& store_uuid,
                                              const LevelGrid& grid) const override {
    auto parsed = std::make_unique<ParsedVdbShard>();
    openvdb::MetaMap::Ptr meta;
    openvdb::GridPtrVecPtr grids;
    try {
      MemoryInBuf sb(data, size);
      std::istream is(&sb);
      openvdb::io::Stream vs(is, /*delayLoad=*/false);
      meta = vs.getMetadata();
      grids = vs.getGrids();
    } catch (const std::exception& e) {
      return DataLoss("store file " + rel + " cannot be parsed: " + e.what());
    } catch (...) {
      return DataLoss("store file " + rel + " cannot be parsed");
    }
    if (!meta || !grids) return DataLoss("store file " + rel + " cannot be parsed");
    if (!store_uuid.empty()) {
      // Identity: a shard of another store, level or place (a swap, a copy) is refused even when
      // its bytes match a manifest entry.
      auto str = [&](const char* k) {
        auto v = meta->getMetadata<openvdb::StringMetadata>(k);
        return v ? v->value() : std::string("(none)");
      };
      auto i64 = [&](const char* k) -> int64_t {
        if (auto v = meta->getMetadata<openvdb::Int64Metadata>(k)) return v->value();
        if (auto v = meta->getMetadata<openvdb::Int32Metadata>(k)) return v->value();
        return -1;
      };
      const std::string uuid = str("skybrick_store");
      const int64_t l = i64("skybrick_level"), x = i64("skybrick_shard_x"), y = i64("skybrick_shard_y"),
                    z = i64("skybrick_shard_z");
      if (uuid != store_uuid)
        return DataLoss("store file " + rel + " belongs to another store (store " + uuid +
                        ", this store is " + store_uuid + ")");
      if (l != level || x != s.x || y != s.y || z != s.z)
        return DataLoss("store file " + rel + " is in the wrong place: it holds level " +
                        std::to_string(l) + " shard (" + std::to_string(x) + "," + std::to_string(y) +
                        "," + std::to_string(z) + ")");
    }
    const Box3 sbox = grid.ShardBox(s);
    for (Method method : level == 0 ? std::vector<Method>{Method::kData}
                                    : std::vector<Method>{Method::kMax, Method::kMean}) {
      openvdb::FloatGrid::Ptr g;
      for (const auto& gb : *grids)
        if (gb && gb->getName() == MethodName(method)) g = openvdb::gridPtrCast<openvdb::FloatGrid>(gb);
      if (!g)
        return DataLoss("store file " + rel + " has no float grid '" + MethodName(method) + "'");
      // Leaves outside the shard's box are never read, but a verified file has none.
      const openvdb::CoordBBox bb = g->evalActiveVoxelBoundingBox();
      if (!bb.empty() &&
          (bb.min().x() < sbox.inclusive_min().x || bb.min().y() < sbox.inclusive_min().y ||
           bb.min().z() < sbox.inclusive_min().z || bb.max().x() >= sbox.exclusive_max().x ||
           bb.max().y() >= sbox.exclusive_max().y || bb.max().z() >= sbox.exclusive_max().z))
        return DataLoss("store file " + rel + " holds voxels outside its shard");
      parsed->bytes += static_cast<int64_t>(g->tree().memUsage());
      parsed->grids[GridIndex(method)] = g;
    }
    return std::unique_ptr<VdbShard>(std::move(parsed));
  }

  Status EncodeShard(int level, Index3 shard, const LevelGrid& grid,
                     const std::vector<std::pair<Method, DenseView>>& views, const std::string& store_uuid,
                     const std::string& path, std::pair<char*, size_t>* bytes) const override {
    const Box3 box = grid.ShardBox(shard);
    openvdb::GridPtrVec grids;
    bool any = false;
    const double voxel = std::ldexp(1.0, level);
    for (const auto& [method, view] : views) {
      auto g = openvdb::FloatGrid::create(0.f);
      g->setName(MethodName(method));
      auto xform = openvdb::math::Transform::createLinearTransform(voxel);
      // Voxel (i,j,k) of level L fills [i*2^L, (i+1)*2^L) of level-0 space: its centre is (i+0.5)*2^L.
      xform->postTranslate(openvdb::Vec3d(0.5 * voxel));
      g->setTransform(xform);
      g->insertMeta("skybrick_level", openvdb::Int32Metadata(level));
      g->insertMeta("skybrick_method", openvdb::StringMetadata(MethodName(method)));
      auto& tree = g->tree();
      const Index3 lo = box.inclusive_min(), hi = box.exclusive_max();
      for (int64_t z = lo.z; z < hi.z; z += kLeaf)
        for (int64_t y = lo.y; y < hi.y; y += kLeaf)
          for (int64_t x = lo.x; x < hi.x; x += kLeaf) any |= AddLeafBlock(tree, view, {x, y, z});
      grids.push_back(g);
    }
    *bytes = {nullptr, 0};
    if (!any) return Status::Ok();
    thread_local MemoryStreamBuf buffer;
    buffer.Reset();
    try {
      std::ostream os(&buffer);
      MemoryArchive archive;
      archive.setCompression(openvdb::io::COMPRESS_ACTIVE_MASK);
      openvdb::MetaMap meta;
      meta.insertMeta("creator", openvdb::StringMetadata("skybrick"));
      // The shard's identity, checked by the reader against where it found the file.
      if (!store_uuid.empty()) meta.insertMeta("skybrick_store", openvdb::StringMetadata(store_uuid));
      meta.insertMeta("skybrick_level", openvdb::Int32Metadata(level));
      meta.insertMeta("skybrick_shard_x", openvdb::Int64Metadata(shard.x));
      meta.insertMeta("skybrick_shard_y", openvdb::Int64Metadata(shard.y));
      meta.insertMeta("skybrick_shard_z", openvdb::Int64Metadata(shard.z));
      openvdb::GridCPtrVec cgrids(grids.begin(), grids.end());
      archive.WriteTo(os, cgrids, meta);
      if (!os) return IoError("cannot encode " + path);
    } catch (const std::exception& e) {
      return IoError("cannot encode " + path + ": " + e.what());
    }
    *bytes = {buffer.mutable_data(), buffer.size()};
    return Status::Ok();
  }

  Status ScanShardValues(const std::string& file, Method method,
                         const std::function<void(const float*, size_t)>& fn) const override {
    try {
      openvdb::io::File f(file);
      f.open(/*delayLoad=*/false);
      auto grid = openvdb::gridPtrCast<openvdb::FloatGrid>(f.readGrid(MethodName(method)));
      if (!grid) return DataLoss(file + ": grid '" + MethodName(method) + "' is not float");
      float run[512];
      for (auto it = grid->tree().cbeginLeaf(); it; ++it) {
        const float* data = it->buffer().data();
        size_t n = 0;
        for (auto v = it->cbeginValueOn(); v; ++v) run[n++] = data[v.pos()];
        fn(run, n);
      }
      auto vit = grid->tree().cbeginValueOn();
      vit.setMaxDepth(openvdb::FloatTree::RootNodeType::LEVEL - 1);
      for (; vit; ++vit) {
        std::fill(run, run + 512, *vit);
        for (openvdb::Index64 left = vit.getVoxelCount(); left > 0;) {
          const size_t n = static_cast<size_t>(std::min<openvdb::Index64>(left, 512));
          fn(run, n);
          left -= n;
        }
      }
    } catch (const std::exception& e) {
      return DataLoss("store file " + file + " is corrupt: " + e.what());
    }
    return Status::Ok();
  }
};

}  // namespace

}  // namespace skybrick::detail

// The module's entry point, looked up with dlsym: the codec, OpenVDB initialised; null when
// OpenVDB could not start. Never throws.
extern "C" __attribute__((visibility("default"))) const skybrick::detail::VdbCodec* SKYBRICK_VDB_CODEC_ENTRY() {
  try {
    skybrick::detail::InitVdb();
  } catch (...) {
    return nullptr;
  }
  static const skybrick::detail::Codec codec;
  return &codec;
}
