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
    int fd = ::open(full.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
    if (fd < 0) {
      const int e = errno;
      if (e == ENOENT) return NotFound("store file " + rel + " is missing");
      if (e == ELOOP) return DataLoss("store file " + rel + " is a symbolic link");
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
    if (::lstat((dir_ + "/" + rel).c_str(), &st) != 0) {
      if (errno == ENOENT) return NotFound("store file " + rel + " is missing");
      return IoError("cannot stat store file " + rel + ": " + std::strerror(errno));
    }
    if (!S_ISREG(st.st_mode)) return DataLoss("store file " + rel + " is not a regular file");
    return static_cast<int64_t>(st.st_size);
  }

  Result<std::vector<std::string>> List() const override {
    std::vector<std::string> out;
    std::error_code ec;
    fs::recursive_directory_iterator it(dir_, fs::directory_options::none, ec), end;
    if (ec) return IoError("cannot list " + dir_ + ": " + ec.message());
    for (; it != end; it.increment(ec)) {
      if (ec) return IoError("cannot list " + dir_ + ": " + ec.message());
      const auto st = it->symlink_status(ec);
      if (fs::is_directory(st)) continue;  // symlinks to folders are not followed: listed below
      out.push_back(it->path().lexically_relative(dir_).generic_string());  // no link resolved
    }
    return out;
  }

  const std::string& where() const override { return dir_; }

 private:
  std::string dir_;
};

}  // namespace

std::shared_ptr<ShardSource> LocalShardSource(const std::string& dir) {
  return std::make_shared<LocalSource>(dir);
}

}  // namespace skybrick
