#include "padded_reader.h"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <atomic>

namespace skybrick::detail {

namespace {

// Parts of the lower faces of one shard's grid (its planes at the shard's first x, y and z),
// decoded for the aprons of the padded bricks of the shards below it and kept in the store's
// cache. Filled brick by brick: a brick's part of a plane (its first layer on that axis) is
// decoded only once a padded brick's apron reaches it, so a brick that no visible brick touches is
// never decoded, not even its first layer.
struct ShardFaces final : CacheEntry {
  Box3 box;              // the shard's box, clipped to the level
  int64_t per = 1;       // brick columns per shard axis (x and y)
  BrickValues plane[3];  // 0: {x0} x Y x Z (y fastest); 1: X x {y0} x Z; 2: X x Y x {z0}
  std::vector<uint8_t> filled[3];  // per brick of the plane: 0: by y; 1: by x; 2: by (y, x)
  size_t Bytes() const override {
    return (plane[0].size() + plane[1].size() + plane[2].size()) * sizeof(float) + filled[2].size() * 3 +
           sizeof(ShardFaces);
  }
  // The tile (brick of the plane) of brick nb (local column lx, ly).
  static size_t Tile(int axis, int64_t lx, int64_t ly, int64_t per) {
    return static_cast<size_t>(axis == 0 ? ly : axis == 1 ? lx : ly * per + lx);
  }
  // Where voxel (x, y, z) of the face on `axis` is kept in plane[axis].
  size_t Offset(int axis, int64_t x, int64_t y, int64_t z) const {
    const Index3 lo = box.inclusive_min(), sh = box.shape();
    if (axis == 2) return static_cast<size_t>((y - lo.y) * sh.x + (x - lo.x));
    if (axis == 1) return static_cast<size_t>((z - lo.z) * sh.x + (x - lo.x));
    return static_cast<size_t>((z - lo.z) * sh.y + (y - lo.y));
  }
  // Copies `part` (inside box, on its lower face on `axis`) into out's layout.
  void CopyInto(int axis, const Box3& part, float* out, int64_t sy, int64_t sz) const {
    const Index3 p0 = part.inclusive_min(), p1 = part.exclusive_max();
    const BrickValues& face = plane[axis];
    for (int64_t z = p0.z; z < p1.z; ++z)
      for (int64_t y = p0.y; y < p1.y; ++y)
        for (int64_t x = p0.x; x < p1.x; ++x) out[(z - p0.z) * sz + (y - p0.y) * sy + (x - p0.x)] = face[Offset(axis, x, y, z)];
  }
};
const DerivedKind<ShardFaces> kFacesKind;  // per shard (at: the shard's index)

// The lower faces of the view's shard (ShardFaces) with the parts on face `axis` of the bricks
// `nbs` (all in that shard) filled: from the cache, or with the missing parts decoded from the
// shard (loaded into this copy of the view, so released on return) into a copy that replaces the
// cached one. Null when the shard is not stored.
Result<std::shared_ptr<const ShardFaces>> GetFaces(const Store& store, ShardView view, int axis,
                                                   const std::vector<Index3>& nbs, ReadStats* stats) {
  if (!view.stored()) return std::shared_ptr<const ShardFaces>();
  const LevelGrid& grid = view.grid();
  const Index3 t = view.index();
  const int64_t per = grid.shard_xy / grid.brick;
  auto have = store.FindDerived(kFacesKind, view.level(), view.method(), t);
  auto tile_of = [&](const Index3& nb) {
    return ShardFaces::Tile(axis, nb.x - t.x * per, nb.y - t.y * per, per);
  };
  std::vector<Index3> missing;
  for (const Index3& nb : nbs)
    if (!have || !have->filled[axis][tile_of(nb)]) missing.push_back(nb);
  if (missing.empty()) return have;
  SKYBRICK_RETURN_IF_ERROR(view.Load(stats));
  std::shared_ptr<ShardFaces> f;
  if (have) {
    f = std::make_shared<ShardFaces>(*have);
  } else {
    f = std::make_shared<ShardFaces>();
    f->box = view.box();
    f->per = per;
    const Index3 sh = f->box.shape();
    f->plane[0].resize(static_cast<size_t>(sh.y * sh.z));
    f->plane[1].resize(static_cast<size_t>(sh.x * sh.z));
    f->plane[2].resize(static_cast<size_t>(sh.x * sh.y));
    f->filled[0].assign(static_cast<size_t>(per), 0);
    f->filled[1].assign(static_cast<size_t>(per), 0);
    f->filled[2].assign(static_cast<size_t>(per * per), 0);
  }
  const Index3 lo = f->box.inclusive_min(), sh = f->box.shape();
  std::vector<BoxInto> parts;
  for (const Index3& nb : missing) {
    uint8_t& done = f->filled[axis][tile_of(nb)];
    if (done) continue;
    // The brick's first layer on `axis`: the part of the face it holds.
    const Box3 bb = grid.BrickBox(nb);
    Index3 hi = bb.exclusive_max();
    hi[axis] = lo[axis] + 1;
    const Box3 part(bb.inclusive_min(), hi);
    const Index3 p0 = part.inclusive_min();
    parts.push_back({part, f->plane[axis].data() + f->Offset(axis, p0.x, p0.y, p0.z)});
    done = 1;
  }
  // Strides of the plane's layout in x, y, z terms.
  const int64_t sy = axis == 0 ? 1 : axis == 1 ? 0 : sh.x;
  const int64_t sz = axis == 0 ? sh.y : axis == 1 ? sh.x : 0;
  view.DecodeInto(parts.data(), parts.size(), sy, sz);
  store.KeepDerived(kFacesKind, view.level(), view.method(), t, std::shared_ptr<const ShardFaces>(f));
  return std::shared_ptr<const ShardFaces>(std::move(f));
}

}  // namespace

Status ReadPaddedBricks(const Store& store, int level, Method method, const std::vector<Index3>& bricks,
                        std::vector<std::shared_ptr<PaddedBrick>>* out, ReadStats* stats) {
  const Manifest& m = store.manifest();
  SKYBRICK_RETURN_IF_ERROR(CheckLevel(level, m.level_count()));
  out->resize(bricks.size());
  if (bricks.empty()) return Status::Ok();
  const LevelGrid grid{m.levels[static_cast<size_t>(level)].dims, m.brick, m.shard_xy};
  const Index3 count = grid.BrickCount(), dims = grid.dims;
  const Box3 all = Box3::FromDims(count);
  const Index3 s = grid.ShardOfBrick(bricks.front());
  for (const Index3& bi : bricks) {
    if (!all.Contains(bi))
      return InvalidArgument("brick " + bi.ToString() + " is outside level " + std::to_string(level));
    if (!(grid.ShardOfBrick(bi) == s))
      return InvalidArgument("bricks " + bricks.front().ToString() + " and " + bi.ToString() +
                             " are in different shards");
  }
  // The shard (k = 0) and those above it (bit 0 of k: +x, 1: +y, 2: +z) that exist in the level:
  // the aprons reach into them. Views read nothing until loaded.
  ShardView views[8];
  const Box3 shards = Box3::FromDims(grid.ShardCount());
  for (int k = 0; k < 8; ++k) {
    const Index3 t{s.x + (k & 1), s.y + ((k >> 1) & 1), s.z + (k >> 2)};
    if (!shards.Contains(t)) continue;
    SKYBRICK_ASSIGN_OR_RETURN(views[k], store.Shard(level, method, t));
  }
  ShardView& own = views[0];
  if (!own.stored()) {  // a blank shard is not stored
    for (auto& pb : *out) pb.reset();
    return Status::Ok();
  }
  ReadStats local;
  const int64_t b = grid.brick, p = b + 1;
  // Which shard brick nb lies in, as an offset from s (bit 0: +x, 1: +y, 2: +z; 0: s itself).
  auto next_of = [&](const Index3& nb) {
    const Index3 t = grid.ShardOfBrick(nb);
    return static_cast<int>((t.x - s.x) | ((t.y - s.y) << 1) | ((t.z - s.z) << 2));
  };
  auto stored_at = [&](const Index3& nb) { return all.Contains(nb) && views[next_of(nb)].KnownStored(nb); };
  // Blank bricks (the shard's topology, once known) cost no read.
  if (!own.topology_known()) SKYBRICK_RETURN_IF_ERROR(own.Load(&local));
  std::vector<size_t> todo;
  for (size_t i = 0; i < bricks.size(); ++i) {
    if (stored_at(bricks[i])) todo.push_back(i);
    else (*out)[i].reset();
  }
  if (todo.empty()) {
    if (stats) stats->shards_opened += local.shards_opened;
    return Status::Ok();
  }
  SKYBRICK_RETURN_IF_ERROR(own.Load(&local));
  auto face_axis = [](int k) { return (k & 4) ? 2 : (k & 2) ? 1 : 0; };
  std::shared_ptr<const ShardFaces> faces[8];
  std::vector<Index3> need[8];
  for (size_t i : todo)
    for (int mm = 1; mm < 8; ++mm) {
      const Index3 bi = bricks[i];
      const Index3 nb{bi.x + (mm & 1), bi.y + ((mm >> 1) & 1), bi.z + (mm >> 2)};
      if (!all.Contains(nb)) continue;
      if (const int k = next_of(nb)) need[k].push_back(nb);
    }
  for (int k = 1; k < 8; ++k) {
    if (need[k].empty()) continue;
    SKYBRICK_ASSIGN_OR_RETURN(faces[k], GetFaces(store, views[k], face_axis(k), need[k], &local));
  }
  std::atomic<int64_t> made{0};
  const size_t p3 = static_cast<size_t>(p * p * p);
  tbb::this_task_arena::isolate([&] {
    tbb::parallel_for(size_t{0}, todo.size(), [&](size_t j) {
      const size_t i = todo[j];
      const Index3 bi = bricks[i];
      std::shared_ptr<PaddedBrick>& pb = (*out)[i];
      if (!pb) pb = std::make_shared<PaddedBrick>();
      pb->values.resize(p3);  // not zeroed: every value is written
      float* values = pb->values.data();
      const Index3 o{bi.x * b, bi.y * b, bi.z * b};
      // A brick at the level's upper edge: what lies beyond the level is NaN.
      if (o.x + p > dims.x || o.y + p > dims.y || o.z + p > dims.z) std::fill_n(values, p3, kNaN);
      uint32_t stored = 0;
      BoxInto decode[8];  // the parts in this brick's own shard, decoded in one call
      size_t n = 0;
      for (int mm = 0; mm < 8; ++mm) {
        const Index3 d{mm & 1, (mm >> 1) & 1, mm >> 2};
        Index3 lo, hi;
        for (int a = 0; a < 3; ++a) {
          lo[a] = d[a] ? o[a] + b : o[a];
          hi[a] = std::min(d[a] ? o[a] + b + 1 : o[a] + b, dims[a]);
        }
        const Box3 part(lo, hi);
        if (part.IsEmpty()) continue;
        float* at = values + ((lo.z - o.z) * p + (lo.y - o.y)) * p + (lo.x - o.x);
        const Index3 nb{bi.x + d.x, bi.y + d.y, bi.z + d.z};
        if (mm != 0 && stored_at(nb)) stored |= 1u << mm;
        const int k = next_of(nb);
        if (k == 0) {
          decode[n++] = {part, at};
        } else if (faces[k]) {
          faces[k]->CopyInto(face_axis(k), part, at, p, p * p);
        } else {
          const Index3 sh = part.shape();
          for (int64_t z = 0; z < sh.z; ++z)
            for (int64_t y = 0; y < sh.y; ++y) std::fill_n(at + (z * p + y) * p, static_cast<size_t>(sh.x), kNaN);
        }
      }
      own.DecodeInto(decode, n, p, p * p);
      // Whether the brick itself holds a finite voxel (as a decoded brick would be null).
      const Index3 mine = grid.BrickBox(bi).shape();
      bool finite = false;
      for (int64_t z = 0; z < mine.z && !finite; ++z)
        for (int64_t y = 0; y < mine.y && !finite; ++y) {
          const float* r = values + (z * p + y) * p;
          for (int64_t x = 0; x < mine.x; ++x)
            if (r[x] == r[x]) {
              finite = true;
              break;
            }
        }
      if (!finite) {
        pb.reset();
        return;
      }
      ++made;
      pb->stored = stored;
      ComputeMajorant(pb.get(), static_cast<int>(b));
    });
  });
  local.bricks_loaded += made;
  local.bricks_touched += made;
  if (stats) {
    stats->bricks_touched += local.bricks_touched;
    stats->bricks_loaded += local.bricks_loaded;
    stats->shards_opened += local.shards_opened;
  }
  return Status::Ok();
}

}  // namespace skybrick::detail
