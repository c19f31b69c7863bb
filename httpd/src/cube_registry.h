// The cubes a server holds: found in its folders, re-scanned while it runs, damaged ones listed
// beside the healthy ones. Requests take a shared_ptr to the Cube they start with, so a store
// replaced on disk meanwhile never mixes into an answer: the old Store lives until its last request.
#pragma once

#include <sys/types.h>

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include "skybrick/wcs/world.h"
#include "skybrick/core/status.h"
#include "skybrick/store/store.h"

namespace skybrick::detail {

// Who a store folder is on disk: its folder and its manifest (a store swapped in by
// `ingest --force` is a new folder; an edited manifest has a new inode, size or time).
struct DiskIdentity {
  dev_t dev = 0;
  ino_t folder = 0, manifest = 0;
  int64_t size = -1, mtime_ns = 0, ctime_ns = 0;
  bool operator==(const DiskIdentity& o) const {
    return dev == o.dev && folder == o.folder && manifest == o.manifest && size == o.size &&
           mtime_ns == o.mtime_ns && ctime_ns == o.ctime_ns;
  }
  bool operator!=(const DiskIdentity& o) const { return !(*this == o); }
};
// Errors: NotFound when the folder or its manifest cannot be stat'ed.
Result<DiskIdentity> IdentityOf(const std::string& store_path);

struct Cube {
  std::string id, path;
  // The store is opened through its folder's file descriptor (/proc/self/fd/N/...), kept open
  // while the Store lives: a store swapped on disk later never mixes into this one's reads (files
  // it has not opened yet are looked up in the folder it was opened from, or are missing).
  std::string open_path;
  std::shared_ptr<const int> folder_fd;
  std::shared_ptr<Store> store;  // null when the store could not be opened
  std::string fingerprint;       // changes when the store does (part of every ETag)
  std::string description;       // GET /api/v1/cubes/{id}, prebuilt
  std::shared_ptr<WorldCoordinates> world;
  DiskIdentity disk;
  bool damaged = false;
  bool damaged_at_open = false;  // retried at every re-scan (cheap: the manifest and file sizes)
  std::string reason;            // why it is damaged, naming the file
};

// Builds a healthy Cube from a store folder (opens the store at `open_path`, describes it as cube
// `id`), or says why it cannot.
using CubeOpener =
    std::function<Result<std::shared_ptr<Cube>>(const std::string& open_path, const std::string& id)>;

// `message` with the folder's pinned path (open_path) shown as the store's path.
std::string ShowPath(const Cube& cube, std::string message);
// `message` for HTTP clients: the store's path on this machine shown as its folder's name only
// (the server's layout is not theirs to know; the log has the whole path).
std::string ClientText(const Cube& cube, std::string message);

// No path inside the store (the folder itself, its manifest, any link anywhere in its tree: level
// folders, shard folders, shard files) may resolve outside `root` (a served folder, or the store
// itself when it was named directly). Walks the tree without following links. Errors:
// InvalidArgument naming the first entry that leads outside.
Status CheckContained(const std::string& store_path, const std::string& root);

struct RescanCounts {
  int added = 0, removed = 0, replaced = 0, damaged = 0;
};

class CubeRegistry {
 public:
  // `log` gets one line per event (a damaged store, a store skipped, added, removed, replaced).
  CubeRegistry(std::vector<std::string> paths, CubeOpener open,
               std::function<void(const std::string&)> log);

  // The first scan. Errors: NotFound for a path that is neither a store nor a folder,
  // InvalidArgument for two stores with one id. Damaged stores are no error: they are listed.
  Status Start();
  // Looks again: new stores are added, vanished ones removed, changed ones (DiskIdentity) re-opened;
  // stores damaged at open are retried; `retry_damaged` (SIGHUP) retries every damaged store.
  // Never fails (a path that went away serves nothing until it is back). Thread-safe; one at a time.
  RescanCounts Rescan(bool retry_damaged);

  // The cube now served under `id`, or null. Thread-safe, cheap (a map lookup under a mutex).
  std::shared_ptr<const Cube> Find(const std::string& id) const;
  std::vector<std::shared_ptr<const Cube>> List() const;  // by id
  size_t size() const;

  // A read of `cube` failed with DataLoss (`reason`). When the store on disk is still the one
  // `cube` was opened from, the cube is marked damaged (if it still is the one served) and true is
  // returned; when it changed (replaced meanwhile) it is re-scanned instead and false is returned.
  bool ReportDataLoss(const std::shared_ptr<const Cube>& cube, const std::string& reason);

 private:
  struct Candidate {
    std::string path, root;
  };
  Status Candidates(std::map<std::string, Candidate>* out, bool strict);
  std::shared_ptr<Cube> Load(const Candidate& c, const std::string& id);
  void Say(const std::string& what, const std::string& key);

  std::vector<std::string> paths_;
  CubeOpener open_;
  std::function<void(const std::string&)> log_;
  mutable std::mutex mu_;  // guards cubes_
  std::map<std::string, std::shared_ptr<const Cube>> cubes_;
  std::mutex scan_mu_;     // one scan at a time; guards said_
  std::map<std::string, std::string> said_;  // key -> last line logged (no repeats every re-scan)
};

}  // namespace skybrick::detail
