#include "skybrick/store/writer.h"

#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "skybrick/core/checksum.h"
#include "vdb_codec.h"

namespace skybrick {

namespace fs = std::filesystem;

namespace {

// OpenVDB stamps every file with a random UUID (header bytes 21..56: magic 8, file version 4, library
// version 8, has-offsets 1, then 36 characters). We replace it with one derived from the rest of the
// file and the shard's place, so an ingest is reproducible: two runs, serial or over MPI ranks, write
// byte-identical shards. OpenVDB only compares UUIDs to tell files apart, which this keeps.
void ReplaceUuidWithContentHash(char* data, size_t size, int level, Index3 shard) {
  constexpr size_t kAt = 21, kLen = 36;
  if (size < kAt + kLen || data[kAt + 8] != '-' || data[kAt + 13] != '-' || data[kAt + 18] != '-' ||
      data[kAt + 23] != '-')
    return;  // not the layout we know: keep OpenVDB's own
  auto mix = [](uint64_t z) {  // splitmix64's finaliser
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  };
  const uint64_t crc = Crc32c(0, data + kAt + kLen, size - kAt - kLen);
  const uint64_t place = (static_cast<uint64_t>(level) << 56) ^ (static_cast<uint64_t>(shard.z) << 36) ^
                         (static_cast<uint64_t>(shard.y) << 18) ^ static_cast<uint64_t>(shard.x);
  uint64_t hi = mix(crc ^ (static_cast<uint64_t>(size) << 32)), lo = mix(hi ^ mix(place));
  hi = (hi & ~0xf000ULL) | 0x8000ULL;                   // version 8: custom
  lo = (lo & ~(3ULL << 62)) | (2ULL << 62);             // RFC 4122 variant
  char text[40];
  std::snprintf(text, sizeof text, "%08x-%04x-%04x-%04x-%012llx", static_cast<unsigned>(hi >> 32),
                static_cast<unsigned>((hi >> 16) & 0xffff), static_cast<unsigned>(hi & 0xffff),
                static_cast<unsigned>(lo >> 48), static_cast<unsigned long long>(lo & 0xffffffffffffULL));
  std::memcpy(data + kAt, text, kLen);
}

Status WriteWhole(const std::string& path, const char* data, size_t size) {
  int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return IoError("cannot write " + path + ": " + std::strerror(errno));
  size_t done = 0;
  while (done < size) {
    ssize_t n = ::write(fd, data + done, size - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      std::string err = n < 0 ? std::strerror(errno) : "short write";
      ::close(fd);
      return IoError("cannot write " + path + ": " + err);
    }
    done += static_cast<size_t>(n);
  }
  if (::close(fd) != 0) return IoError("cannot write " + path + ": " + std::strerror(errno));
  return Status::Ok();
}

}  // namespace

Result<ShardWriteResult> WriteShard(const std::string& store_dir, int level, Index3 shard,
                                    const LevelGrid& grid,
                                    const std::vector<std::pair<Method, DenseView>>& views,
                                    const std::string& store_uuid) {
  // Encoded first: a blank shard makes no folder.
  ShardWriteResult result;
  const std::string rel = ShardPath(level, shard);
  const fs::path path = fs::path(store_dir) / rel;
  SKYBRICK_ASSIGN_OR_RETURN(const detail::VdbCodec* codec, detail::LoadVdbCodec());
  std::pair<char*, size_t> bytes;
  SKYBRICK_RETURN_IF_ERROR(codec->EncodeShard(level, shard, grid, views, store_uuid, path.string(), &bytes));
  if (bytes.second == 0) return result;
  result.relative_path = rel;
  std::error_code ec;
  fs::create_directories(path.parent_path(), ec);
  if (ec) return IoError("cannot create folder " + path.parent_path().string() + ": " + ec.message());
  char* data = bytes.first;
  ReplaceUuidWithContentHash(data, bytes.second, level, shard);
  const size_t size = bytes.second;
  SKYBRICK_RETURN_IF_ERROR(WriteWhole(path.string(), data, size));
  result.entry.size = static_cast<int64_t>(size);
  result.entry.crc32c = Crc32c(0, data, size);
  return result;
}

Status ScanShardValues(const std::string& file, Method method,
                       const std::function<void(const float*, size_t)>& fn) {
  SKYBRICK_ASSIGN_OR_RETURN(const detail::VdbCodec* codec, detail::LoadVdbCodec());
  return codec->ScanShardValues(file, method, fn);
}

Result<FileEntry> ChecksumFile(const std::string& path) {
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return IoError("cannot read " + path + ": " + std::strerror(errno));
  FileEntry e;
  uint32_t crc = 0;
  std::vector<unsigned char> buf(1 << 20);
  for (;;) {
    ssize_t n = ::read(fd, buf.data(), buf.size());
    if (n < 0) {
      if (errno == EINTR) continue;
      std::string err = std::strerror(errno);
      ::close(fd);
      return IoError("cannot read " + path + ": " + err);
    }
    if (n == 0) break;
    crc = Crc32c(crc, buf.data(), static_cast<size_t>(n));
    e.size += n;
  }
  ::close(fd);
  e.crc32c = crc;
  return e;
}

namespace {

// Who may judge a partial folder abandoned: only a process on the same host and in the same PID
// namespace can tell from its PID whether its writer still runs. The tag names both: the host
// name (letters, digits, '-', '.') and the PID namespace's inode, e.g. "node12.4026531836".
std::string OwnerTag() {
  char host[256] = {0};
  if (::gethostname(host, sizeof host - 1) != 0) host[0] = 0;
  std::string h;
  for (const char* c = host; *c; ++c)
    if (std::isalnum(static_cast<unsigned char>(*c)) || *c == '-' || *c == '.') h += *c;
  if (h.empty()) h = "host";
  struct stat st{};
  const unsigned long long ns = ::stat("/proc/self/ns/pid", &st) == 0 ? static_cast<unsigned long long>(st.st_ino) : 0;
  return h + "." + std::to_string(ns);
}

// ".<name>.<what>-<owner tag>~<pid>"
std::string Hidden(const fs::path& output, const std::string& what, long pid) {
  return (output.parent_path() / ("." + output.filename().string() + "." + what + "-" + OwnerTag() + "~" +
                                  std::to_string(pid)))
      .string();
}

// Whether process `pid` runs. An exited one not yet reaped (a zombie: in a container whose PID 1
// does not reap, a killed MPI rank stays one) answers kill(pid, 0) but holds nothing.
bool ProcessAlive(long pid) {
  if (::kill(static_cast<pid_t>(pid), 0) != 0) return false;
  std::ifstream f("/proc/" + std::to_string(pid) + "/stat");
  std::string line;
  std::getline(f, line);
  const size_t paren = line.rfind(')');  // "pid (comm) S ...": comm may hold spaces and parens
  return !(paren != std::string::npos && paren + 2 < line.size() && line[paren + 2] == 'Z');
}

// Removes ".<name>.partial-<owner>~<pid>" folders left by killed ingests: only those of this
// host and PID namespace whose process is gone. A partial folder of another node of a shared
// filesystem, or of another container, may belong to an ingest that is running: it is left alone
// (its own node's next ingest removes it when it is stale). Folders of the old form
// ".<name>.partial-<pid>" (before session 6) are judged by their PID as before.
void RemoveStalePartials(const fs::path& output) {
  std::error_code ec;
  const std::string prefix = "." + output.filename().string() + ".partial-";
  const std::string mine = OwnerTag();
  for (const auto& e : fs::directory_iterator(output.parent_path(), ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind(prefix, 0) != 0) continue;
    const std::string rest = name.substr(prefix.size());
    const size_t tilde = rest.rfind('~');
    std::string pid_text = rest;
    if (tilde != std::string::npos) {
      if (rest.substr(0, tilde) != mine) continue;  // another host or namespace: not ours to judge
      pid_text = rest.substr(tilde + 1);
    } else if (rest.empty() || rest.find_first_not_of("0123456789") != std::string::npos) {
      continue;  // not a name we write
    }
    long pid = std::strtol(pid_text.c_str(), nullptr, 10);
    if (pid > 0 && ProcessAlive(pid) && pid != ::getpid()) continue;
    fs::remove_all(e.path(), ec);
  }
}

bool IsStore(const fs::path& p) {
  std::error_code ec;
  return fs::is_directory(p, ec) && fs::is_regular_file(p / kManifestName, ec);
}

Status WriteFileSynced(const std::string& path, const std::string& text) {
  int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return IoError("cannot write " + path + ": " + std::strerror(errno));
  size_t done = 0;
  while (done < text.size()) {
    ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      std::string err = std::strerror(errno);
      ::close(fd);
      return IoError("cannot write " + path + ": " + err);
    }
    done += static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0)
    return IoError("cannot write " + path + ": " + std::strerror(errno));
  return Status::Ok();
}

void SyncDir(const std::string& dir) {
  int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

}  // namespace

Result<std::unique_ptr<StoreBuilder>> StoreBuilder::Create(const std::string& output_text,
                                                          bool force) {
  std::string trimmed = output_text;
  while (trimmed.size() > 1 && trimmed.back() == '/') trimmed.pop_back();
  if (trimmed.empty()) return InvalidArgument("output path is empty");
  fs::path output = fs::absolute(trimmed).lexically_normal();
  std::error_code ec;
  if (!fs::is_directory(output.parent_path(), ec))
    return IoError("folder " + output.parent_path().string() + " does not exist");
  if (fs::exists(fs::symlink_status(output, ec))) {
    if (!IsStore(output))
      return InvalidArgument(output.string() +
                             " exists and is not a skybrick store; refusing to replace it");
    if (!force) return AlreadyExists("store " + output.string() + " exists; use --force to replace it");
  }
  RemoveStalePartials(output);
  std::string partial = Hidden(output, "partial", ::getpid());
  fs::remove_all(partial, ec);
  if (!fs::create_directory(partial, ec))
    return IoError("cannot create " + partial + ": " + (ec ? ec.message() : "exists"));
  return std::unique_ptr<StoreBuilder>(new StoreBuilder(output.string(), partial, force, NewStoreUuid()));
}

StoreBuilder::~StoreBuilder() {
  if (!committed_) {
    std::error_code ec;
    fs::remove_all(partial_, ec);
  }
}

std::string NewStoreUuid() {
  unsigned char b[16] = {0};
  bool ok = false;
  if (FILE* f = std::fopen("/dev/urandom", "rb")) {
    ok = std::fread(b, 1, sizeof b, f) == sizeof b;
    std::fclose(f);
  }
  if (!ok) {  // no /dev/urandom: time, pid and address bits (uniqueness, not secrecy, is the point)
    uint64_t t = static_cast<uint64_t>(std::chrono::steady_clock::now().time_since_epoch().count()) ^
                 (static_cast<uint64_t>(::getpid()) << 32) ^ reinterpret_cast<uintptr_t>(&b);
    for (int i = 0; i < 16; ++i, t = t * 6364136223846793005ull + 1442695040888963407ull)
      b[i] = static_cast<unsigned char>(t >> 56);
  }
  b[6] = static_cast<unsigned char>((b[6] & 0x0f) | 0x40);
  b[8] = static_cast<unsigned char>((b[8] & 0x3f) | 0x80);
  char out[40];
  std::snprintf(out, sizeof out,
                "%02x%02x%02x%02x-%02x%02x-%02x%02x-%02x%02x-%02x%02x%02x%02x%02x%02x", b[0], b[1],
                b[2], b[3], b[4], b[5], b[6], b[7], b[8], b[9], b[10], b[11], b[12], b[13], b[14], b[15]);
  return out;
}

Status StoreBuilder::Commit(const Manifest& manifest_in) {
  Manifest manifest = manifest_in;
  if (manifest.store_uuid.empty()) manifest.store_uuid = uuid_;
  // Every file the manifest lists is in the partial folder, with its size: a store is never
  // committed with files missing (removed from under the ingest by another process, say).
  {
    std::error_code ec;
    if (!fs::is_directory(partial_, ec))
      return IoError("the partial store " + partial_ + " is gone (removed by another process?); nothing committed");
    for (const auto& [rel, entry] : manifest.files) {
      const auto size = fs::file_size(fs::path(partial_) / rel, ec);
      if (ec) return IoError("store file " + rel + " is missing from " + partial_ +
                             " (removed by another process?); nothing committed");
      if (static_cast<int64_t>(size) != entry.size)
        return IoError("store file " + rel + " in " + partial_ + " has " + std::to_string(size) +
                       " bytes, the manifest says " + std::to_string(entry.size) + "; nothing committed");
    }
  }
  const std::string tmp = partial_ + "/" + kManifestName + ".tmp";
  SKYBRICK_RETURN_IF_ERROR(WriteFileSynced(tmp, ManifestToJson(manifest)));
  if (::rename(tmp.c_str(), (partial_ + "/" + kManifestName).c_str()) != 0)
    return IoError("cannot write the manifest in " + partial_ + ": " + std::strerror(errno));
  SyncDir(partial_);
  std::error_code ec;
  if (fs::exists(fs::symlink_status(output_, ec))) {
    if (!force_) return AlreadyExists("store " + output_ + " appeared while ingesting; not replaced");
    // Swap atomically: at every instant OUTPUT is either the old store or the new one.
    if (::renameat2(AT_FDCWD, partial_.c_str(), AT_FDCWD, output_.c_str(), RENAME_EXCHANGE) != 0)
      return IoError("cannot replace " + output_ + ": " + std::strerror(errno));
    committed_ = true;
    fs::remove_all(partial_, ec);  // now the old store
  } else {
    if (::rename(partial_.c_str(), output_.c_str()) != 0)
      return IoError("cannot create " + output_ + ": " + std::strerror(errno));
    committed_ = true;
  }
  SyncDir(fs::path(output_).parent_path().string());
  return Status::Ok();
}

}  // namespace skybrick
