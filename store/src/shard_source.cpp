#include "skybrick/store/shard_source.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <algorithm>
#include <cstring>
#include <filesystem>

namespace skybrick {

namespace {

namespace fs = std::filesystem;

class LocalSource final : public ShardSource {
 public:
  explicit LocalSource(std::string dir) : dir_(std::move(dir)) {}

  Status ReadWhole(const std::string& rel, int64_t expected_size,
                   ByteBuffer* out) const override {
    const std::string full = dir_ + "/" + rel;
    int fd = ::open(full.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) {
      const int e = errno;
      if (e == ENOENT) return NotFound("store file " + rel + " is missing");
      if (e == ELOOP) return DataLoss("store file " + rel + " is a loop of symbolic links");
      return IoError("cannot read store file " + rel + ": " + std::strerror(e));
    }
    struct stat st;
    if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
      ::close(fd);
      return DataLoss("store file " + rel + " is not a regular file");
    }
    // What the manifest promises (never more than the file holds) plus one byte, to see growth.
    const int64_t have = static_cast<int64_t>(st.st_size);
    const int64_t want = (expected_size >= 0 ? std::min(expected_size, have) : have) + 1;
    try {
      out->resize(static_cast<size_t>(want));
    } catch (const std::exception&) {
      ::close(fd);
      return IoError("cannot read store file " + rel + ": " + std::to_string(want) + " bytes do not fit in memory");
    }
    ::posix_fadvise(fd, 0, 0, POSIX_FADV_SEQUENTIAL);
    int64_t done = 0;
    while (done < want) {
      ssize_t n = ::pread(fd, out->data() + done, static_cast<size_t>(want - done), done);
      if (n < 0 && errno == EINTR) continue;
      if (n < 0) {
        const int e = errno;
        ::close(fd);
        return IoError("cannot read store file " + rel + ": " + std::strerror(e));
      }
      if (n == 0) break;
      done += n;
    }
    ::close(fd);
    out->resize(static_cast<size_t>(done));
    return Status::Ok();
  }

  Result<int64_t> Size(const std::string& rel) const override {
    struct stat st;
    if (::stat((dir_ + "/" + rel).c_str(), &st) != 0) {
      if (errno == ENOENT) return NotFound("store file " + rel + " is missing");
      return IoError("cannot stat store file " + rel + ": " + std::strerror(errno));
    }
    if (!S_ISREG(st.st_mode)) return DataLoss("store file " + rel + " is not a regular file");
    return static_cast<int64_t>(st.st_size);
  }

  Result<std::vector<std::string>> List() const override {
    // The store layout is L<level>/z<row>/<shard>: three deep. Links are followed (whether they
    // may lead outside the served folders is the server's rule), but never beyond that depth, so a
    // link loop ends as an unexpected folder instead of a walk without end.
    std::vector<std::string> out;
    Status st = Walk("", 0, &out);
    if (!st.ok()) return st;
    return out;
  }

  const std::string& where() const override { return dir_; }

 private:
  Status Walk(const std::string& rel, int depth, std::vector<std::string>* out) const {
    std::error_code ec;
    const fs::path here = rel.empty() ? fs::path(dir_) : fs::path(dir_) / rel;
    for (fs::directory_iterator it(here, ec), end; it != end; it.increment(ec)) {
      if (ec) break;
      const std::string name = it->path().filename().string();
      const std::string sub = rel.empty() ? name : rel + "/" + name;
      if (fs::is_directory(it->status(ec)) && depth < 2) {  // follows a link to a folder
        SKYBRICK_RETURN_IF_ERROR(Walk(sub, depth + 1, out));
        continue;
      }
      out->push_back(sub);  // a file, or anything else: it must be listed to be fine
    }
    if (ec) return IoError("cannot list " + here.string() + ": " + ec.message());
    return Status::Ok();
  }

  std::string dir_;
};

}  // namespace

std::shared_ptr<ShardSource> LocalShardSource(const std::string& dir) {
  return std::make_shared<LocalSource>(dir);
}

}  // namespace skybrick
