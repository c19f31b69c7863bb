#include "scratch.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "skybrick/ingest/plan.h"

namespace skybrick::detail {

namespace {
struct Record {
  float max;
  float pad;
  int64_t count;
  double sum;
};
static_assert(sizeof(Record) == kAccRecordBytes, "scratch record layout");
}  // namespace

Result<std::unique_ptr<AccScratch>> AccScratch::Create(const std::string& path, Index3 dims) {
  int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0) return IoError("cannot create scratch file " + path + ": " + std::strerror(errno));
  if (::ftruncate(fd, dims.Volume() * kAccRecordBytes) != 0) {
    std::string err = std::strerror(errno);
    ::close(fd);
    ::unlink(path.c_str());
    return IoError("cannot size scratch file " + path + ": " + err);
  }
  return std::unique_ptr<AccScratch>(new AccScratch(path, fd, dims, true));
}

Result<std::unique_ptr<AccScratch>> AccScratch::Open(const std::string& path, Index3 dims) {
  int fd = ::open(path.c_str(), O_RDWR | O_CLOEXEC);
  if (fd < 0) return IoError("cannot open scratch file " + path + ": " + std::strerror(errno));
  struct stat st;
  if (::fstat(fd, &st) != 0 || st.st_size != dims.Volume() * kAccRecordBytes) {
    ::close(fd);
    return IoError("scratch file " + path + " does not have the size of a " + dims.ToString() + " cube");
  }
  return std::unique_ptr<AccScratch>(new AccScratch(path, fd, dims, false));
}

AccScratch::~AccScratch() {
  ::close(fd_);
  if (owner_) ::unlink(path_.c_str());
}

Status AccScratch::WritePlane(int64_t z, Index3 origin, const AccPlane& p) {
  row_.resize(static_cast<size_t>(p.nx) * sizeof(Record));
  auto* rec = reinterpret_cast<Record*>(row_.data());
  for (int64_t y = 0; y < p.ny; ++y) {
    for (int64_t x = 0; x < p.nx; ++x) {
      const size_t i = static_cast<size_t>(y * p.nx + x);
      rec[x] = Record{p.max[i], 0.f, p.count[i], p.sum[i]};
    }
    const int64_t off = ((z * dims_.y + origin.y + y) * dims_.x + origin.x) * kAccRecordBytes;
    const size_t len = row_.size();
    if (::pwrite(fd_, row_.data(), len, off) != static_cast<ssize_t>(len))
      return IoError("cannot write scratch file " + path_ + ": " + std::strerror(errno));
  }
  return Status::Ok();
}

Status AccScratch::ReadPlane(int64_t z, const Box3& box, AccPlane* out) {
  const Index3 lo = box.inclusive_min(), sh = box.shape();
  out->Resize(sh.x, sh.y);
  row_.resize(static_cast<size_t>(sh.x) * sizeof(Record));
  const auto* rec = reinterpret_cast<const Record*>(row_.data());
  for (int64_t y = 0; y < sh.y; ++y) {
    const int64_t off = ((z * dims_.y + lo.y + y) * dims_.x + lo.x) * kAccRecordBytes;
    const size_t len = row_.size();
    if (::pread(fd_, row_.data(), len, off) != static_cast<ssize_t>(len))
      return IoError("cannot read scratch file " + path_ + ": " + std::strerror(errno));
    for (int64_t x = 0; x < sh.x; ++x) {
      const size_t i = static_cast<size_t>(y * sh.x + x);
      out->max[i] = rec[x].max;
      out->count[i] = rec[x].count;
      out->sum[i] = rec[x].sum;
    }
  }
  return Status::Ok();
}

}  // namespace skybrick::detail
