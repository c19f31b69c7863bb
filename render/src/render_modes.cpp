// The render modes' table, made from the integrators' own constants (RenderIntegrators).
#include "integrators.h"

namespace skybrick {

namespace {

struct ModeTable {
  std::vector<RenderModeInfo> info;
  std::vector<detail::CostCoefficients> cost;
};

const ModeTable& Table() {
  static const ModeTable table = [] {
    ModeTable t;
    detail::ForEachIntegrator(detail::RenderIntegrators{}, [&](auto tag) {
      using I = typename decltype(tag)::type;
      t.info.push_back({I::kMode, I::kName, I::kDefaultMethod});
      t.cost.push_back(I::kCost);
    });
    return t;
  }();
  return table;
}

size_t ModeIndex(RenderMode mode) {
  const int i = static_cast<int>(mode);
  return i >= 0 && i < kRenderModeCount ? static_cast<size_t>(i) : 0;
}

}  // namespace

const std::vector<RenderModeInfo>& RenderModes() { return Table().info; }

const RenderModeInfo& RenderModeOf(RenderMode mode) { return Table().info[ModeIndex(mode)]; }

Result<RenderMode> ParseRenderMode(const std::string& name) {
  const std::vector<RenderModeInfo>& modes = RenderModes();
  std::string names;
  for (size_t i = 0; i < modes.size(); ++i) {
    if (name == modes[i].name) return modes[i].mode;
    names += (i == 0 ? "" : i + 1 == modes.size() ? " or " : ", ") + std::string(modes[i].name);
  }
  return InvalidArgument("mode '" + name + "' is not " + names);
}

namespace detail {
const CostCoefficients& ModeCost(RenderMode mode) { return Table().cost[ModeIndex(mode)]; }
}  // namespace detail

}  // namespace skybrick
