// The astronomer's 1-D and 2-D products, read from the store: the value at a voxel, spectra,
// region statistics and histograms, and plane tiles. Each reads only the bricks its region
// crosses, in bounded chunks, and sums in double.
#pragma once

#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "skybrick/wcs/world.h"
#include "skybrick/store/box.h"
#include "skybrick/core/cancel.h"
#include "skybrick/store/store.h"

namespace skybrick {

// ---- The channel a binned level stands for -------------------------------------------------
// Level channel k stands for level-0 channels [first, last) = [k 2^L, min((k+1) 2^L, nz)): the
// last block of a channel count that is not a multiple of 2^L is clipped. Its spectral coordinate
// is that of centre() (continuous level-0 z, voxel k's centre at k + 0.5) and its width last - first.
struct ChannelBlock {
  int64_t first = 0, last = 0;
  double centre() const { return 0.5 * static_cast<double>(first + last); }
};
ChannelBlock LevelChannelBlock(const Manifest& m, int level, int64_t k);

// ---- Spectra -------------------------------------------------------------------------------
enum class SpectrumStat { kMean, kSum, kMax };
Result<SpectrumStat> ParseSpectrumStat(const std::string& s);  // mean sum max

// The most channels one spectrum may span (at its level): 2^20, past any telescope's cube (MeerKAT
// and the SKA make tens of thousands); beyond it ReadSpectrum answers OutOfRange (HTTP 413).
constexpr int64_t kMaxSpectrumChannels = int64_t{1} << 20;
// The most voxels one 2-D product (a slice's plane, a moment map, a PV slice) may hold at its
// level: 2^26 (an 8192 x 8192 plane, 256 MiB of floats); beyond it OutOfRange (HTTP 413).
constexpr int64_t kMaxMapVoxels = int64_t{1} << 26;

struct SpectrumRequest {
  // The footprint in x-y, level-0 voxels: a point (x, y), a box, or a circle (centre, radius;
  // voxels whose centres lie within the radius).
  enum class Shape { kPoint, kBox, kCircle } shape = Shape::kPoint;
  int64_t x = 0, y = 0;             // kPoint
  Box3 box;                         // kBox: x and y ranges (z ignored)
  double cx = 0, cy = 0, radius = 0;  // kCircle
  int64_t z0 = 0, z1 = -1;          // channel range [z0, z1), level-0 channels; z1 < 0 = all
  SpectrumStat stat = SpectrumStat::kMean;
  int level = 0;
  Method method = Method::kMean;    // above level 0
  const CancelToken* cancel = nullptr;  // checked once per chunk (a brick layer of channels)
};

struct Spectrum {
  int level = 0;
  std::vector<int64_t> channel;  // level channel index of each value
  std::vector<double> value;     // NaN where the footprint has no finite voxel in that channel
  std::vector<int64_t> count;    // finite voxels that went into each value
  int64_t bricks_read = 0;
};

// Errors: InvalidArgument (footprint outside the cube, empty, bad level) quoting the parameter.
Result<Spectrum> ReadSpectrum(const Store& store, const SpectrumRequest& req);

// ---- Statistics and histograms of a box ----------------------------------------------------
struct BoxStats {
  int level = 0;
  Box3 box;  // level-0 box
  double min = NAN, max = NAN, mean = NAN, std = NAN, sum = NAN;  // NaN when no voxel is finite
  int64_t finite = 0, blank = 0;
  // When BUNIT is Jy/beam and the header has BMAJ, BMIN and CDELT1/2, with S_k the flux density of
  // channel k (sum of its level-0 pixels x pixel area / beam area; at a binned level each mean
  // stands for the level-0 voxels of its clipped block, so method=mean is needed there):
  //   flux_jy       = the mean of S_k over the box's level-0 channels (Jy; a 1-channel box: S)
  //   flux_jy_km_s  = sum_k S_k dv_k, the integrated line flux (Jy km/s), dv_k the channel's
  //                   width in radio velocity (a frequency axis needs a rest frequency), or in
  //                   the axis's own velocity (VOPT, VELO) when it has no rest frequency.
  // Unset with flux_reason saying why.
  std::optional<double> flux_jy, flux_jy_km_s;
  std::string flux_velocity;  // "radio", "optical", "relativistic"
  std::string flux_reason;
  int64_t bricks_read = 0;
};
// `cancel` (may be null; for stats and histograms) is checked once per chunk (a brick layer of
// channels): a cancelled read stops with ResourceExhausted and the token's reason.
Result<BoxStats> ReadBoxStats(const Store& store, const Box3& box, int level, Method method,
                              const CancelToken* cancel = nullptr);

struct BoxHistogram {
  double lo = 0, hi = 0;        // the binned range; values outside it are counted in under/over
  std::vector<int64_t> counts;  // bins of width (hi - lo) / bins; hi falls in the last bin
  int64_t under = 0, over = 0, blank = 0;
  int64_t bricks_read = 0;
};
// Bins in [1, 65536]; lo/hi default to the box's finite min and max.
Result<BoxHistogram> ReadBoxHistogram(const Store& store, const Box3& box, int level, Method method, int bins,
                                      std::optional<double> lo, std::optional<double> hi,
                                      const CancelToken* cancel = nullptr);

// ---- Plane tiles ---------------------------------------------------------------------------
constexpr int kTileSize = 256;
// A tile of the plane perpendicular to `axis` (0 = x, 1 = y, 2 = z) through level-0 index `index`,
// at `level`. The plane's own axes are (u, v) = (x, y) for axis z, (x, z) for axis y, (y, z) for
// axis x; tile (tu, tv) covers level voxels [tu * 256, tu * 256 + 256) x [tv * 256, ...), clipped
// at the plane's edge (edge tiles are smaller). Values row by row, u fastest, v increasing.
struct Tile {
  int width = 0, height = 0;
  std::vector<float> values;
  Box3 box0;  // the level-0 box it covers
  int64_t bricks_read = 0;
};
// Errors: InvalidArgument for a bad axis, level or index; NotFound for a tile outside the plane.
Result<Tile> ReadTile(const Store& store, int axis, int64_t index, int level, Method method, int64_t tu, int64_t tv);
// How many tiles the plane has along u and v at a level.
Index3 TileCount(const Manifest& m, int axis, int level);

// ---- Slices and moment maps ----------------------------------------------------------------
// An axis-aligned plane (or a rectangle of it) at a level: the plane perpendicular to `axis`
// through level-0 index `index`, with (u, v) as for tiles and `rect` a level-0 range u0:u1,v0:v1
// (default the whole plane).
struct Plane {
  int level = 0;
  int axis = 2;
  int width = 0, height = 0;  // u, v
  std::vector<float> values;  // u fastest, v increasing
  Box3 box0;                  // the level-0 box covered
  Index3 start0;              // its first level-0 voxel (for the FITS WCS)
  int64_t bricks_read = 0;
};
Result<Plane> ReadPlane(const Store& store, int axis, int64_t index, int level, Method method,
                        std::optional<Box3> rect_uv);

// Moment maps over level-0 channels [z0, z1) of the x-y box `box` (z range ignored), at `level`,
// of the voxels above `clip` (all finite voxels when unset), with s_k the spectral world coordinate
// of channel k (the channel index when the cube has no spectral WCS) at its clipped block's centre
// and dv_k the world width of that clipped block (LevelChannelBlock):
//   0: sum_k v_k dv_k;   1: sum v_k s_k / sum v_k;   2: sqrt(sum v_k (s_k - M1)^2 / sum v_k).
// Pixels with no voxel kept are NaN; moments 1 and 2 are NaN where sum v_k <= 0, and moment 2
// where negative values make the weighted variance negative.
struct MomentMap {
  int order = 0, level = 0;
  int width = 0, height = 0;
  std::vector<float> values;  // x fastest
  Box3 box0;
  std::string unit;           // of the map: BUNIT x spectral unit (0) or the spectral unit (1, 2)
  std::string spectral_unit;
  int64_t bricks_read = 0;
};
struct MomentRequest {
  int order = 0;  // 0, 1, 2
  Box3 box;       // level-0; only x and y are used (default the whole plane when empty)
  int64_t z0 = 0, z1 = -1;
  std::optional<double> clip;
  int level = 0;
  Method method = Method::kMean;
  // The spectral coordinates s_k (e.g. a WorldCoordinates::Converted one); null = the cube's own.
  const WorldCoordinates* world = nullptr;
  const CancelToken* cancel = nullptr;  // checked once per chunk (a brick layer of channels)
};
Result<MomentMap> ReadMoment(const Store& store, const MomentRequest& req);

// A position-velocity slice along a polyline in the x-y plane. Points are continuous level-0
// coordinates (voxel (i, j) fills [i, i+1) x [j, j+1); its centre is (i + 0.5, j + 0.5)). The path
// is sampled every level voxel (2^level level-0 units) of arc length from the first point; at each
// sample the value per channel is the mean of `round(width / 2^level)` (at least 1) bilinear samples
// spaced one level voxel apart across the path (renormalised over finite neighbours, as in the
// renderer). Samples outside the cube count as blank; a position with no finite sample is NaN.
struct PvRequest {
  std::vector<std::pair<double, double>> path;  // at least 2 points
  double width = 1;                              // level-0 voxels across the path
  int64_t z0 = 0, z1 = -1;
  int level = 0;
  Method method = Method::kMean;
  const CancelToken* cancel = nullptr;  // checked once per channel
};
struct PvSlice {
  int level = 0;
  int width = 0, height = 0;  // positions along the path (u), channels (v)
  std::vector<float> values;  // u fastest
  double step0 = 1;           // level-0 voxels between positions
  int64_t z0 = 0;             // first level-0 channel
  int64_t bricks_read = 0;
};
// Errors: InvalidArgument for a bad path or range; OutOfRange when the path's bounding box is too
// large to read at this level (a coarser level will do).
Result<PvSlice> ReadPv(const Store& store, const PvRequest& req);

}  // namespace skybrick
