#include "skybrick/ingest/ingest.h"

#include <tbb/blocked_range.h>
#include <tbb/combinable.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>

#include <cctype>
#include <cstdint>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cmath>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <future>
#include <mutex>
#include <new>
#include <thread>

#include "skybrick/ingest/progress.h"
#include "skybrick/lod/pyramid_builder.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/core/units.h"
#include "skybrick/store/writer.h"
#include "comm.h"
#include "scratch.h"
#include "stats.h"

#ifndef SKYBRICK_VERSION
#define SKYBRICK_VERSION "0.1.0"
#endif

namespace skybrick {

namespace fs = std::filesystem;

namespace {

constexpr int kFineBins = 65536;
constexpr int kHistogramBins = 1024;

std::string UtcNow() {
  std::time_t t = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

// Writes every shard of one brick row of a level, in parallel; records what was written.
class RowWriter {
 public:
  RowWriter(std::string dir, Index3 dims0, int brick, int shard_xy, std::string uuid)
      : dir_(std::move(dir)), dims0_(dims0), brick_(brick), shard_xy_(shard_xy), uuid_(std::move(uuid)) {}

  // Writes the shards of brick row `row` of `level` that `region` (global voxels of the level; its z
  // range is the row's planes) covers. The region starts on a shard boundary in x and y.
  Status Write(int level, int64_t row, const Box3& region,
               const std::vector<std::pair<Method, const float*>>& planes) {
    const LevelGrid grid{LevelDims(dims0_, level), brick_, shard_xy_};
    const Index3 lo = region.inclusive_min(), hi = region.exclusive_max();
    const int64_t sx0 = lo.x / shard_xy_, sy0 = lo.y / shard_xy_;
    const int64_t nsx = (hi.x - 1) / shard_xy_ - sx0 + 1, nsy = (hi.y - 1) / shard_xy_ - sy0 + 1;
    std::vector<std::pair<Method, DenseView>> views;
    for (const auto& [m, p] : planes) views.push_back({m, DenseView{p, region}});
    Status first;
    tbb::parallel_for(int64_t{0}, nsx * nsy, [&](int64_t i) {
      const Index3 s{sx0 + i % nsx, sy0 + i / nsx, row};
      auto r = WriteShard(dir_, level, s, grid, views, uuid_);
      // One lock for the whole writer: rows of different levels are written at the same time.
      std::lock_guard<std::mutex> lock(mu_);
      if (!r.ok()) {
        if (first.ok()) first = r.status();
        return;
      }
      if (!r->relative_path.empty()) {
        files_[r->relative_path] = r->entry;
        ++shards_per_level_[level];
        bytes_ += r->entry.size;
      }
    });
    return first;
  }

  std::map<std::string, FileEntry>& files() { return files_; }
  int64_t shards(int level) { return shards_per_level_[level]; }
  int64_t bytes() const { return bytes_; }

 private:
  std::string dir_;
  Index3 dims0_;
  int brick_, shard_xy_;
  std::string uuid_;  // the store's, written into every shard
  std::mutex mu_;  // guards files_, shards_per_level_, bytes_
  std::map<std::string, FileEntry> files_;
  std::map<int, int64_t> shards_per_level_;
  int64_t bytes_ = 0;
};

// The second pass: an exact histogram of the finite level-0 values of planes [z0, z1) over
// [lo, hi], which are known only after the first pass. It re-reads the input in the same bounded
// chunks (sequentially, the next chunk read while this one is binned) and adds to `fine`
// (kFineBins + 1 counts, the last for blanks): integer counts, so ranks' parts sum exactly.
Status BinHistogram(VolumeSource* source, int64_t chunk_voxels, int64_t z0, int64_t z1, double lo,
                    double hi, Progress* progress, int64_t work_before, std::vector<int64_t>* fine_out) {
  const double span = hi - lo;
  const double scale = span > 0 ? kFineBins / span : 0.0;
  const Index3 d = source->info().dims;
  // Chunks of whole rows: as many planes as fit, or bands of rows of one plane.
  const int64_t rows_per_chunk = std::max<int64_t>(1, chunk_voxels / d.x);
  std::vector<Box3> chunks;
  if (rows_per_chunk >= d.y) {
    const int64_t planes = std::max<int64_t>(1, rows_per_chunk / d.y);
    for (int64_t z = z0; z < z1; z += planes)
      chunks.push_back(Box3({0, 0, z}, {d.x, d.y, std::min(z1, z + planes)}));
  } else {
    for (int64_t z = z0; z < z1; ++z)
      for (int64_t y = 0; y < d.y; y += rows_per_chunk)
        chunks.push_back(Box3({0, y, z}, {d.x, std::min(d.y, y + rows_per_chunk), z + 1}));
  }
  tbb::combinable<std::vector<int64_t>> fine([] { return std::vector<int64_t>(kFineBins + 1, 0); });
  auto bin = [&](const void* data, bool swapped, int64_t n) {
    const auto* bytes = static_cast<const unsigned char*>(data);
    tbb::parallel_for(tbb::blocked_range<int64_t>(0, n, 1 << 16), [&](const auto& r) {
      auto& h = fine.local();
      // Bin indices first, then the increments: fused, the increments' store-to-load chains through
      // neighbouring bins cost 8x more (measured: 9.5 vs 1.2 ns per voxel).
      uint32_t idx[4096];
      for (int64_t k0 = r.begin(); k0 < r.end(); k0 += 4096) {
        const int64_t m = std::min<int64_t>(4096, r.end() - k0);
        for (int64_t j = 0; j < m; ++j) {
          uint32_t w;
          std::memcpy(&w, bytes + 4 * (k0 + j), 4);
          if (swapped) w = __builtin_bswap32(w);
          float x;
          std::memcpy(&x, &w, 4);
          const double t = (static_cast<double>(x) - lo) * scale;
          const double c = t < 0 ? 0 : (t > kFineBins - 1 ? kFineBins - 1 : t);
          idx[j] = std::isfinite(x) ? static_cast<uint32_t>(c) : kFineBins;  // kFineBins: blank
        }
        for (int64_t j = 0; j < m; ++j) ++h[idx[j]];
      }
    });
  };
  bool swapped = false;
  if (z1 <= z0) {
    // An idle rank: nothing to read.
  } else if (const void* mapped = source->MappedFloats(&swapped)) {
    // Contiguous float32: bin straight from the page cache, chunk by chunk, without copying.
    const int64_t first = z0 * d.x * d.y, last = z1 * d.x * d.y;
    for (int64_t at = first; at < last; at += chunk_voxels) {
      const int64_t n = std::min(chunk_voxels, last - at);
      bin(static_cast<const unsigned char*>(mapped) + 4 * at, swapped, n);
      source->ReleaseMapped(at, n);
      progress->Update(work_before + (at - first + n) * 4);
    }
  } else {
    std::vector<float> bufs[2];
    for (auto& b : bufs) b.resize(static_cast<size_t>(std::min(chunk_voxels, d.Volume())));
    auto read = [&](size_t i) { return source->ReadBox(chunks[i], bufs[i % 2].data()); };
    std::future<Status> next = std::async(std::launch::deferred, read, 0);
    int64_t done = 0;
    for (size_t i = 0; i < chunks.size(); ++i) {
      SKYBRICK_RETURN_IF_ERROR(next.get());
      if (i + 1 < chunks.size()) next = std::async(std::launch::async, read, i + 1);
      bin(bufs[i % 2].data(), false, chunks[i].Volume());
      done += chunks[i].Volume();
      progress->Update(work_before + done * 4);
    }
  }
  fine_out->assign(kFineBins + 1, 0);
  fine.combine_each([&](const std::vector<int64_t>& h) {
    for (size_t k = 0; k < fine_out->size(); ++k) (*fine_out)[k] += h[k];
  });
  return Status::Ok();
}

// The manifest's histogram and robust range from the whole cube's fine counts; checks they count
// exactly the finite voxels of the first pass.
Status FinishHistogram(const std::vector<int64_t>& fine, const detail::RunningStats& stats, Manifest* m) {
  m->histogram.counts.assign(kHistogramBins, 0);
  if (stats.n == 0) {
    m->histogram.lo = m->histogram.hi = std::nan("");
    m->robust_min = m->robust_max = std::nan("");
    return Status::Ok();
  }
  const double lo = stats.min, hi = stats.max, span = hi - lo;
  m->histogram.lo = lo;
  m->histogram.hi = hi;
  int64_t counted = 0;
  for (size_t k = 0; k < kFineBins; ++k) {
    m->histogram.counts[k / (kFineBins / kHistogramBins)] += fine[k];
    counted += fine[k];
  }
  if (counted != stats.n)
    return DataLoss("the input changed during ingest: " + std::to_string(stats.n) +
                    " finite voxels on the first read, " + std::to_string(counted) + " on the second");
  auto percentile = [&](double p) {
    if (span <= 0) return lo;
    const double target = p / 100.0 * static_cast<double>(counted);
    double cum = 0;
    for (size_t k = 0; k < kFineBins; ++k) {
      const double c = static_cast<double>(fine[k]);
      if (c > 0 && cum + c >= target) {
        const double frac = (target - cum) / c;
        return std::min(hi, lo + (static_cast<double>(k) + frac) * span / kFineBins);
      }
      cum += c;
    }
    return hi;
  };
  m->robust_min = percentile(0.5);
  m->robust_max = percentile(99.5);
  return Status::Ok();
}

// Meets the other ranks after a phase: OK when every rank's `st` is; else this rank's error, or a
// pointer to the rank that has it.
Status Agree(detail::Comm& comm, Status st) {
  if (comm.AllOk(st.ok())) return Status::Ok();
  if (!st.ok()) return st;
  return Internal("ingest failed on another rank (its message is above)");
}

// Test-only fault injection for the parallel ingest's tests: SKYBRICK_TEST_RANK_FAULT="R:kill" makes
// rank R SIGKILL itself after writing its first level-0 row, "R:fail" makes it return an IoError there.
void MaybeInjectFault(int rank, Status* st) {
  const char* v = std::getenv("SKYBRICK_TEST_RANK_FAULT");
  if (v == nullptr) return;
  const std::string spec = v;
  const size_t colon = spec.find(':');
  if (colon == std::string::npos || std::atoi(spec.substr(0, colon).c_str()) != rank) return;
  if (spec.substr(colon + 1) == "kill") std::raise(SIGKILL);
  if (spec.substr(colon + 1) == "fail") *st = IoError("injected fault on rank " + std::to_string(rank));
}

std::string PackFiles(const std::map<std::string, FileEntry>& files) {
  std::string out;
  for (const auto& [path, e] : files)
    out += path + "\t" + std::to_string(e.size) + "\t" + std::to_string(e.crc32c) + "\n";
  return out;
}

Status UnpackFiles(const std::string& text, std::map<std::string, FileEntry>* files) {
  size_t at = 0;
  while (at < text.size()) {
    const size_t t1 = text.find('\t', at), t2 = text.find('\t', t1 + 1), nl = text.find('\n', t2 + 1);
    if (t1 == std::string::npos || t2 == std::string::npos || nl == std::string::npos)
      return Internal("a rank's file list is cut");
    FileEntry e;
    e.size = std::strtoll(text.c_str() + t1 + 1, nullptr, 10);
    e.crc32c = static_cast<uint32_t>(std::strtoul(text.c_str() + t2 + 1, nullptr, 10));
    if (!files->emplace(text.substr(at, t1 - at), e).second)
      return Internal("two ranks wrote " + text.substr(at, t1 - at));
    at = nl + 1;
  }
  return Status::Ok();
}

}  // namespace

int IngestRank() { return detail::Comm::World().rank(); }
int IngestRanks() { return detail::Comm::World().size(); }
void FinalizeIngestRanks() { detail::Comm::Finalize(); }


namespace {

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// Opens the input as Ingest would, with Stokes plane `stokes`, for its SourceInfo.
Result<std::unique_ptr<VolumeSource>> OpenForInfo(const IngestOptions& o, int stokes,
                                                  const std::string& scratch_dir) {
  ImageOptions io;
  io.stokes = stokes;
  io.memory_limit = o.memory_limit;
  if (IsCasaImage(o.input)) return OpenCasaSource(o.input, io);
  if (IsHdf5Name(o.input)) return OpenHdf5Source(o.input, io);
  if (!IsFitsName(o.input)) return InvalidArgument("--stokes is for FITS, CASA and HDF5 input");
  FitsOptions fo;
  fo.hdu = o.hdu;
  fo.stokes = stokes;
  fo.scratch_dir = scratch_dir;
  return OpenFitsSource(o.input, fo);
}

}  // namespace

Result<std::vector<std::string>> ListStokes(const IngestOptions& o) {
  std::error_code ec;
  if (!fs::exists(o.input, ec)) return NotFound("input " + o.input + " does not exist");
  fs::path parent = fs::absolute(o.output, ec).parent_path();
  if (!fs::is_directory(parent, ec)) return NotFound("the folder of " + o.output + " does not exist");
  SKYBRICK_ASSIGN_OR_RETURN(auto source, OpenForInfo(o, 0, parent.string()));
  if (source->info().stokes_names.empty())
    return InvalidArgument(o.input + " has no Stokes axis (CTYPE STOKES); drop --stokes");
  return source->info().stokes_names;
}

std::string StokesOutputPath(const std::string& output, const std::string& name) {
  std::string base = output;
  while (base.size() > 1 && base.back() == '/') base.pop_back();
  const std::string suffix = ".skyb";
  if (base.size() > suffix.size() && Lower(base.substr(base.size() - suffix.size())) == suffix)
    return base.substr(0, base.size() - suffix.size()) + "-" + name + base.substr(base.size() - suffix.size());
  return base + "-" + name;
}

Result<std::vector<IngestReport>> IngestEachStokes(const IngestOptions& o) {
  SKYBRICK_ASSIGN_OR_RETURN(std::vector<std::string> names, ListStokes(o));
  std::vector<std::string> outputs;
  for (size_t i = 0; i < names.size(); ++i) {
    for (size_t j = 0; j < i; ++j)
      if (Lower(names[j]) == Lower(names[i]))
        return InvalidArgument(o.input + ": Stokes planes " + std::to_string(j) + " and " + std::to_string(i) +
                               " are both " + names[i] + "; ingest them one by one with --stokes N");
    outputs.push_back(StokesOutputPath(o.output, names[i]));
    std::error_code ec;
    if (fs::exists(fs::symlink_status(outputs.back(), ec))) {
      if (!o.force) return AlreadyExists("store " + outputs.back() + " exists; use --force to replace it");
      // As Ingest would refuse, but before any plane is written.
      if (!fs::is_regular_file(fs::path(outputs.back()) / kManifestName, ec))
        return AlreadyExists(outputs.back() + " exists and is not a skybrick store; refusing to replace it");
    }
  }
  std::vector<IngestReport> reports;
  for (size_t i = 0; i < names.size(); ++i) {
    IngestOptions one = o;
    one.stokes = static_cast<int>(i);
    one.stokes_name.clear();
    one.output = outputs[i];
    one.command_line = o.command_line;
    auto r = Ingest(one);
    if (!r.ok())
      return Status(r.status().code(), "Stokes " + names[i] + " (plane " + std::to_string(i) + "): " +
                                           r.status().message());
    reports.push_back(std::move(*r));
  }
  return reports;
}

namespace {
Result<IngestReport> IngestImpl(const IngestOptions& o_in);
}  // namespace

// The driver boundary: an allocation failure anywhere below becomes a Status (unwinding runs the
// builder's destructor, which removes the partial folder) instead of escaping as bad_alloc.
Result<IngestReport> Ingest(const IngestOptions& o_in) {
  try {
    return IngestImpl(o_in);
  } catch (const std::bad_alloc&) {
    return ResourceExhausted("ingest of " + o_in.input + " ran out of memory (the cube is too large for this machine)");
  }
}

namespace {
Result<IngestReport> IngestImpl(const IngestOptions& o_in) {
  if (o_in.stokes == kAllStokes) return InvalidArgument("--stokes all makes several stores: use IngestEachStokes");
  IngestOptions o = o_in;
  if (!o.stokes_name.empty()) {
    SKYBRICK_ASSIGN_OR_RETURN(std::vector<std::string> names, ListStokes(o));
    o.stokes = -1;
    for (size_t i = 0; i < names.size() && o.stokes < 0; ++i)
      if (Lower(names[i]) == Lower(o.stokes_name)) o.stokes = static_cast<int>(i);
    if (o.stokes < 0) {
      std::string all;
      for (const auto& n : names) all += (all.empty() ? "" : " ") + n;
      return InvalidArgument("--stokes " + o.stokes_name + ": " + o.input + " has Stokes " + all);
    }
    o.stokes_name.clear();
  }
  const auto t0 = std::chrono::steady_clock::now();
  detail::Comm& comm = detail::Comm::World();
  if (comm.launched_without_mpi())
    return InvalidArgument("started by an MPI launcher, but this skybrick was built without MPI "
                           "(install libopenmpi-dev and rebuild), so its ranks cannot work together");
  const int rank = comm.rank();
  std::optional<tbb::global_control> threads;
  if (o.threads > 0)
    threads.emplace(tbb::global_control::max_allowed_parallelism, static_cast<size_t>(o.threads));
  const int nthreads =
      o.threads > 0 ? o.threads : static_cast<int>(std::thread::hardware_concurrency());
  const bool casa = IsCasaImage(o.input);
  const bool hdf5 = !casa && IsHdf5Name(o.input);
  const bool fits = !casa && !hdf5 && IsFitsName(o.input);
  const bool raw = !casa && !hdf5 && !fits;
  // gzip has no random access: such an input is decompressed and ingested by rank 0 alone. CASA,
  // MIRIAD and HDF5 images are read by rank 0 alone too (their readers are not tested in parallel).
  const bool serial_only = casa || hdf5 ||
                           (fits && o.input.size() > 3 &&
                            (o.input.compare(o.input.size() - 3, 3, ".gz") == 0 ||
                             o.input.compare(o.input.size() - 3, 3, ".GZ") == 0));
  // Checks every rank makes alike (they see the same files).
  {
    Status st;
    std::error_code ec;
    if (!casa && !fs::is_regular_file(o.input, ec))
      st = fs::is_directory(o.input, ec)
               ? InvalidArgument(o.input + " is a folder but not a CASA image (no table.dat) or MIRIAD image")
           : fs::exists(o.input, ec) ? InvalidArgument(o.input + " is not a regular file")
                                     : NotFound("input " + o.input + " does not exist");
    else if (!raw && o.dims)
      st = InvalidArgument("--dims is for raw input; FITS, CASA and HDF5 images carry their own");
    else if (raw && !o.dims)
      st = InvalidArgument(o.input + " is read as raw (not .fits/.fit/.fts/.fz/.gz/.h5/.hdf5) and needs --dims NX,NY,NZ");
    else if (raw && (o.hdu >= 0 || o.stokes >= 0))
      st = InvalidArgument("--hdu and --stokes are for FITS, CASA and HDF5 input");
    else if ((casa || hdf5) && o.hdu >= 0)
      st = InvalidArgument("--hdu is for FITS input");
    SKYBRICK_RETURN_IF_ERROR(Agree(comm, st));
  }

  // Rank 0 owns the partial folder (its destructor removes it unless committed); the others write
  // their shards into it. It opens the input first and tells the others its shape.
  std::unique_ptr<StoreBuilder> builder;
  std::unique_ptr<VolumeSource> source;
  std::string dir;
  auto open_source = [&](const std::string& scratch_dir) -> Status {
    if (casa || hdf5) {
      ImageOptions io;
      io.stokes = o.stokes;
      io.memory_limit = o.memory_limit;
      SKYBRICK_ASSIGN_OR_RETURN(source, casa ? OpenCasaSource(o.input, io) : OpenHdf5Source(o.input, io));
    } else if (fits) {
      FitsOptions fo;
      fo.hdu = o.hdu;
      fo.stokes = o.stokes;
      fo.scratch_dir = scratch_dir;
      SKYBRICK_ASSIGN_OR_RETURN(source, OpenFitsSource(o.input, fo));
    } else {
      SKYBRICK_ASSIGN_OR_RETURN(source, OpenRawSource(o.input, *o.dims, o.dtype, o.big_endian));
    }
    return Status::Ok();
  };
  std::string shape;  // "nx ny nz bytes_per_voxel reader_bytes" from rank 0
  std::string store_uuid;  // written into every shard (issue 14's shard identity): rank 0's
  {
    Status st;
    if (rank == 0) {
      auto b = StoreBuilder::Create(o.output, o.force);
      if (!b.ok()) st = b.status();
      else builder = std::move(*b);
      if (st.ok()) st = open_source(builder->dir());
      if (st.ok()) {
        const SourceInfo& si = source->info();
        int bpv = fits  ? std::max<int>(1, static_cast<int>(si.file_bytes / std::max<int64_t>(1, si.dims.Volume())))
                  : raw ? RawTypeBytes(o.dtype)
                        : 4;
        dir = builder->dir();
        store_uuid = o.store_uuid.empty() ? builder->uuid() : o.store_uuid;
        shape = std::to_string(si.dims.x) + " " + std::to_string(si.dims.y) + " " +
                std::to_string(si.dims.z) + " " + std::to_string(bpv) + " " +
                std::to_string(si.reader_bytes);
      }
    }
    SKYBRICK_RETURN_IF_ERROR(Agree(comm, st));
  }
  comm.Broadcast(&dir);
  comm.Broadcast(&shape);
  comm.Broadcast(&store_uuid);
  Index3 dims;
  int input_bpv = 4;
  int64_t reader_bytes = 0;  // what the reader holds itself (a CASA image's tile cache)
  {
    long long v[5] = {0, 0, 0, 0, 0};
    std::sscanf(shape.c_str(), "%lld %lld %lld %lld %lld", &v[0], &v[1], &v[2], &v[3], &v[4]);
    dims = {v[0], v[1], v[2]};
    input_bpv = static_cast<int>(v[3]);
    reader_bytes = v[4];
  }
  PlanOptions po;
  po.brick = o.brick;
  po.shard_xy = o.shard_xy;
  po.input_bytes_per_voxel = input_bpv;
  // What the reader holds itself (a CASA image's tile cache) is not the plan's to spend.
  po.memory_limit = std::max<int64_t>(1, o.memory_limit - reader_bytes);
  po.threads = nthreads;
  po.force_column = o.force_column;
  po.ranks = serial_only ? 1 : comm.size();
  SKYBRICK_ASSIGN_OR_RETURN(IngestPlan plan, PlanIngest(dims, po));  // alike on every rank
  const StagePlan& stage0 = plan.stages[0];
  // Plain variables, not a structured binding: lambdas below capture them (C++17, clang).
  const std::pair<int64_t, int64_t> planes = rank < plan.ranks ? plan.RankPlanes(rank) : std::pair<int64_t, int64_t>{0, 0};
  const int64_t z0 = planes.first, z1 = planes.second;
  const bool busy = z1 > z0;
  // The per-plane statistics below are O(nz): a cube declaring billions of planes would throw
  // bad_alloc there. Refuse it with one line instead (dims.z, not z1 - z0, so every rank agrees).
  {
    const int64_t stats_bytes = dims.z * static_cast<int64_t>(sizeof(detail::RunningStats));
    if (dims.z > INT64_MAX / static_cast<int64_t>(sizeof(detail::RunningStats)) || stats_bytes > o.memory_limit)
      return ResourceExhausted(o.input + " declares " + dims.ToString() + ": the statistics of its " +
                               std::to_string(dims.z) + " planes alone need " + std::to_string(stats_bytes) +
                               " bytes, over the memory limit of " + std::to_string(o.memory_limit));
  }

  // The other ranks open the input (when they have planes to read) and the stage-0 scratch cube that
  // rank 0 created.
  const std::string scratch0 =
      stage0.spill ? dir + "/scratch-L" + std::to_string(stage0.top_level + 1) + ".acc" : "";
  std::unique_ptr<detail::AccScratch> stage0_scratch;
  {
    Status st;
    if (rank == 0 && stage0.spill) {
      auto sc = detail::AccScratch::Create(scratch0, LevelDims(dims, stage0.top_level + 1));
      if (!sc.ok()) st = sc.status();
      else stage0_scratch = std::move(*sc);
    }
    SKYBRICK_RETURN_IF_ERROR(Agree(comm, st));
    if (rank != 0 && busy) {
      // Every rank writes into rank 0's partial folder: OUTPUT must be on a filesystem they share.
      std::error_code ec;
      if (!fs::is_directory(dir, ec))
        st = InvalidArgument("it does not see " + dir +
                             ": the output folder must be on a filesystem every rank shares");
      if (st.ok()) st = open_source(dir);
      if (st.ok() && source->info().dims != dims)
        st = Internal("it sees " + o.input + " as " +
                      source->info().dims.ToString() + ", rank 0 as " + dims.ToString());
      if (st.ok() && stage0.spill) {
        auto sc = detail::AccScratch::Open(scratch0, LevelDims(dims, stage0.top_level + 1));
        if (!sc.ok()) st = sc.status();
        else stage0_scratch = std::move(*sc);
      }
    }
    SKYBRICK_RETURN_IF_ERROR(Agree(comm, st));
  }

  RowWriter writer(dir, dims, plan.brick, plan.shard_xy, store_uuid);
  // Statistics per plane of this rank's slab (columns merged in order), folded in z order on rank 0:
  // the same sums in the same order whatever the number of ranks.
  std::vector<detail::RunningStats> plane_stats(static_cast<size_t>(z1 - z0));
  const int64_t slab_voxels = plan.plane_voxels * (z1 - z0);
  // Rank 0 reports its own share: the slab twice (stage 0 and the histogram) and the later stages.
  int64_t total_work = slab_voxels * 8, work_done = 0;
  if (rank == 0)
    for (const StagePlan& st : plan.stages)
      if (st.base_level > 0) total_work += st.base_dims.Volume() * kAccRecordBytes;
  Progress progress(comm.parallel() ? "ingest (rank 0 of " + std::to_string(comm.size()) + ")" : "ingest",
                    total_work, o.progress && rank == 0);
  auto sink = [&](int level, int64_t row, const Box3& region, const float* mx, const float* mean,
                  int64_t) {
    return writer.Write(level, row, region, {{Method::kMax, mx}, {Method::kMean, mean}});
  };

  // Stage 0 over this rank's slab: level-0 shards, the levels above up to stage0.top_level, and the
  // spilled accumulators of the next level into the shared scratch cube.
  auto run_stage0 = [&]() -> Status {
    if (!busy) return Status::Ok();
    SpillSink spill;
    if (stage0_scratch)
      spill = [&](int, int64_t z, Index3 origin, const AccPlane& plane) {
        return stage0_scratch->WritePlane(z, origin, plane);
      };
    std::vector<std::vector<float>> slabs(static_cast<size_t>(stage0.slab_buffers));
    for (auto& sl : slabs) sl.resize(static_cast<size_t>(plan.slab_bytes / 4));
    const int64_t row0 = z0 / plan.brick, row1 = (z1 + plan.brick - 1) / plan.brick;
    for (int64_t cy = 0; cy < stage0.columns.y; ++cy) {
      for (int64_t cx = 0; cx < stage0.columns.x; ++cx) {
        const Box3 col = stage0.ColumnBox(cx, cy);
        const Index3 c0 = col.inclusive_min(), c1 = col.exclusive_max();
        PyramidColumn pc{0, {col.shape().x, col.shape().y, z1 - z0}, {c0.x, c0.y, z0},
                         stage0.top_level, stage0.spill};
        PyramidBuilder pyramid(pc, plan.brick, sink, spill);
        auto read_row = [&](int64_t row, std::vector<float>* slab) {
          const Box3 b({c0.x, c0.y, plan.RowFirstPlane(row)},
                       {c1.x, c1.y, plan.RowFirstPlane(row) + plan.RowPlanes(row)});
          return source->ReadBox(b, slab->data());
        };
        const int64_t plane_voxels = col.shape().x * col.shape().y;
        std::future<Status> next = std::async(std::launch::deferred, read_row, row0,
                                              &slabs[static_cast<size_t>(row0 % stage0.slab_buffers)]);
        for (int64_t row = row0; row < row1; ++row) {
          SKYBRICK_RETURN_IF_ERROR(next.get());
          std::vector<float>& slab = slabs[static_cast<size_t>(row % stage0.slab_buffers)];
          if (row + 1 < row1 && stage0.slab_buffers == 2)
            next = std::async(std::launch::async, read_row, row + 1,
                              &slabs[static_cast<size_t>((row + 1) % 2)]);
          const int64_t nplanes = plan.RowPlanes(row);
          tbb::parallel_for(int64_t{0}, nplanes, [&](int64_t p) {
            detail::RunningStats s;
            s.AddBlock(slab.data() + p * plane_voxels, plane_voxels);
            plane_stats[static_cast<size_t>(plan.RowFirstPlane(row) + p - z0)].Merge(s);
          });
          const Box3 region({c0.x, c0.y, plan.RowFirstPlane(row)},
                            {c1.x, c1.y, plan.RowFirstPlane(row) + nplanes});
          Status st0, st1;
          tbb::parallel_invoke([&] { st0 = writer.Write(0, row, region, {{Method::kData, slab.data()}}); },
                               [&] { st1 = pyramid.AddFloatRow(slab.data(), nplanes); });
          SKYBRICK_RETURN_IF_ERROR(st0);
          SKYBRICK_RETURN_IF_ERROR(st1);
          if (row == row0 && cx == 0 && cy == 0) MaybeInjectFault(rank, &st0);
          SKYBRICK_RETURN_IF_ERROR(st0);
          if (row + 1 < row1 && stage0.slab_buffers == 1)
            next = std::async(std::launch::deferred, read_row, row + 1, &slabs[0]);
          work_done += plane_voxels * nplanes * 4;
          progress.Update(work_done);
        }
        SKYBRICK_RETURN_IF_ERROR(pyramid.Finish());
      }
    }
    return Status::Ok();
  };
  SKYBRICK_RETURN_IF_ERROR(Agree(comm, run_stage0()));
  if (rank != 0) stage0_scratch.reset();  // closes this rank's handle; rank 0 removes the file later

  // Statistics: rank 0 folds every plane's in z order and hands out the whole cube's.
  detail::RunningStats stats;
  {
    std::string mine(reinterpret_cast<const char*>(plane_stats.data()),
                     plane_stats.size() * sizeof(detail::RunningStats));
    std::string folded;
    for (const std::string& part : comm.Gather(mine)) {
      for (size_t at = 0; at + sizeof(detail::RunningStats) <= part.size(); at += sizeof(detail::RunningStats)) {
        detail::RunningStats s;
        std::memcpy(&s, part.data() + at, sizeof s);
        stats.Merge(s);
      }
    }
    if (rank == 0) folded.assign(reinterpret_cast<const char*>(&stats), sizeof stats);
    comm.Broadcast(&folded);
    std::memcpy(&stats, folded.data(), sizeof stats);
  }
  std::vector<int64_t> counts{source && busy ? source->clamped() : 0};  // before the histogram pass
  comm.SumInt64(&counts);
  const int64_t clamped = counts[0];

  // The histogram: every rank bins its slab; the counts sum exactly.
  std::vector<int64_t> fine(kFineBins + 1, 0);
  if (stats.n > 0) {
    Status st;
    if (busy)
      st = BinHistogram(source.get(), std::max<int64_t>(plan.slab_bytes / 4, 1 << 20), z0, z1, stats.min,
                        stats.max, &progress, slab_voxels * 4, &fine);
    SKYBRICK_RETURN_IF_ERROR(Agree(comm, st));
    comm.SumInt64(&fine);
  }
  work_done = slab_voxels * 8;

  // The later stages are small (the levels above stage 0's, 1/8 of the voxels per level): rank 0
  // builds them from the scratch cube, as a serial ingest does.
  auto run_later_stages = [&]() -> Status {
    if (rank != 0) return Status::Ok();
    std::unique_ptr<detail::AccScratch> in_scratch = std::move(stage0_scratch);
    for (size_t si = 1; si < plan.stages.size(); ++si) {
      const StagePlan& stage = plan.stages[si];
      std::unique_ptr<detail::AccScratch> out_scratch;
      if (stage.spill) {
        SKYBRICK_ASSIGN_OR_RETURN(
            out_scratch, detail::AccScratch::Create(
                             dir + "/scratch-L" + std::to_string(stage.top_level + 1) + ".acc",
                             LevelDims(dims, stage.top_level + 1)));
      }
      SpillSink spill;
      if (out_scratch)
        spill = [&](int, int64_t z, Index3 origin, const AccPlane& plane) {
          return out_scratch->WritePlane(z, origin, plane);
        };
      for (int64_t cy = 0; cy < stage.columns.y; ++cy) {
        for (int64_t cx = 0; cx < stage.columns.x; ++cx) {
          const Box3 col = stage.ColumnBox(cx, cy);
          PyramidColumn pc{stage.base_level, col.shape(), col.inclusive_min(), stage.top_level,
                           stage.spill};
          PyramidBuilder pyramid(pc, plan.brick, sink, spill);
          AccPlane plane;
          for (int64_t z = 0; z < stage.base_dims.z; ++z) {
            SKYBRICK_RETURN_IF_ERROR(in_scratch->ReadPlane(z, col, &plane));
            SKYBRICK_RETURN_IF_ERROR(pyramid.AddAccPlane(plane));
            work_done += col.shape().x * col.shape().y * kAccRecordBytes;
            progress.Update(work_done);
          }
          SKYBRICK_RETURN_IF_ERROR(pyramid.Finish());
        }
      }
      in_scratch = std::move(out_scratch);
    }
    return Status::Ok();
  };
  SKYBRICK_RETURN_IF_ERROR(Agree(comm, run_later_stages()));

  // What every rank wrote, on rank 0.
  std::vector<int64_t> shard_counts(static_cast<size_t>(plan.levels), 0);
  for (int l = 0; l < plan.levels; ++l) shard_counts[static_cast<size_t>(l)] = writer.shards(l);
  comm.SumInt64(&shard_counts);
  std::vector<int64_t> store_bytes{writer.bytes()};
  comm.SumInt64(&store_bytes);
  const std::vector<std::string> file_lists = comm.Gather(PackFiles(writer.files()));

  Manifest m;
  Status commit;
  if (rank == 0) {
    const SourceInfo info = source->info();
    m.dims = dims;
    m.brick = plan.brick;
    m.shard_xy = plan.shard_xy;
    m.source_type = info.type_name;
    m.store_uuid = store_uuid;
    for (int l = 0; l < plan.levels; ++l)
      m.levels.push_back({l, LevelDims(dims, l), shard_counts[static_cast<size_t>(l)]});
    m.stats.finite = stats.n;
    m.stats.blank = stats.blank;
    if (stats.n > 0) {
      m.stats.min = stats.min;
      m.stats.max = stats.max;
      m.stats.mean = stats.mean;
      m.stats.sum = stats.sum;
      m.stats.std = std::sqrt(stats.m2 / static_cast<double>(stats.n));
    } else {
      m.stats.min = m.stats.max = m.stats.mean = m.stats.sum = m.stats.std = std::nan("");
    }
    commit = FinishHistogram(fine, stats, &m);
    m.header_cards = info.header_cards;
    for (int a = 0; a < 3; ++a) m.axes[a] = info.axes[a];
    for (size_t r = 0; r < file_lists.size() && commit.ok(); ++r) commit = UnpackFiles(file_lists[r], &m.files);
    m.provenance["source"] = fs::absolute(o.input).lexically_normal().string();
    m.provenance["source_bytes"] = std::to_string(info.file_bytes);
    m.provenance["source_type"] = info.type_name;
    m.provenance["source_layout"] = info.description;
    m.provenance["command"] = o.command_line;
    m.provenance["skybrick_version"] = SKYBRICK_VERSION;
    m.provenance["created"] = UtcNow();
    m.provenance["clamped_values"] = std::to_string(clamped);
    if (comm.parallel()) m.provenance["ranks"] = std::to_string(comm.size());
  }
  source.reset();  // removes a decompressed .gz scratch copy from the store folder before commit
  if (rank == 0 && commit.ok()) commit = builder->Commit(m);
  SKYBRICK_RETURN_IF_ERROR(Agree(comm, commit));

  IngestReport report;
  report.output = o.output;
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  report.store_bytes = store_bytes[0];
  report.clamped = clamped;
  progress.Done(FormatBytes(static_cast<double>(plan.voxels * 4)) + " in " +
                std::to_string(report.seconds).substr(0, 5) + " s (" +
                std::to_string(static_cast<int>(static_cast<double>(plan.voxels) * 4 / 1e6 /
                                                std::max(1e-9, report.seconds))) +
                " MB/s), store " + FormatBytes(static_cast<double>(report.store_bytes)));
  report.plan = std::move(plan);
  report.manifest = std::move(m);
  return report;
}
}  // namespace

}  // namespace skybrick
