// The 2-D and 1-D product routes (value, spectrum, stats, histogram, tiles): parameters in,
// an answer out. The server adds the cube lookup, the ETag and the error replies.
#pragma once

#include <map>
#include <string>
#include <utility>
#include <vector>

#include "skybrick/lod/world.h"
#include "skybrick/store/store.h"

namespace skybrick::detail {

using ParamMap = std::map<std::string, std::string>;

// Bounds on the parameters that scale a PV slice's work (docs/operations.md, "Limits").
constexpr int kMaxPvPathPoints = 256;
constexpr double kMaxPvWidth = 4096;            // level-0 voxels across the path
constexpr double kMaxPvSamples = double(int64_t{1} << 28);  // positions x width x channels

struct Answer {
  std::string body;
  std::string type = "application/json";
  std::vector<std::pair<std::string, std::string>> headers;
};

const std::vector<std::string>& ValueParamNames();
const std::vector<std::string>& SpectrumParamNames();
const std::vector<std::string>& StatsParamNames();
const std::vector<std::string>& HistogramParamNames();
const std::vector<std::string>& TileParamNames();
const std::vector<std::string>& SliceParamNames();
const std::vector<std::string>& MomentParamNames();
const std::vector<std::string>& PvParamNames();

// Errors: InvalidArgument quoting the bad parameter; NotFound for a tile outside its plane.
Result<Answer> ValueAnswer(const Store& s, const WorldCoordinates& w, const ParamMap& p);
Result<Answer> SpectrumAnswer(const Store& s, const WorldCoordinates& w, const ParamMap& p);
Result<Answer> StatsAnswer(const Store& s, const ParamMap& p);
Result<Answer> HistogramAnswer(const Store& s, const ParamMap& p);
Result<Answer> SliceAnswer(const Store& s, const ParamMap& p);
Result<Answer> MomentAnswer(const Store& s, const ParamMap& p);
Result<Answer> PvAnswer(const Store& s, const ParamMap& p);
// axis, index, level, tu, tv come from the path /tiles/{axis}/{index}/{level}/{tu}/{tv}.
Result<Answer> TileAnswer(const Store& s, const std::string& axis, const std::string& index, const std::string& level,
                          const std::string& tu, const std::string& tv, const ParamMap& p);

}  // namespace skybrick::detail
