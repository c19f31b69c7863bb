#include "stages.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>

#include <csignal>
#include <cstdlib>
#include <future>

#include "skybrick/lod/pyramid_builder.h"
#include "skybrick/store/writer.h"

namespace skybrick::detail {

namespace {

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

}  // namespace

Status RowWriter::Write(int level, int64_t row, const Box3& region,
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

std::string ScratchPath(const std::string& dir, int level) {
  return dir + "/scratch-L" + std::to_string(level) + ".acc";
}

Status RunStage0(const Stage0Job& job, RowWriter* writer, std::vector<RunningStats>* plane_stats_out,
                 Progress* progress, int64_t* work_done) {
  const IngestPlan& plan = *job.plan;
  const StagePlan& stage0 = plan.stages[0];
  const int64_t z0 = job.z0, z1 = job.z1;
  if (z1 <= z0) return Status::Ok();
  std::vector<RunningStats>& plane_stats = *plane_stats_out;
  auto sink = [&](int level, int64_t row, const Box3& region, const float* mx, const float* mean, int64_t) {
    return writer->Write(level, row, region, {{Method::kMax, mx}, {Method::kMean, mean}});
  };
  SpillSink spill;
  if (job.spill)
    spill = [&](int, int64_t z, Index3 origin, const AccPlane& plane) { return job.spill->WritePlane(z, origin, plane); };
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
        return job.source->ReadBox(b, slab->data());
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
          RunningStats s;
          s.AddBlock(slab.data() + p * plane_voxels, plane_voxels);
          plane_stats[static_cast<size_t>(plan.RowFirstPlane(row) + p - z0)].Merge(s);
        });
        const Box3 region({c0.x, c0.y, plan.RowFirstPlane(row)},
                          {c1.x, c1.y, plan.RowFirstPlane(row) + nplanes});
        Status st0, st1;
        tbb::parallel_invoke([&] { st0 = writer->Write(0, row, region, {{Method::kData, slab.data()}}); },
                             [&] { st1 = pyramid.AddFloatRow(slab.data(), nplanes); });
        SKYBRICK_RETURN_IF_ERROR(st0);
        SKYBRICK_RETURN_IF_ERROR(st1);
        if (row == row0 && cx == 0 && cy == 0) MaybeInjectFault(job.rank, &st0);
        SKYBRICK_RETURN_IF_ERROR(st0);
        if (row + 1 < row1 && stage0.slab_buffers == 1)
          next = std::async(std::launch::deferred, read_row, row + 1, &slabs[0]);
        *work_done += plane_voxels * nplanes * 4;
        progress->Update(*work_done);
      }
      SKYBRICK_RETURN_IF_ERROR(pyramid.Finish());
    }
  }
  return Status::Ok();
}

Status RunLaterStages(const IngestPlan& plan, const std::string& dir, std::unique_ptr<AccScratch> stage0_spill,
                      RowWriter* writer, Progress* progress, int64_t* work_done) {
  auto sink = [&](int level, int64_t row, const Box3& region, const float* mx, const float* mean, int64_t) {
    return writer->Write(level, row, region, {{Method::kMax, mx}, {Method::kMean, mean}});
  };
  std::unique_ptr<AccScratch> in_scratch = std::move(stage0_spill);
  for (size_t si = 1; si < plan.stages.size(); ++si) {
    const StagePlan& stage = plan.stages[si];
    std::unique_ptr<AccScratch> out_scratch;
    if (stage.spill) {
      SKYBRICK_ASSIGN_OR_RETURN(out_scratch, AccScratch::Create(ScratchPath(dir, stage.top_level + 1),
                                                                LevelDims(plan.dims, stage.top_level + 1)));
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
          *work_done += col.shape().x * col.shape().y * kAccRecordBytes;
          progress->Update(*work_done);
        }
        SKYBRICK_RETURN_IF_ERROR(pyramid.Finish());
      }
    }
    in_scratch = std::move(out_scratch);
  }
  return Status::Ok();
}

}  // namespace skybrick::detail
