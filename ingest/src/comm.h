// Private to ingest/: the ranks of a parallel ingest. Under `mpirun`/`srun` (the launcher's environment
// names a world size) this is MPI_COMM_WORLD; otherwise one rank and no MPI call at all, so a serial
// run never initialises MPI and needs no launcher.
//
// Every collective here is called by every rank in the same order; the driver meets at an agreement
// point (AllOk) after each phase, so a rank that fails returns its error and the others learn of it
// there instead of waiting forever. A rank that dies is the launcher's business: Open MPI ends the
// whole job when one process exits abnormally.
#pragma once

#include <cstdint>
#include <cstring>
#include <string>
#include <type_traits>
#include <vector>

namespace skybrick::detail {

class Comm {
 public:
  // The process's communicator: initialised on first use (MPI_Init_thread, FUNNELED) when launched by
  // an MPI launcher and built with MPI; one rank otherwise. Not thread-safe: the main thread only.
  static Comm& World();
  // Calls MPI_Finalize when MPI was initialised. Safe to call more than once or without MPI.
  static void Finalize();

  // Launched by an MPI launcher with several ranks, but built without MPI: every process would think
  // it is alone and write the same store. Ingest refuses to start.
  bool launched_without_mpi() const { return launched_without_mpi_; }
  int rank() const { return rank_; }
  int size() const { return size_; }
  bool parallel() const { return size_ > 1; }

  // True when `ok` is true on every rank.
  bool AllOk(bool ok);
  // Element-wise sums and extremes across ranks, in place, on every rank.
  void SumInt64(std::vector<int64_t>* v);
  void MinDouble(double* v);
  void MaxDouble(double* v);
  // Rank 0's `s` on every rank.
  void Broadcast(std::string* s);
  // Rank 0's `*v` on every rank, for a plain struct (every rank runs the same binary, so its bytes
  // mean the same on each).
  template <typename T>
  void BroadcastStruct(T* v) {
    static_assert(std::is_trivially_copyable_v<T>, "BroadcastStruct copies bytes");
    std::string bytes(reinterpret_cast<const char*>(v), sizeof(T));
    Broadcast(&bytes);
    std::memcpy(static_cast<void*>(v), bytes.data(), sizeof(T));
  }
  // Every rank's `mine`, in rank order, on rank 0 (empty elsewhere).
  std::vector<std::string> Gather(const std::string& mine);

 private:
  Comm() = default;
  int rank_ = 0, size_ = 1;
  bool mpi_ = false;
  bool launched_without_mpi_ = false;
};

// Whether the environment says this process was started by an MPI launcher with more than zero ranks
// (Open MPI's OMPI_COMM_WORLD_SIZE, PMIx's PMIX_RANK, Slurm's PMI_SIZE).
bool LaunchedByMpi();

}  // namespace skybrick::detail
