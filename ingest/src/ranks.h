// Private to ingest/: what the ranks of a parallel ingest tell each other, beyond comm.h's transport.
#pragma once

#include <cstdint>
#include <map>
#include <string>

#include "comm.h"
#include "skybrick/store/box.h"
#include "skybrick/store/manifest.h"
#include "skybrick/core/status.h"

namespace skybrick::detail {

// What rank 0 tells the others once it has opened the input (with the partial folder and the store
// id, which are strings): what every rank plans with. Sent whole (Comm::BroadcastStruct).
struct InputShape {
  Index3 dims;
  int64_t bytes_per_voxel = 4;  // SourceInfo::bytes_per_voxel
  int64_t reader_bytes = 0;     // what the reader holds itself (a CASA image's tile cache)
};

// Meets the other ranks after a phase: OK when every rank's `st` is; else this rank's error, or a
// pointer to the rank that has it. Collective.
Status Agree(Comm& comm, Status st);

// The shard files a rank wrote, as text for Comm::Gather ("path\tsize\tcrc32c\n" each), and back:
// UnpackFiles adds them to *files. Errors: Internal when the text is cut or two ranks wrote one path.
std::string PackFiles(const std::map<std::string, FileEntry>& files);
Status UnpackFiles(const std::string& text, std::map<std::string, FileEntry>* files);

}  // namespace skybrick::detail
