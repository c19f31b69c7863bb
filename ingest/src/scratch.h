// Private to ingest/: a scratch cube of exact accumulators, the hand-over between ingest stages.
// Record layout (kAccRecordBytes = 24, native byte order): float max, 4 bytes padding, int64 count,
// double sum. The file lives in the partial store folder and is removed when done.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "skybrick/lod/reduce.h"
#include "skybrick/store/box.h"
#include "skybrick/core/status.h"

namespace skybrick::detail {

class AccScratch {
 public:
  // Creates (and on destruction removes) the file, sized for dims.
  static Result<std::unique_ptr<AccScratch>> Create(const std::string& path, Index3 dims);
  // Opens a file another rank created, for writing its own planes; destruction only closes it.
  static Result<std::unique_ptr<AccScratch>> Open(const std::string& path, Index3 dims);
  ~AccScratch();
  const Index3& dims() const { return dims_; }
  // Writes a plane of accumulators covering x-y from `origin` at plane z.
  Status WritePlane(int64_t z, Index3 origin, const AccPlane& plane);
  // Reads the x-y extent of `box` at plane z.
  Status ReadPlane(int64_t z, const Box3& box, AccPlane* out);

 private:
  AccScratch(std::string path, int fd, Index3 dims, bool owner)
      : path_(std::move(path)), fd_(fd), dims_(dims), owner_(owner) {}
  std::string path_;
  int fd_;
  Index3 dims_;
  bool owner_;
  std::vector<unsigned char> row_;
};

}  // namespace skybrick::detail
