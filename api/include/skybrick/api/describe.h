// GET /api/v1/cubes/{id}: a cube's description (dims, levels, stats, robust range, header cards and
// WCS axes) as JSON.
#pragma once

#include <string>

#include "skybrick/store/store.h"

namespace skybrick {

// Cost: the manifest's header and a WCS summary (no voxel read); servers build it once per cube.
// Never fails: a cube without a usable WCS says so in "wcs_message".
std::string DescribeCube(const Store& s, const std::string& id);

}  // namespace skybrick
