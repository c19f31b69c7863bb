// The ingest driver: the checks, rank 0's open and plan, the stages (stages.cpp), the statistics
// (statistics.cpp) and the commit, over one or more ranks.
#include "skybrick/ingest/ingest.h"

#include <tbb/global_control.h>

#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <new>
#include <thread>

#include "driver.h"
#include "ranks.h"
#include "skybrick/store/pyramid.h"
#include "skybrick/core/units.h"
#include "skybrick/store/writer.h"
#include "stages.h"
#include "statistics.h"

#ifndef SKYBRICK_VERSION
#define SKYBRICK_VERSION "0.1.0"
#endif

namespace skybrick {

namespace fs = std::filesystem;

namespace {

std::string UtcNow() {
  std::time_t t = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return buf;
}

}  // namespace

int IngestRank() { return detail::Comm::World().rank(); }
int IngestRanks() { return detail::Comm::World().size(); }
void FinalizeIngestRanks() { detail::Comm::Finalize(); }

SourceOptions detail::SourceOptionsOf(const IngestOptions& o, int stokes, const std::string& scratch_dir) {
  SourceOptions so;
  so.path = o.input;
  so.dims = o.dims;
  so.dtype = o.dtype;
  so.big_endian = o.big_endian;
  so.hdu = o.hdu;
  so.stokes = stokes;
  so.memory_limit = o.memory_limit;
  so.scratch_dir = scratch_dir;
  return so;
}

namespace {

using detail::Agree;

// The input as a rank holds it.
struct RankInput {
  std::unique_ptr<StoreBuilder> builder;  // rank 0's: owns the partial folder (removed unless committed)
  std::unique_ptr<VolumeSource> source;   // rank 0's here; the others open theirs once they know dir
  std::string dir;         // the partial folder every rank writes its shards into
  std::string store_uuid;  // written into every shard (issue 14's shard identity): rank 0's
  detail::InputShape shape;
};

// Rank 0 creates the partial folder and opens the input (a .gz FITS decompressed into the folder);
// then every rank knows the folder, the store id and the input's shape. Collective. Errors: rank
// 0's (StoreBuilder::Create's, the format's open's) on every rank.
Status OpenOnRank0(detail::Comm& comm, const IngestOptions& o, const InputFormat& format, SourceOptions* so,
                   RankInput* in) {
  Status st;
  if (comm.rank() == 0) {
    auto b = StoreBuilder::Create(o.output, o.force);
    if (!b.ok()) st = b.status();
    else in->builder = std::move(*b);
    if (st.ok()) {
      so->scratch_dir = in->builder->dir();
      auto opened = format.open(*so);
      if (!opened.ok()) st = opened.status();
      else in->source = std::move(*opened);
    }
    if (st.ok()) {
      const SourceInfo& si = in->source->info();
      in->dir = in->builder->dir();
      in->store_uuid = o.store_uuid.empty() ? in->builder->uuid() : o.store_uuid;
      in->shape.dims = si.dims;
      in->shape.bytes_per_voxel = si.bytes_per_voxel;
      in->shape.reader_bytes = si.reader_bytes;
    }
  }
  SKYBRICK_RETURN_IF_ERROR(Agree(comm, st));
  comm.Broadcast(&in->dir);
  comm.BroadcastStruct(&in->shape);
  comm.Broadcast(&in->store_uuid);
  return Status::Ok();
}

// Rank 0 creates the stage-0 scratch cube (when stage 0 spills); then each other rank with planes to
// read opens the input and that scratch cube in rank 0's folder. Collective. Errors: any rank's, on
// every rank (the others' say it failed elsewhere).
Status OpenOnOtherRanks(detail::Comm& comm, const IngestOptions& o, const InputFormat& format,
                        const IngestPlan& plan, bool busy, SourceOptions* so, RankInput* in,
                        std::unique_ptr<detail::AccScratch>* stage0_scratch) {
  const StagePlan& stage0 = plan.stages[0];
  const Index3 dims = in->shape.dims;
  const std::string scratch0 = stage0.spill ? detail::ScratchPath(in->dir, stage0.top_level + 1) : "";
  Status st;
  if (comm.rank() == 0 && stage0.spill) {
    auto sc = detail::AccScratch::Create(scratch0, LevelDims(dims, stage0.top_level + 1));
    if (!sc.ok()) st = sc.status();
    else *stage0_scratch = std::move(*sc);
  }
  SKYBRICK_RETURN_IF_ERROR(Agree(comm, st));
  if (comm.rank() != 0 && busy) {
    // Every rank writes into rank 0's partial folder: OUTPUT must be on a filesystem they share.
    std::error_code ec;
    if (!fs::is_directory(in->dir, ec))
      st = InvalidArgument("it does not see " + in->dir +
                           ": the output folder must be on a filesystem every rank shares");
    if (st.ok()) {
      so->scratch_dir = in->dir;
      auto opened = format.open(*so);
      if (!opened.ok()) st = opened.status();
      else in->source = std::move(*opened);
    }
    if (st.ok() && in->source->info().dims != dims)
      st = Internal("it sees " + o.input + " as " + in->source->info().dims.ToString() + ", rank 0 as " +
                    dims.ToString());
    if (st.ok() && stage0.spill) {
      auto sc = detail::AccScratch::Open(scratch0, LevelDims(dims, stage0.top_level + 1));
      if (!sc.ok()) st = sc.status();
      else *stage0_scratch = std::move(*sc);
    }
  }
  return Agree(comm, st);
}

// What the ranks wrote and saw, summed or gathered on rank 0.
struct StoreTotals {
  const std::vector<int64_t>& shard_counts;    // per level
  const std::vector<std::string>& file_lists;  // each rank's PackFiles
  int64_t clamped = 0;
  int ranks = 0;  // recorded in the provenance when > 0 (a parallel ingest)
};

// Rank 0's manifest of the store: geometry, statistics, header, files and provenance. Errors:
// SetManifestStats's and UnpackFiles's.
Status FillManifest(const IngestOptions& o, const SourceInfo& info, const IngestPlan& plan,
                    const std::string& store_uuid, const detail::RunningStats& stats,
                    const std::vector<int64_t>& fine, const StoreTotals& totals, Manifest* out) {
  Manifest& m = *out;
  m.dims = plan.dims;
  m.brick = plan.brick;
  m.shard_xy = plan.shard_xy;
  m.source_type = info.type_name;
  m.store_uuid = store_uuid;
  for (int l = 0; l < plan.levels; ++l)
    m.levels.push_back({l, LevelDims(plan.dims, l), totals.shard_counts[static_cast<size_t>(l)]});
  Status st = detail::SetManifestStats(stats, fine, &m);
  m.header_cards = info.header_cards;
  for (int a = 0; a < 3; ++a) m.axes[a] = info.axes[a];
  for (size_t r = 0; r < totals.file_lists.size() && st.ok(); ++r)
    st = detail::UnpackFiles(totals.file_lists[r], &m.files);
  m.provenance["source"] = fs::absolute(o.input).lexically_normal().string();
  m.provenance["source_bytes"] = std::to_string(info.file_bytes);
  m.provenance["source_type"] = info.type_name;
  m.provenance["source_layout"] = info.description;
  m.provenance["command"] = o.command_line;
  m.provenance["skybrick_version"] = SKYBRICK_VERSION;
  m.provenance["created"] = UtcNow();
  m.provenance["clamped_values"] = std::to_string(totals.clamped);
  if (totals.ranks > 0) m.provenance["ranks"] = std::to_string(totals.ranks);
  return st;
}

Result<IngestReport> IngestImpl(const IngestOptions& o_in) {
  if (o_in.stokes == kAllStokes) return InvalidArgument("--stokes all makes several stores: use IngestEachStokes");
  IngestOptions o = o_in;
  SKYBRICK_RETURN_IF_ERROR(detail::ResolveStokesName(&o));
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
  const InputFormat& format = DetectInput(o.input);
  // Rank 0 alone reads an input its format does not read in parallel (a .gz FITS, CASA, HDF5).
  const bool serial_only = format.reads_in_parallel == nullptr || !format.reads_in_parallel(o.input);
  SourceOptions source_options = detail::SourceOptionsOf(o, o.stokes, "");
  // Checks every rank makes alike (they see the same files).
  SKYBRICK_RETURN_IF_ERROR(Agree(comm, CheckSourceOptions(format, source_options)));

  RankInput input;
  SKYBRICK_RETURN_IF_ERROR(OpenOnRank0(comm, o, format, &source_options, &input));
  const detail::InputShape shape = input.shape;
  std::unique_ptr<VolumeSource>& source = input.source;
  const std::string& dir = input.dir;
  const std::string& store_uuid = input.store_uuid;
  const Index3 dims = shape.dims;
  PlanOptions po;
  po.brick = o.brick;
  po.shard_xy = o.shard_xy;
  po.input_bytes_per_voxel = static_cast<int>(shape.bytes_per_voxel);
  // What the reader holds itself (a CASA image's tile cache) is not the plan's to spend.
  po.memory_limit = std::max<int64_t>(1, o.memory_limit - shape.reader_bytes);
  po.threads = nthreads;
  po.force_column = o.force_column;
  po.ranks = serial_only ? 1 : comm.size();
  SKYBRICK_ASSIGN_OR_RETURN(IngestPlan plan, PlanIngest(dims, po));  // alike on every rank
  const std::pair<int64_t, int64_t> planes = rank < plan.ranks ? plan.RankPlanes(rank) : std::pair<int64_t, int64_t>{0, 0};
  const int64_t z0 = planes.first, z1 = planes.second;
  const bool busy = z1 > z0;
  // The per-plane statistics are O(nz): refuse a cube declaring billions of planes in one line.
  SKYBRICK_RETURN_IF_ERROR(detail::CheckPlaneStatsFit(o.input, dims, o.memory_limit));

  std::unique_ptr<detail::AccScratch> stage0_scratch;
  SKYBRICK_RETURN_IF_ERROR(OpenOnOtherRanks(comm, o, format, plan, busy, &source_options, &input, &stage0_scratch));

  detail::RowWriter writer(dir, dims, plan.brick, plan.shard_xy, store_uuid);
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

  // Stage 0 over this rank's slab: level-0 shards, the levels above up to stage0.top_level, and the
  // spilled accumulators of the next level into the shared scratch cube.
  detail::Stage0Job job{&plan, source.get(), z0, z1, rank, stage0_scratch.get()};
  SKYBRICK_RETURN_IF_ERROR(Agree(comm, detail::RunStage0(job, &writer, &plane_stats, &progress, &work_done)));
  if (rank != 0) stage0_scratch.reset();  // closes this rank's handle; rank 0 removes the file later

  // Statistics: rank 0 folds every plane's in z order and hands out the whole cube's.
  const detail::RunningStats stats = detail::FoldPlaneStats(comm, plane_stats);
  std::vector<int64_t> counts{source && busy ? source->clamped() : 0};  // before the histogram pass
  comm.SumInt64(&counts);
  const int64_t clamped = counts[0];

  // The histogram: every rank bins its slab; the counts sum exactly.
  std::vector<int64_t> fine(detail::kFineBins + 1, 0);
  if (stats.n > 0) {
    Status st;
    if (busy)
      st = detail::BinHistogram(source.get(), std::max<int64_t>(plan.slab_bytes / 4, 1 << 20), z0, z1,
                                stats.min, stats.max, &progress, slab_voxels * 4, &fine);
    SKYBRICK_RETURN_IF_ERROR(Agree(comm, st));
    comm.SumInt64(&fine);
  }
  work_done = slab_voxels * 8;

  // The later stages are small (the levels above stage 0's, 1/8 of the voxels per level): rank 0
  // builds them from the scratch cube, as a serial ingest does.
  Status later;
  if (rank == 0) later = detail::RunLaterStages(plan, dir, std::move(stage0_scratch), &writer, &progress, &work_done);
  SKYBRICK_RETURN_IF_ERROR(Agree(comm, later));

  // What every rank wrote, on rank 0.
  std::vector<int64_t> shard_counts(static_cast<size_t>(plan.levels), 0);
  for (int l = 0; l < plan.levels; ++l) shard_counts[static_cast<size_t>(l)] = writer.shards(l);
  comm.SumInt64(&shard_counts);
  std::vector<int64_t> store_bytes{writer.bytes()};
  comm.SumInt64(&store_bytes);
  const std::vector<std::string> file_lists = comm.Gather(detail::PackFiles(writer.files()));

  Manifest m;
  Status commit;
  if (rank == 0) {
    const StoreTotals totals{shard_counts, file_lists, clamped, comm.parallel() ? comm.size() : 0};
    commit = FillManifest(o, source->info(), plan, store_uuid, stats, fine, totals, &m);
  }
  source.reset();  // removes a decompressed .gz scratch copy from the store folder before commit
  if (rank == 0 && commit.ok()) commit = input.builder->Commit(m);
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

// The driver boundary: an allocation failure anywhere below becomes a Status (unwinding runs the
// builder's destructor, which removes the partial folder) instead of escaping as bad_alloc.
Result<IngestReport> Ingest(const IngestOptions& o_in) {
  try {
    return IngestImpl(o_in);
  } catch (const std::bad_alloc&) {
    return ResourceExhausted("ingest of " + o_in.input + " ran out of memory (the cube is too large for this machine)");
  }
}

}  // namespace skybrick
