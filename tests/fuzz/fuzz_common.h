// Shared by the fuzz targets: split an input into newline-separated fields, and a small manifest.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "skybrick/store/manifest.h"
#include "skybrick/store/pyramid.h"

namespace skybrick::fuzz {

inline std::vector<std::string> Fields(const uint8_t* data, size_t size, size_t max_fields = 32) {
  std::vector<std::string> out(1);
  for (size_t i = 0; i < size; ++i) {
    if (data[i] == '\n') {
      if (out.size() == max_fields) break;
      out.emplace_back();
    } else {
      out.back().push_back(static_cast<char>(data[i]));
    }
  }
  return out;
}

// A manifest of a 300x200x50 cube with its levels and a robust range.
inline Manifest SmallManifest() {
  Manifest m;
  m.dims = {300, 200, 50};
  m.brick = 32;
  m.shard_xy = 256;
  const int n = LevelCount(m.dims, m.brick);
  for (int l = 0; l < n; ++l) {
    LevelInfo li;
    li.level = l;
    li.dims = LevelDims(m.dims, l);
    m.levels.push_back(li);
  }
  m.robust_min = -1;
  m.robust_max = 3;
  m.stats.min = -2;
  m.stats.max = 9;
  return m;
}

}  // namespace skybrick::fuzz
