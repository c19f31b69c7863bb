// The native shard reader (shard_reader.h): the subset of the OpenVDB file format our writer
// produces, read from verified bytes, every length checked before it is used.
//
// The layout, as OpenVDB 10 writes it (io/Archive.cc write/writeHeader/writeGrid,
// io/GridDescriptor.cc, MetaMap::writeMeta, math/Transform.cc, tree/Tree.h, RootNode.h,
// InternalNode.h, LeafNode.h writeTopology/writeBuffers, io/Compression.h writeCompressedValues),
// all little-endian:
//   header:   int64 magic 0x56444220, uint32 file version, uint32 library major, minor,
//             char has-grid-offsets, 36 chars of uuid text
//   metadata: uint32 count, then per entry: string name, string type, uint32 size, size bytes
//             (a string is uint32 length + bytes)
//   int32 grid count, then per grid:
//     descriptor: string unique name, string type ("Tree_float_5_4_3", "_HalfFloat" appended for
//                 half floats), string instance parent, int64 grid, block and end offsets
//     uint32 compression flags, grid metadata, transform (string map type + six Vec3d)
//     topology: int32 buffer count (1), float background, uint32 root tiles, root children, then
//               per root child: int32[3] origin and an internal node (4096^3: 32^3 slots):
//                 child mask, value mask, compressed slot values, then its children in mask
//                 order: internal nodes (128^3: 16^3 slots) the same way, whose children are
//                 leaves (8^3): their value mask (64 bytes)
//     buffers:  per leaf in the same order: value mask again, compressed voxel values
//   compressed values (COMPRESS_ACTIVE_MASK, format >= 222): int8 kind (NO_MASK_OR_INACTIVE_VALS
//   0 .. NO_MASK_AND_ALL_VALS 6), 0-2 inactive floats, a selection mask for kinds 3-5, then the
//   values of the active slots only (all slots for kind 6).
#include "shard_reader.h"

#include "skybrick/store/shard_source.h"  // UninitAllocator

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <limits>
#include <set>

namespace skybrick::detail {

namespace {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "the reader assumes a little-endian host");

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr int kLeaf = 8;
constexpr uint32_t kCompressZip = 0x1, kCompressActiveMask = 0x2, kCompressBlosc = 0x4;
constexpr int64_t kMagic = 0x56444220;
constexpr size_t kMaxName = 4096;  // any name or type string we accept (ours are short)

int GridIndex(Method m) { return m == Method::kData ? 0 : (m == Method::kMax ? 1 : 2); }

// A read position over the bytes; the first failure sticks (later calls do nothing).
class Cursor {
 public:
  Cursor(const char* d, size_t n) : d_(d), n_(n) {}
  size_t pos() const { return pos_; }
  size_t left() const { return n_ - pos_; }
  bool failed() const { return !err_.empty(); }
  const std::string& error() const { return err_; }

  bool Fail(const std::string& why) {
    if (err_.empty()) err_ = why + " at byte " + std::to_string(pos_);
    return false;
  }
  bool Need(uint64_t k, const char* what) {
    if (failed()) return false;
    if (k > left())
      return Fail(std::string(what) + " needs " + std::to_string(k) + " bytes, " + std::to_string(left()) +
                  " remain");
    return true;
  }
  // k bytes in place (null on failure).
  const char* Take(uint64_t k, const char* what) {
    if (!Need(k, what)) return nullptr;
    const char* p = d_ + pos_;
    pos_ += static_cast<size_t>(k);
    return p;
  }
  template <typename T>
  bool Get(T* v, const char* what) {
    const char* p = Take(sizeof(T), what);
    if (!p) return false;
    std::memcpy(v, p, sizeof(T));
    return true;
  }
  bool String(std::string* s, const char* what, size_t max = kMaxName) {
    uint32_t len = 0;
    if (!Get(&len, what)) return false;
    if (len > max) return Fail(std::string(what) + " of " + std::to_string(len) + " bytes is longer than any we write");
    const char* p = Take(len, what);
    if (!p) return false;
    s->assign(p, len);
    return true;
  }

 private:
  const char* d_;
  size_t n_;
  size_t pos_ = 0;
  std::string err_;
};

// What a metadata map holds of use here: strings and integers by name.
struct Meta {
  std::set<std::string> names;
  std::vector<std::pair<std::string, std::string>> strings;
  std::vector<std::pair<std::string, int64_t>> ints;  // int32 and int64 entries
  const std::string* Str(const char* k) const {
    for (const auto& [n, v] : strings)
      if (n == k) return &v;
    return nullptr;
  }
  const int64_t* Int(const char* k) const {
    for (const auto& [n, v] : ints)
      if (n == k) return &v;
    return nullptr;
  }
};

// MetaMap::writeMeta: entries of any type are skipped by their size; the types OpenVDB reads with
// a fixed size must have it (OpenVDB reads sizeof(T) whatever the size says).
bool ReadMeta(Cursor& c, Meta* meta, const char* what) {
  uint32_t count = 0;
  if (!c.Get(&count, what)) return false;
  // Each entry takes at least 12 bytes (two string lengths and a size).
  if (uint64_t{count} * 12 > c.left())
    return c.Fail(std::string(what) + " lists " + std::to_string(count) + " entries, more than the bytes left hold");
  for (uint32_t i = 0; i < count; ++i) {
    std::string name, type;
    uint32_t size = 0;
    if (!c.String(&name, "metadata name") || !c.String(&type, "metadata type") || !c.Get(&size, "metadata size"))
      return false;
    if (!meta->names.insert(name).second) return c.Fail("metadata '" + name + "' appears twice");
    static const std::pair<const char*, uint32_t> kFixed[] = {
        {"bool", 1}, {"int32", 4}, {"int64", 8}, {"float", 4}, {"double", 8}, {"vec2i", 8}, {"vec2s", 8},
        {"vec2d", 16}, {"vec3i", 12}, {"vec3s", 12}, {"vec3d", 24}, {"vec4i", 16}, {"vec4s", 16},
        {"vec4d", 32}, {"mat4s", 64}, {"mat4d", 128}};
    for (const auto& [t, n] : kFixed)
      if (type == t && size != n)
        return c.Fail("metadata '" + name + "' of type " + type + " holds " + std::to_string(size) +
                      " bytes, not " + std::to_string(n));
    const char* p = c.Take(size, "metadata value");
    if (!p) return false;
    if (type == "string") {
      meta->strings.emplace_back(name, std::string(p, size));
    } else if (type == "int32") {
      int32_t v;
      std::memcpy(&v, p, 4);
      meta->ints.emplace_back(name, v);
    } else if (type == "int64") {
      int64_t v;
      std::memcpy(&v, p, 8);
      meta->ints.emplace_back(name, v);
    }
  }
  return true;
}

// A node mask of `bits` bits, copied out of the file (it may be unaligned there).
struct Mask {
  std::vector<uint64_t> words;
  bool Read(Cursor& c, size_t bits, const char* what) {
    const char* p = c.Take(bits / 8, what);
    if (!p) return false;
    words.resize(bits / 64);
    std::memcpy(words.data(), p, bits / 8);
    return true;
  }
  bool On(size_t i) const { return (words[i >> 6] >> (i & 63)) & 1u; }
  size_t Count() const {
    size_t n = 0;
    for (uint64_t w : words) n += static_cast<size_t>(__builtin_popcountll(w));
    return n;
  }
  bool Disjoint(const Mask& o) const {
    for (size_t i = 0; i < words.size(); ++i)
      if (words[i] & o.words[i]) return false;
    return true;
  }
};

// io::readCompressedValues for `slots` float slots of which `active` are on in the value mask:
// where the stored values start and whether every slot is stored (kind 6) or only the active ones.
bool ReadValues(Cursor& c, size_t active, size_t slots, const char** stored, bool* all, const char* what) {
  int8_t kind = 0;
  if (!c.Get(&kind, what)) return false;
  if (kind < 0 || kind > 6) return c.Fail(std::string(what) + " has an unknown compression kind " + std::to_string(kind));
  if (kind == 2 || kind == 4 || kind == 5)
    if (!c.Take(kind == 5 ? 8 : 4, "inactive values")) return false;
  if (kind == 3 || kind == 4 || kind == 5)
    if (!c.Take(slots / 8, "selection mask")) return false;
  *all = kind == 6;
  const size_t n = *all ? slots : active;
  *stored = c.Take(uint64_t{n} * 4, what);
  return *stored != nullptr;
}

// One grid: its leaves (mask + where their active values start in `values`) and active tiles,
// found through a sorted index of 8^3 blocks of the shard.
struct NativeGrid {
  struct Leaf {
    uint64_t mask[8];
    uint32_t first;  // index of its first active value in values
    int64_t x, y, z;
  };
  std::vector<Leaf> leaves;
  BrickValues values;  // not zeroed before the copy; its memory reused shard after shard
  std::vector<float> tiles;
  std::vector<std::pair<uint64_t, int64_t>> index;  // block key -> leaf i (>= 0) or tile -(i + 1)
  // The same as a table by block key (kNone: nothing), when the shard's blocks are few enough.
  std::vector<int32_t> dense;
  static constexpr int32_t kNone = std::numeric_limits<int32_t>::min();
  std::vector<std::pair<int64_t, int64_t>> tile_origins;  // x, y of each tile (occupancy)
  int64_t Bytes() const {
    return static_cast<int64_t>(leaves.capacity() * sizeof(Leaf) + values.capacity() * 4 + tiles.capacity() * 4 +
                                index.capacity() * sizeof(index[0]) + dense.capacity() * 4 +
                                tile_origins.capacity() * sizeof(tile_origins[0]));
  }
};

class NativeShard final : public VdbShard {
 public:
  NativeShard(const LevelGrid& grid, Index3 s, size_t file_size) : sbox_(grid.ShardBox(s)), file_size_(file_size) {
    const Index3 lo = sbox_.inclusive_min();
    // Blocks of the unclipped shard (a multiple of 8 on each axis: brick and shard_xy are).
    nbx_ = grid.shard_xy / kLeaf;
    nby_ = grid.shard_xy / kLeaf;
    nbz_ = grid.brick / kLeaf;
    lo_ = lo;
  }

  bool HasGrid(int g) const override { return present_[g]; }
  int64_t MemoryBytes() const override {
    int64_t b = static_cast<int64_t>(sizeof(*this));
    for (const auto& g : grids_) b += g.Bytes();
    return b;
  }

  uint64_t Key(int64_t x, int64_t y, int64_t z) const {
    return static_cast<uint64_t>((((z - lo_.z) / kLeaf) * nby_ + (y - lo_.y) / kLeaf) * nbx_ + (x - lo_.x) / kLeaf);
  }

  static int64_t LocalBrick(const LevelGrid& grid, Index3 b) {
    const int64_t per = grid.shard_xy / grid.brick;
    return (b.y % per) * per + (b.x % per);
  }

  void MarkOccupancy(const LevelGrid& grid, Index3, std::vector<uint8_t> occupied[3]) const override {
    const int64_t per = grid.shard_xy / grid.brick;
    for (int g = 0; g < 3; ++g) {
      if (!present_[g]) continue;
      auto& occ = occupied[g];
      occ.assign(static_cast<size_t>(per * per), 0);
      auto mark = [&](int64_t x, int64_t y) {
        occ[static_cast<size_t>(LocalBrick(grid, {x / grid.brick, y / grid.brick, 0}))] = 1;
      };
      for (const auto& l : grids_[g].leaves) mark(l.x, l.y);
      for (const auto& [x, y] : grids_[g].tile_origins) mark(x, y);
    }
  }

  // The same brick, bit for bit, as the OpenVDB tree gave (vdb_codec.cpp): leaves transposed from
  // z-fastest into x-fastest, tiles expanded, NaN where no active voxel is (DecodeBoxInto over the
  // brick's box; beyond the level's edge, NaN). Null when it holds no finite voxel.
  std::shared_ptr<Brick> DecodeBrick(int g, const LevelGrid& grid, Index3 brick) const override {
    const NativeGrid& ng = grids_[g];
    const int b = grid.brick;
    const Box3 box = grid.BrickBox(brick);
    const Index3 lo = box.inclusive_min(), hi = box.exclusive_max();
    // Nothing stored in the brick's blocks: blank, without a fill.
    bool any = false;
    for (int64_t z = lo.z; z < hi.z && !any; z += kLeaf)
      for (int64_t y = lo.y; y < hi.y && !any; y += kLeaf)
        for (int64_t x = lo.x; x < hi.x && !any; x += kLeaf) any = Ref(ng, x, y, z) != NativeGrid::kNone;
    if (!any) return nullptr;
    auto out = std::make_shared<Brick>();
    const size_t n3 = static_cast<size_t>(b) * b * b;
    if (box.shape() == Index3{b, b, b}) out->values.resize(n3);  // every value written below
    else out->values.assign(n3, kNaN);
    float* v = out->values.data();
    DecodeBoxInto(g, grid, box, v, b, int64_t{b} * b);
    if (!SetBrickRange(out.get())) return nullptr;
    return out;
  }

  // The entry of the 8^3 block at (x, y, z) (inside the shard's box): a leaf (>= 0), a tile
  // (-(i + 1)) or kNone.
  int64_t Ref(const NativeGrid& ng, int64_t x, int64_t y, int64_t z) const {
    if (!sbox_.Contains(Index3{x, y, z})) return NativeGrid::kNone;
    const uint64_t key = Key(x, y, z);
    if (!ng.dense.empty()) return ng.dense[static_cast<size_t>(key)];
    auto it = std::lower_bound(ng.index.begin(), ng.index.end(), std::make_pair(key, std::numeric_limits<int64_t>::min()));
    return it != ng.index.end() && it->first == key ? it->second : NativeGrid::kNone;
  }

  // DecodeBoxInto, leaf by leaf: each 8^3 block the box meets is written once into the caller's
  // layout (full leaves transposed straight from the file's z-fastest order, partial ones through
  // a 512-value scratch, tiles filled, absent blocks NaN).
  void DecodeBoxInto(int g, const LevelGrid&, const Box3& box, float* out, int64_t sy, int64_t sz) const override {
    const NativeGrid& ng = grids_[g];
    const Index3 lo = box.inclusive_min(), hi = box.exclusive_max();
    if (box.IsEmpty()) return;
    float scratch[512];
    auto floor8 = [](int64_t v) { return v & ~int64_t{kLeaf - 1}; };
    for (int64_t bz = floor8(lo.z); bz < hi.z; bz += kLeaf)
      for (int64_t by = floor8(lo.y); by < hi.y; by += kLeaf)
        for (int64_t bx = floor8(lo.x); bx < hi.x; bx += kLeaf) {
          const int64_t x0 = std::max(lo.x, bx), x1 = std::min(hi.x, bx + kLeaf);
          const int64_t y0 = std::max(lo.y, by), y1 = std::min(hi.y, by + kLeaf);
          const int64_t z0 = std::max(lo.z, bz), z1 = std::min(hi.z, bz + kLeaf);
          const int64_t ref = Ref(ng, bx, by, bz);
          auto row = [&](int64_t y, int64_t z) { return out + (z - lo.z) * sz + (y - lo.y) * sy - lo.x; };
          if (ref == NativeGrid::kNone || ref < 0) {
            const float v = ref == NativeGrid::kNone ? kNaN : ng.tiles[static_cast<size_t>(-ref - 1)];
            for (int64_t z = z0; z < z1; ++z)
              for (int64_t y = y0; y < y1; ++y) std::fill(row(y, z) + x0, row(y, z) + x1, v);
            continue;
          }
          const NativeGrid::Leaf& leaf = ng.leaves[static_cast<size_t>(ref)];
          bool on = true;
          for (uint64_t w : leaf.mask) on &= w == ~uint64_t{0};
          const float* data = ng.values.data() + leaf.first;
          if (!on) {
            // Active values are packed in mask order (x slowest, z fastest).
            std::fill_n(scratch, 512, kNaN);
            size_t k = 0;
            for (int w = 0; w < 8; ++w)
              for (uint64_t bits = leaf.mask[w]; bits; bits &= bits - 1)
                scratch[(w << 6) | __builtin_ctzll(bits)] = data[k++];
            data = scratch;
          }
          if (x1 - x0 == kLeaf && y1 - y0 == kLeaf && z1 - z0 == kLeaf) {
            // The whole block (the common case): fixed trip counts the compiler unrolls.
            float* base = row(by, bz) + bx;
            for (int lz = 0; lz < kLeaf; ++lz)
              for (int ly = 0; ly < kLeaf; ++ly) {
                float* r = base + lz * sz + ly * sy;
                const float* src = data + ((ly << 3) | lz);
                for (int lx = 0; lx < kLeaf; ++lx) r[lx] = src[lx << 6];
              }
            continue;
          }
          for (int64_t z = z0; z < z1; ++z)
            for (int64_t y = y0; y < y1; ++y) {
              float* r = row(y, z);
              const float* src = data + (((y - by) << 3) | (z - bz));
              for (int64_t x = x0; x < x1; ++x) r[x] = src[(x - bx) << 6];
            }
        }
  }

  // Parses one grid's tree (after its transform) into grids_[g]; false with c failed.
  bool ReadTree(Cursor& c, int g, bool* outside, size_t* block_start);

  Box3 sbox_;
  Index3 lo_;
  size_t file_size_ = 0;
  int64_t nbx_ = 0, nby_ = 0, nbz_ = 0;
  bool present_[3] = {false, false, false};
  NativeGrid grids_[3];
};

bool NativeShard::ReadTree(Cursor& c, int g, bool* outside, size_t* block_start) {
  NativeGrid& ng = grids_[g];
  const Index3 smin = sbox_.inclusive_min(), smax = sbox_.exclusive_max();
  auto overlaps = [&](int64_t x, int64_t y, int64_t z, int64_t dim) {
    return x < smax.x && y < smax.y && z < smax.z && x + dim > smin.x && y + dim > smin.y && z + dim > smin.z;
  };
  int32_t buffers = 0;
  if (!c.Get(&buffers, "buffer count")) return false;
  if (buffers != 1) return c.Fail("tree has " + std::to_string(buffers) + " buffers, not 1");
  float background;
  uint32_t root_tiles = 0, root_children = 0;
  if (!c.Get(&background, "background") || !c.Get(&root_tiles, "root tile count") ||
      !c.Get(&root_children, "root child count"))
    return false;
  if (root_tiles != 0) return c.Fail("root node holds " + std::to_string(root_tiles) + " tiles (ours hold none)");
  // A root child takes at least 12 + 2 * 4096 + 1 bytes.
  if (uint64_t{root_children} * 8205 > c.left())
    return c.Fail("root node lists " + std::to_string(root_children) + " children, more than the bytes left hold");
  std::vector<int64_t> prev;
  Mask child5, value5, child4, value4, leaf_mask;
  for (uint32_t r = 0; r < root_children; ++r) {
    int32_t v[3];
    if (!c.Get(&v, "root child origin")) return false;
    const std::vector<int64_t> origin{v[0], v[1], v[2]};
    if ((v[0] & 4095) || (v[1] & 4095) || (v[2] & 4095))
      return c.Fail("root child origin (" + std::to_string(v[0]) + "," + std::to_string(v[1]) + "," +
                    std::to_string(v[2]) + ") is not a multiple of 4096");
    if (!prev.empty() && !(prev < origin)) return c.Fail("root children are out of order or repeated");
    prev = origin;
    if (!overlaps(v[0], v[1], v[2], 4096)) {
      *outside = true;
      return c.Fail("a root child lies outside the shard");
    }
    if (!child5.Read(c, 32768, "internal node child mask") || !value5.Read(c, 32768, "internal node value mask"))
      return false;
    if (!child5.Disjoint(value5)) return c.Fail("internal node slot is both a child and a tile");
    if (value5.Count() != 0) return c.Fail("internal node holds active 128^3 tiles (ours hold none)");
    const char* stored;
    bool all;
    if (!ReadValues(c, 0, 32768, &stored, &all, "internal node values")) return false;
    const size_t n5 = child5.Count();
    if (uint64_t{n5} * 1025 > c.left())
      return c.Fail("internal node lists " + std::to_string(n5) + " children, more than the bytes left hold");
    for (size_t w5 = 0; w5 < child5.words.size(); ++w5)
      for (uint64_t bits5 = child5.words[w5]; bits5; bits5 &= bits5 - 1) {
        const size_t i = (w5 << 6) | static_cast<size_t>(__builtin_ctzll(bits5));
        const int64_t x4 = v[0] + static_cast<int64_t>((i >> 10) << 7), y4 = v[1] + static_cast<int64_t>(((i >> 5) & 31) << 7),
                      z4 = v[2] + static_cast<int64_t>((i & 31) << 7);
        if (!overlaps(x4, y4, z4, 128)) {
          *outside = true;
          return c.Fail("an internal node lies outside the shard");
        }
        if (!child4.Read(c, 4096, "internal node child mask") || !value4.Read(c, 4096, "internal node value mask"))
          return false;
        if (!child4.Disjoint(value4)) return c.Fail("internal node slot is both a child and a tile");
        if (!ReadValues(c, value4.Count(), 4096, &stored, &all, "internal node values")) return false;
        // Active tiles: each an 8^3 block inside the shard's box.
        size_t k = 0;
        for (size_t j = 0; j < 4096; ++j) {
          if (!value4.On(j)) continue;
          const int64_t x = x4 + static_cast<int64_t>((j >> 8) << 3), y = y4 + static_cast<int64_t>(((j >> 4) & 15) << 3),
                        z = z4 + static_cast<int64_t>((j & 15) << 3);
          if (x < smin.x || y < smin.y || z < smin.z || x + kLeaf > smax.x || y + kLeaf > smax.y || z + kLeaf > smax.z) {
            *outside = true;
            return c.Fail("a tile lies outside the shard");
          }
          float t;
          std::memcpy(&t, stored + 4 * (all ? j : k), 4);
          ++k;
          ng.index.emplace_back(Key(x, y, z), -static_cast<int64_t>(ng.tiles.size()) - 1);
          ng.tiles.push_back(t);
          ng.tile_origins.emplace_back(x, y);
        }
        const size_t n4 = child4.Count();
        if (uint64_t{n4} * 64 > c.left())
          return c.Fail("internal node lists " + std::to_string(n4) + " leaves, more than the bytes left hold");
        for (size_t w4 = 0; w4 < child4.words.size(); ++w4)
          for (uint64_t bits4 = child4.words[w4]; bits4; bits4 &= bits4 - 1) {
            const size_t j = (w4 << 6) | static_cast<size_t>(__builtin_ctzll(bits4));
            const int64_t x = x4 + static_cast<int64_t>((j >> 8) << 3), y = y4 + static_cast<int64_t>(((j >> 4) & 15) << 3),
                          z = z4 + static_cast<int64_t>((j & 15) << 3);
            if (!leaf_mask.Read(c, 512, "leaf value mask")) return false;
            if (x < smin.x || y < smin.y || z < smin.z || x >= smax.x || y >= smax.y || z >= smax.z) {
              *outside = true;
              return c.Fail("a leaf lies outside the shard");
            }
            NativeGrid::Leaf leaf;
            std::memcpy(leaf.mask, leaf_mask.words.data(), 64);
            leaf.first = 0;
            leaf.x = x;
            leaf.y = y;
            leaf.z = z;
            // Active voxels past the clipped edge of the shard: bit (lx << 6 | ly << 3 | lz).
            for (int lx = 0; lx < kLeaf; ++lx)
              for (int ly = 0; ly < kLeaf; ++ly) {
                const uint64_t row = (leaf.mask[lx] >> (ly << 3)) & 0xff;
                if (!row) continue;
                const int top = 63 - __builtin_clzll(row);  // highest lz
                if (x + lx >= smax.x || y + ly >= smax.y || z + top >= smax.z) {
                  *outside = true;
                  return c.Fail("a leaf holds voxels outside the shard");
                }
              }
            ng.index.emplace_back(Key(x, y, z), static_cast<int64_t>(ng.leaves.size()));
            ng.leaves.push_back(leaf);
          }
      }
  }
  // Buffers: per leaf, its mask again and its values. All of them must fit in what remains before
  // any is copied: the values then take exactly what the file holds.
  *block_start = c.pos();
  uint64_t total = 0;
  for (const auto& l : ng.leaves)
    for (uint64_t w : l.mask) total += static_cast<uint64_t>(__builtin_popcountll(w));
  if (!c.Need(total * 4 + uint64_t{ng.leaves.size()} * 65, "leaf buffers")) return false;
  ng.values.resize(static_cast<size_t>(total));
  size_t at = 0;
  for (auto& leaf : ng.leaves) {
    const char* p = c.Take(64, "leaf buffer mask");
    if (!p) return false;
    if (std::memcmp(p, leaf.mask, 64) != 0) return c.Fail("a leaf's buffer mask differs from its topology mask");
    size_t active = 0;
    for (uint64_t w : leaf.mask) active += static_cast<size_t>(__builtin_popcountll(w));
    const char* stored;
    bool all;
    if (!ReadValues(c, active, 512, &stored, &all, "leaf values")) return false;
    if (at + 512 > std::numeric_limits<uint32_t>::max()) return c.Fail("too many values");
    leaf.first = static_cast<uint32_t>(at);
    if (active == 0) {
      // nothing to copy (values may still be empty: no memcpy to its null data)
    } else if (!all) {
      std::memcpy(ng.values.data() + at, stored, active * 4);
    } else {
      size_t k = at;
      for (int w = 0; w < 8; ++w)
        for (uint64_t bits = leaf.mask[w]; bits; bits &= bits - 1)
          std::memcpy(&ng.values[k++], stored + 4 * ((w << 6) | __builtin_ctzll(bits)), 4);
    }
    at += active;
  }
  std::sort(ng.index.begin(), ng.index.end());
  // Two entries for one block cannot come from one internal node (a slot is a child or a tile);
  // checked all the same.
  for (size_t i = 1; i < ng.index.size(); ++i)
    if (ng.index[i].first == ng.index[i - 1].first) return c.Fail("two nodes cover one 8^3 block");
  // A table by block key when it costs little next to the file (default layout: 4096 blocks,
  // 16 KiB): one load per block in DecodeBrick instead of a binary search.
  const uint64_t blocks = static_cast<uint64_t>(nbx_ * nby_ * nbz_);
  if ((blocks <= (uint64_t{1} << 14) || blocks * 4 <= file_size_) && ng.leaves.size() < (size_t{1} << 30)) {
    ng.dense.assign(static_cast<size_t>(blocks), NativeGrid::kNone);
    for (const auto& [key, ref] : ng.index) ng.dense[static_cast<size_t>(key)] = static_cast<int32_t>(ref);
  }
  return true;
}

bool IsUuidText(const char* p) {
  for (int i = 0; i < 36; ++i) {
    const char ch = p[i];
    const bool hyphen = i == 8 || i == 13 || i == 18 || i == 23;
    if (hyphen ? ch != '-' : !std::isxdigit(static_cast<unsigned char>(ch))) return false;
  }
  return true;
}

}  // namespace

void VdbShard::DecodeBoxInto(int g, const LevelGrid& grid, const Box3& box, float* out, int64_t sy,
                             int64_t sz) const {
  if (box.IsEmpty()) return;
  const Index3 lo = box.inclusive_min(), hi = box.exclusive_max();
  const int64_t b = grid.brick;
  for (int64_t cz = lo.z / b; cz <= (hi.z - 1) / b; ++cz)
    for (int64_t cy = lo.y / b; cy <= (hi.y - 1) / b; ++cy)
      for (int64_t cx = lo.x / b; cx <= (hi.x - 1) / b; ++cx) {
        const std::shared_ptr<Brick> brick = DecodeBrick(g, grid, {cx, cy, cz});
        const Box3 part = box.Intersect(grid.BrickBox({cx, cy, cz}));
        const Index3 p0 = part.inclusive_min(), p1 = part.exclusive_max();
        for (int64_t z = p0.z; z < p1.z; ++z)
          for (int64_t y = p0.y; y < p1.y; ++y)
            for (int64_t x = p0.x; x < p1.x; ++x)
              out[(z - lo.z) * sz + (y - lo.y) * sy + (x - lo.x)] =
                  brick ? brick->values[static_cast<size_t>(((z - cz * b) * b + (y - cy * b)) * b + (x - cx * b))] : kNaN;
      }
}

Result<std::unique_ptr<VdbShard>> ParseShardNative(const char* data, size_t size, const std::string& rel,
                                                   int level, Index3 s, const std::string& store_uuid,
                                                   const LevelGrid& grid) {
  auto fail = [&](const Cursor& c) { return DataLoss("store file " + rel + " cannot be parsed: " + c.error()); };
  auto shard = std::make_unique<NativeShard>(grid, s, size);
  Cursor c(data, size);
  int64_t magic = 0;
  uint32_t version = 0, lib_major = 0, lib_minor = 0;
  char offsets = 0;
  if (!c.Get(&magic, "header") || !c.Get(&version, "header") || !c.Get(&lib_major, "header") ||
      !c.Get(&lib_minor, "header") || !c.Get(&offsets, "header"))
    return fail(c);
  if (magic != kMagic) {
    c.Fail("not an OpenVDB file (no magic number)");
    return fail(c);
  }
  if (version < 222 || version > 224) {
    c.Fail("file format version " + std::to_string(version) + " is not one this reader knows (222-224)");
    return fail(c);
  }
  if (offsets != 0 && offsets != 1) {
    c.Fail("grid offsets flag is " + std::to_string(offsets));
    return fail(c);
  }
  const char* uuid = c.Take(36, "file uuid");
  if (!uuid) return fail(c);
  if (!IsUuidText(uuid)) {
    c.Fail("file uuid is not uuid text");
    return fail(c);
  }
  Meta file_meta;
  if (!ReadMeta(c, &file_meta, "file metadata")) return fail(c);
  if (store_uuid.empty()) {
    // A version 1 store's shards carry no identity. One that does belongs to a store of a later
    // version whose manifest was rewritten as version 1 (its checksum and identity gone): refused.
    if (const std::string* u = file_meta.Str("skybrick_store"))
      return DataLoss("store file " + rel + " carries the identity of store " + *u +
                      ", but manifest.json names no store: the manifest was rewritten as format version 1");
  } else {
    // Identity: a shard of another store, level or place (a swap, a copy) is refused even when
    // its bytes match a manifest entry.
    const std::string* u = file_meta.Str("skybrick_store");
    const std::string id = u ? *u : std::string("(none)");
    auto i64 = [&](const char* k) -> int64_t {
      const int64_t* v = file_meta.Int(k);
      return v ? *v : -1;
    };
    const int64_t l = i64("skybrick_level"), x = i64("skybrick_shard_x"), y = i64("skybrick_shard_y"),
                  z = i64("skybrick_shard_z");
    if (id != store_uuid)
      return DataLoss("store file " + rel + " belongs to another store (store " + id + ", this store is " +
                      store_uuid + ")");
    if (l != level || x != s.x || y != s.y || z != s.z)
      return DataLoss("store file " + rel + " is in the wrong place: it holds level " + std::to_string(l) +
                      " shard (" + std::to_string(x) + "," + std::to_string(y) + "," + std::to_string(z) + ")");
  }
  int32_t count = 0;
  if (!c.Get(&count, "grid count")) return fail(c);
  if (count < 1 || count > 3) {
    c.Fail("grid count " + std::to_string(count) + " is not 1 to 3");
    return fail(c);
  }
  const std::vector<Method> wanted =
      level == 0 ? std::vector<Method>{Method::kData} : std::vector<Method>{Method::kMax, Method::kMean};
  bool outside = false;
  for (int32_t gi = 0; gi < count; ++gi) {
    std::string name, type, parent;
    if (!c.String(&name, "grid name") || !c.String(&type, "grid type") || !c.String(&parent, "instance parent"))
      return fail(c);
    int g = -1;
    for (Method m : wanted)
      if (name == MethodName(m)) g = GridIndex(m);
    if (g < 0) {
      c.Fail("unexpected grid '" + name + "'");
      return fail(c);
    }
    if (shard->present_[g]) {
      c.Fail("grid '" + name + "' appears twice");
      return fail(c);
    }
    if (type.size() >= 10 && type.compare(type.size() - 10, 10, "_HalfFloat") == 0) {
      c.Fail("grid '" + name + "' is saved as half floats (ours are full floats)");
      return fail(c);
    }
    if (type != "Tree_float_5_4_3") {
      c.Fail("grid '" + name + "' is of type " + type + ", not Tree_float_5_4_3");
      return fail(c);
    }
    if (!parent.empty()) {
      c.Fail("grid '" + name + "' is an instance of another grid");
      return fail(c);
    }
    int64_t grid_pos = 0, block_pos = 0, end_pos = 0;
    if (!c.Get(&grid_pos, "grid offsets") || !c.Get(&block_pos, "grid offsets") || !c.Get(&end_pos, "grid offsets"))
      return fail(c);
    if (offsets && grid_pos != static_cast<int64_t>(c.pos())) {
      c.Fail("grid '" + name + "' says it starts at byte " + std::to_string(grid_pos));
      return fail(c);
    }
    uint32_t compression = 0;
    if (!c.Get(&compression, "grid compression")) return fail(c);
    if (compression & kCompressBlosc) {
      c.Fail("grid '" + name + "' is blosc-compressed (ours use active-mask compression only)");
      return fail(c);
    }
    if (compression & kCompressZip) {
      c.Fail("grid '" + name + "' is zip-compressed (ours use active-mask compression only)");
      return fail(c);
    }
    if (compression != kCompressActiveMask) {
      c.Fail("grid '" + name + "' has compression flags " + std::to_string(compression) + " (ours: 2, active mask)");
      return fail(c);
    }
    Meta grid_meta;
    if (!ReadMeta(c, &grid_meta, "grid metadata")) return fail(c);
    std::string map;
    if (!c.String(&map, "transform type")) return fail(c);
    if (map != "UniformScaleTranslateMap") {
      c.Fail("grid '" + name + "' has a " + map + " transform (ours: UniformScaleTranslateMap)");
      return fail(c);
    }
    // ScaleTranslateMap::write: translation, scale, voxel size, inverse scale, inverse scale
    // squared, inverse twice scale: six Vec3d.
    if (!c.Take(144, "transform")) return fail(c);
    size_t block_start = 0;
    if (!shard->ReadTree(c, g, &outside, &block_start)) {
      if (outside) return DataLoss("store file " + rel + " holds voxels outside its shard");
      return fail(c);
    }
    // Offsets that disagree with the layout: a file OpenVDB's seeking reader would misread.
    if (offsets && block_pos != static_cast<int64_t>(block_start)) {
      c.Fail("grid '" + name + "' says its buffers start at byte " + std::to_string(block_pos));
      return fail(c);
    }
    if (offsets && end_pos != static_cast<int64_t>(c.pos())) {
      c.Fail("grid '" + name + "' says it ends at byte " + std::to_string(end_pos));
      return fail(c);
    }
    shard->present_[g] = true;
  }
  if (c.left() != 0) {
    c.Fail(std::to_string(c.left()) + " bytes follow the last grid");
    return fail(c);
  }
  for (Method m : wanted)
    if (!shard->present_[GridIndex(m)])
      return DataLoss("store file " + rel + " has no float grid '" + MethodName(m) + "'");
  return std::unique_ptr<VdbShard>(std::move(shard));
}

}  // namespace skybrick::detail
