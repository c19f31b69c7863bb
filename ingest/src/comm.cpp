#include "comm.h"

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <thread>

#ifdef SKYBRICK_HAVE_MPI
#include <mpi.h>
#endif

namespace skybrick::detail {

bool LaunchedByMpi() {
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_SIZE"}) {
    const char* v = std::getenv(name);
    if (v != nullptr && *v != '\0') return true;
  }
  return false;
}

namespace {
bool finalized = false;
}  // namespace

Comm& Comm::World() {
  static Comm* world = [] {
    auto* c = new Comm();
#ifdef SKYBRICK_HAVE_MPI
    if (LaunchedByMpi()) {
      int provided = 0;
      MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
      // Errors end the job (the default handler), which is what a rank that cannot talk should do.
      MPI_Comm_rank(MPI_COMM_WORLD, &c->rank_);
      MPI_Comm_size(MPI_COMM_WORLD, &c->size_);
      c->mpi_ = true;
    }
#else
    const char* n = std::getenv("OMPI_COMM_WORLD_SIZE");
    if (n == nullptr) n = std::getenv("PMI_SIZE");
    c->launched_without_mpi_ = n != nullptr && std::atoi(n) > 1;
#endif
    return c;
  }();
  return *world;
}

void Comm::Finalize() {
#ifdef SKYBRICK_HAVE_MPI
  int initialized = 0;
  MPI_Initialized(&initialized);
  if (initialized && !finalized) {
    finalized = true;
    MPI_Finalize();
  }
#endif
}

bool Comm::AllOk(bool ok) {
#ifdef SKYBRICK_HAVE_MPI
  if (mpi_) {
    // Non-blocking, polled with a 1 ms sleep: a rank waiting here for a slower one (or for rank 0
    // building the top levels) gives its core away instead of spinning in the MPI progress loop,
    // which on an oversubscribed node would slow the rank it is waiting for.
    int mine = ok ? 1 : 0, all = 0, done = 0;
    MPI_Request request;
    MPI_Iallreduce(&mine, &all, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD, &request);
    while (MPI_Test(&request, &done, MPI_STATUS_IGNORE) == MPI_SUCCESS && !done)
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    return all == 1;
  }
#endif
  return ok;
}

void Comm::SumInt64(std::vector<int64_t>* v) {
#ifdef SKYBRICK_HAVE_MPI
  if (mpi_ && !v->empty())
    MPI_Allreduce(MPI_IN_PLACE, v->data(), static_cast<int>(v->size()), MPI_INT64_T, MPI_SUM,
                  MPI_COMM_WORLD);
#else
  (void)v;
#endif
}

void Comm::MinDouble(double* v) {
#ifdef SKYBRICK_HAVE_MPI
  if (mpi_) MPI_Allreduce(MPI_IN_PLACE, v, 1, MPI_DOUBLE, MPI_MIN, MPI_COMM_WORLD);
#else
  (void)v;
#endif
}

void Comm::MaxDouble(double* v) {
#ifdef SKYBRICK_HAVE_MPI
  if (mpi_) MPI_Allreduce(MPI_IN_PLACE, v, 1, MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD);
#else
  (void)v;
#endif
}

void Comm::Broadcast(std::string* s) {
#ifdef SKYBRICK_HAVE_MPI
  if (mpi_) {
    int64_t n = static_cast<int64_t>(s->size());
    MPI_Bcast(&n, 1, MPI_INT64_T, 0, MPI_COMM_WORLD);
    s->resize(static_cast<size_t>(n));
    if (n > 0) MPI_Bcast(s->data(), static_cast<int>(n), MPI_CHAR, 0, MPI_COMM_WORLD);
  }
#else
  (void)s;
#endif
}

std::vector<std::string> Comm::Gather(const std::string& mine) {
#ifdef SKYBRICK_HAVE_MPI
  if (mpi_) {
    // Sizes first, then the bytes; each part must stay under 2 GiB (an int count): a rank's file list
    // is ~60 bytes a shard.
    int n = static_cast<int>(mine.size());
    std::vector<int> sizes(static_cast<size_t>(size_)), offsets(static_cast<size_t>(size_), 0);
    MPI_Gather(&n, 1, MPI_INT, sizes.data(), 1, MPI_INT, 0, MPI_COMM_WORLD);
    std::string all;
    if (rank_ == 0) {
      int64_t total = 0;
      for (int r = 0; r < size_; ++r) {
        offsets[static_cast<size_t>(r)] = static_cast<int>(total);
        total += sizes[static_cast<size_t>(r)];
      }
      all.resize(static_cast<size_t>(total));
    }
    MPI_Gatherv(mine.data(), n, MPI_CHAR, all.data(), sizes.data(), offsets.data(), MPI_CHAR, 0,
                MPI_COMM_WORLD);
    std::vector<std::string> out;
    if (rank_ == 0)
      for (int r = 0; r < size_; ++r)
        out.push_back(all.substr(static_cast<size_t>(offsets[static_cast<size_t>(r)]),
                                 static_cast<size_t>(sizes[static_cast<size_t>(r)])));
    return out;
  }
#endif
  return {mine};
}

}  // namespace skybrick::detail
