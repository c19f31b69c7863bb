// Private to store/: the only place that knows the store is made of OpenVDB files.
#pragma once

#include <mutex>
#include <openvdb/openvdb.h>

namespace skybrick::detail {

inline void InitVdb() {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
}

}  // namespace skybrick::detail
