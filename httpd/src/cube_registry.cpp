#include "cube_registry.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include <algorithm>
#include <filesystem>

namespace skybrick::detail {

namespace fs = std::filesystem;

namespace {

bool IsStoreDir(const fs::path& p) {
  std::error_code ec;
  return fs::is_directory(p, ec) && fs::is_regular_file(p / kManifestName, ec);
}

// Whether `p`, links resolved, lies in `root` (itself included). A path that does not resolve
// (missing, a dangling link) is left to Store::Open, which reports missing files as damage.
bool Inside(const fs::path& p, const fs::path& root, bool* resolved) {
  std::error_code ec;
  const fs::path real = fs::canonical(p, ec);
  *resolved = !ec;
  if (ec) return true;
  const fs::path rel = real.lexically_relative(root);
  return !rel.empty() && *rel.begin() != "..";
}

int64_t Ns(const struct timespec& t) { return int64_t{t.tv_sec} * 1000000000 + t.tv_nsec; }

}  // namespace

Result<DiskIdentity> IdentityOf(const std::string& store_path) {
  struct stat d, m;
  if (::stat(store_path.c_str(), &d) != 0) return NotFound(store_path + " is gone");
  if (::stat((store_path + "/" + kManifestName).c_str(), &m) != 0)
    return NotFound(store_path + " has no " + kManifestName);
  DiskIdentity id;
  id.dev = d.st_dev;
  id.folder = d.st_ino;
  id.manifest = m.st_ino;
  id.size = m.st_size;
  id.mtime_ns = Ns(m.st_mtim);
  id.ctime_ns = Ns(m.st_ctim);
  return id;
}

Status CheckContained(const std::string& store_path, const std::string& root_text) {
  std::error_code ec;
  const fs::path root = fs::weakly_canonical(root_text, ec);
  if (ec) return InvalidArgument(root_text + " cannot be resolved: " + ec.message());
  const fs::path store(store_path);
  auto refuse = [&](const std::string& rel) {
    return InvalidArgument(store_path + ": " + rel + " leads outside " + root_text + "; not served");
  };
  bool resolved = false;
  if (!Inside(store, root, &resolved)) return refuse(".");
  if (!Inside(store / kManifestName, root, &resolved)) return refuse(kManifestName);
  // Every link in the store's tree (level folders, shard folders, shard files), before any of its
  // files is opened. Links are not followed while walking, so one leading out is never entered.
  fs::recursive_directory_iterator it(store, fs::directory_options::none, ec), end;
  for (; !ec && it != end; it.increment(ec)) {
    std::error_code ec2;
    if (it->is_symlink(ec2) && !Inside(it->path(), root, &resolved))
      return refuse(it->path().lexically_relative(store).string());
  }
  return Status::Ok();
}

CubeRegistry::CubeRegistry(std::vector<std::string> paths, CubeOpener open,
                           std::function<void(const std::string&)> log)
    : paths_(std::move(paths)), open_(std::move(open)), log_(std::move(log)) {}

void CubeRegistry::Say(const std::string& what, const std::string& key) {
  if (key.empty()) {
    log_(what);
    return;
  }
  auto it = said_.find(key);
  if (it != said_.end() && it->second == what) return;
  said_[key] = what;
  log_(what);
}

Status CubeRegistry::Candidates(std::map<std::string, Candidate>* out, bool strict) {
  for (const std::string& path : paths_) {
    std::error_code ec;
    std::vector<Candidate> found;
    if (IsStoreDir(path)) {
      found.push_back({path, path});
    } else if (fs::is_directory(path, ec)) {
      const fs::path root = fs::weakly_canonical(path, ec);
      for (const auto& e : fs::directory_iterator(path, ec)) {
        const std::string name = e.path().filename().string();
        if (name.empty() || name[0] == '.') continue;  // partial and hidden folders
        if (!IsStoreDir(e.path())) continue;
        bool resolved = false;
        if (!Inside(e.path(), root, &resolved)) {
          Say("skybrick serve: warning: " + e.path().string() + " leads outside " + path + "; not served",
              e.path().string());
          continue;
        }
        found.push_back({e.path().string(), path});
      }
      std::sort(found.begin(), found.end(),
                [](const Candidate& a, const Candidate& b) { return a.path < b.path; });
    } else {
      if (strict) return NotFound(path + " is neither a store nor a folder");
      Say("skybrick serve: warning: " + path + " is gone; nothing served from it until it is back", path);
      continue;
    }
    for (Candidate& c : found) {
      const std::string id = StoreIdFromPath(c.path);
      auto it = out->find(id);
      if (it != out->end()) {
        if (strict)
          return InvalidArgument("two stores have the id '" + id + "': " + it->second.path + " and " + c.path);
        Say("skybrick serve: warning: " + c.path + " has the id '" + id + "' of " + it->second.path +
                "; not served",
            c.path);
        continue;
      }
      (*out)[id] = std::move(c);
    }
  }
  return Status::Ok();
}

std::string ShowPath(const Cube& cube, std::string message) {
  if (cube.open_path.empty() || cube.open_path == cube.path) return message;
  for (size_t at = message.find(cube.open_path); at != std::string::npos;
       at = message.find(cube.open_path, at + cube.path.size()))
    message.replace(at, cube.open_path.size(), cube.path);
  return message;
}

std::string ClientText(const Cube& cube, std::string message) {
  if (cube.path.empty()) return message;
  const std::string name = fs::path(cube.path).filename().string();
  for (size_t at = message.find(cube.path); at != std::string::npos; at = message.find(cube.path, at + name.size()))
    message.replace(at, cube.path.size(), name);
  return message;
}

std::shared_ptr<Cube> CubeRegistry::Load(const Candidate& c, const std::string& id) {
  auto damaged = [&](DiskIdentity disk, const std::string& reason) {
    auto cube = std::make_shared<Cube>();
    cube->id = id;
    cube->path = c.path;
    cube->disk = disk;
    cube->damaged = cube->damaged_at_open = true;
    cube->reason = reason;
    return cube;
  };
  // The folder is pinned first, and its identity taken through the pin: what is opened is what
  // was identified, and a change after this is seen by the next scan.
  const int fd = ::open(c.path.c_str(), O_PATH | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return damaged({}, c.path + " cannot be opened: " + std::strerror(errno));
  auto folder_fd = std::shared_ptr<const int>(new int(fd), [](const int* p) {
    ::close(*p);
    delete p;
  });
  std::string open_path = "/proc/self/fd/" + std::to_string(fd);
  if (::access((open_path + "/" + kManifestName).c_str(), F_OK) != 0) open_path = c.path;  // no /proc
  Cube shown;
  shown.path = c.path;
  shown.open_path = open_path;
  auto disk = IdentityOf(open_path);
  if (!disk.ok()) return damaged({}, ShowPath(shown, disk.status().message()));
  // Checked through the pin too: the folder that is opened is the folder that is checked.
  Status inside = CheckContained(open_path, c.root);
  if (!inside.ok()) {
    Say("skybrick serve: warning: " + ShowPath(shown, inside.message()), c.path);
    return nullptr;
  }
  auto opened = open_(open_path, id);
  if (!opened.ok()) return damaged(*disk, ShowPath(shown, opened.status().message()));
  std::shared_ptr<Cube> cube = std::move(opened).value();
  cube->open_path = open_path;
  cube->folder_fd = std::move(folder_fd);
  said_.erase(c.path);
  cube->id = id;
  cube->path = c.path;
  cube->disk = *disk;
  return cube;
}

Status CubeRegistry::Start() {
  std::lock_guard<std::mutex> scan(scan_mu_);
  std::map<std::string, Candidate> found;
  SKYBRICK_RETURN_IF_ERROR(Candidates(&found, /*strict=*/true));
  std::map<std::string, std::shared_ptr<const Cube>> cubes;
  for (const auto& [id, c] : found) {
    auto cube = Load(c, id);
    if (!cube) continue;
    if (cube->damaged) Say("skybrick serve: cube '" + id + "' is damaged: " + cube->reason, "");
    cubes[id] = std::move(cube);
  }
  std::lock_guard<std::mutex> lock(mu_);
  cubes_ = std::move(cubes);
  return Status::Ok();
}

RescanCounts CubeRegistry::Rescan(bool retry_damaged) {
  std::lock_guard<std::mutex> scan(scan_mu_);
  RescanCounts n;
  std::map<std::string, Candidate> found;
  (void)Candidates(&found, /*strict=*/false);
  std::map<std::string, std::shared_ptr<const Cube>> now;
  {
    std::lock_guard<std::mutex> lock(mu_);
    now = cubes_;
  }
  std::map<std::string, std::shared_ptr<const Cube>> next;
  for (const auto& [id, c] : found) {
    auto it = now.find(id);
    const std::shared_ptr<const Cube> old = it == now.end() ? nullptr : it->second;
    if (old && old->path == c.path && !old->damaged_at_open && !(retry_damaged && old->damaged)) {
      auto disk = IdentityOf(c.path);
      if (disk.ok() && *disk == old->disk) {
        next[id] = old;
        continue;
      }
    }
    std::shared_ptr<const Cube> cube = Load(c, id);
    if (!cube) {
      if (old) {
        ++n.removed;
        Say("skybrick serve: cube '" + id + "' removed", "");
      }
      continue;
    }
    if (cube->damaged) {
      if (!old || !old->damaged || old->reason != cube->reason) {
        ++n.damaged;
        Say("skybrick serve: cube '" + id + "' is damaged: " + cube->reason, "");
      }
    } else if (!old) {
      ++n.added;
      Say("skybrick serve: cube '" + id + "' added (" + c.path + ")", "");
    } else if (old->damaged || old->fingerprint != cube->fingerprint || old->path != c.path) {
      ++n.replaced;
      Say("skybrick serve: cube '" + id + "' re-opened (" + c.path + ")", "");
    } else {
      // The same manifest under a new identity (touched, or copied in place): keep the open
      // store and its cached bricks, remember the new identity.
      auto same = std::make_shared<Cube>(*old);
      same->disk = cube->disk;
      cube = same;
    }
    next[id] = std::move(cube);
  }
  for (const auto& [id, old] : now)
    if (!found.count(id)) {
      ++n.removed;
      Say("skybrick serve: cube '" + id + "' removed (" + old->path + " is gone)", "");
    }
  std::lock_guard<std::mutex> lock(mu_);
  cubes_ = std::move(next);
  return n;
}

std::shared_ptr<const Cube> CubeRegistry::Find(const std::string& id) const {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = cubes_.find(id);
  return it == cubes_.end() ? nullptr : it->second;
}

std::vector<std::shared_ptr<const Cube>> CubeRegistry::List() const {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<std::shared_ptr<const Cube>> out;
  for (const auto& [id, c] : cubes_) out.push_back(c);
  return out;
}

size_t CubeRegistry::size() const {
  std::lock_guard<std::mutex> lock(mu_);
  return cubes_.size();
}

bool CubeRegistry::ReportDataLoss(const std::shared_ptr<const Cube>& cube, const std::string& reason) {
  // The path as served now, not the pinned folder: has it become another store?
  auto disk = IdentityOf(cube->path);
  if (!disk.ok() || *disk != cube->disk) {
    Rescan(false);
    return false;
  }
  std::lock_guard<std::mutex> lock(mu_);
  auto it = cubes_.find(cube->id);
  if (it == cubes_.end() || it->second != cube || cube->damaged) return true;
  auto marked = std::make_shared<Cube>(*cube);
  marked->damaged = true;
  marked->damaged_at_open = false;
  marked->reason = reason;
  it->second = marked;
  log_("skybrick serve: cube '" + cube->id + "' is damaged: " + reason);
  return true;
}

}  // namespace skybrick::detail
