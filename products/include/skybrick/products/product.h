// The products as requests: each kind is a ProductSpec (its parameter table and a run function) in
// its own file under products/src, registered in products/src/registry.cpp. Most also expose a
// Parse<Kind>Request that turns a parameter map into a checked request and an Execute<Kind> that
// reads the store and encodes the answer (JSON, CSV, FITS, PNG, npy, f32, zfp). HTTP
// (`GET /api/v1/cubes/{id}/<kind>`) and the CLI (`skybrick <kind> STORE --name value`) both reach
// them through api/'s endpoint table, so their bytes are the same; the OpenAPI document is
// generated from the same tables.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "skybrick/wcs/world.h"
#include "skybrick/products/products.h"
#include "skybrick/products/spectral.h"
#include "skybrick/core/cancel.h"
#include "skybrick/store/store.h"

namespace skybrick {

using ParamMap = std::map<std::string, std::string>;

// A product's bytes, their media type and the X-Skybrick-* headers that describe them.
struct Answer {
  std::string body;
  std::string type = "application/json";
  std::vector<std::pair<std::string, std::string>> headers;
};

// One parameter of a product: its name (query key and --name), JSON-schema type ("integer",
// "number", "string", "boolean": a boolean is a flag on the command line) and a sentence.
struct ParamSpec {
  const char* name;
  const char* type;
  const char* description;
};

// What a product reads: the cube's store and its own WCS (built once per cube), and the request's
// cancel token (may be null), checked once per chunk by the products that read many.
struct ProductContext {
  const Store& store;
  const WorldCoordinates& world;
  const CancelToken* cancel = nullptr;
};

// A product: one file in products/src (its spec, parse, read and encode together) and one line in
// products/src/registry.cpp. The HTTP route (GET /api/v1/cubes/{id}/<name>[/{path params}...]), the
// CLI command (`skybrick <name> STORE --param value`), its --help and the OpenAPI entry are all made
// from this declaration (api/), so they cannot drift.
struct ProductSpec {
  const char* name;     // the route's and the command's name
  const char* summary;  // one line
  const char* output;   // what comes back
  const char* example;  // the command line's example, after `skybrick <name> cube.skyb`
  std::vector<ParamSpec> params;       // query parameters (and --options)
  std::vector<ParamSpec> path_params;  // the route's path segments after its name, in order (tiles)
  // Parses `p` (query and path parameters by name) against the cube, reads and encodes. Errors:
  // InvalidArgument quoting the bad parameter; others as the store's reads (DataLoss names a file).
  Result<Answer> (*run)(const ProductContext& ctx, const ParamMap& p);
};
// Every product, in the order of products/src/registry.cpp. Never fails; the same objects for the
// life of the process.
const std::vector<const ProductSpec*>& Products();
// The product named `name`, or null.
const ProductSpec* FindProduct(const std::string& name);
// The names of a spec's parameters (what a request may carry).
std::vector<std::string> ParamNames(const std::vector<ParamSpec>& params);

// The one level check: `level` (default 0) is an integer naming an existing level.
// Errors: InvalidArgument "level N does not exist (levels 0..K)".
Result<int> ParseLevel(const ParamMap& p, const Manifest& m);

// ---- Requests: parsed and checked against the cube, nothing read yet ----------------------------
struct ValueQuery {
  int64_t x = 0, y = 0, z = 0;
  int level = 0;
  Method method = Method::kMean;
  SpectralOptions spectral;
};
struct SpectrumQuery {
  SpectrumRequest read;
  double cx = 0, cy = 0;  // the footprint's centre (level-0 continuous), where world coordinates are taken
  std::string format = "json";  // json or csv
  SpectralOptions spectral;
};
struct StatsQuery {
  Box3 box;
  int level = 0;
  Method method = Method::kMean;
};
struct HistogramQuery {
  bool whole_cube = false;  // no region asked: the manifest's exact histogram, no voxel read
  Box3 box;
  int level = 0;
  Method method = Method::kMean;
  int bins = 256;
  std::optional<double> lo, hi;
};
struct SliceQuery {
  int axis = 2;
  int64_t index = 0;
  int level = 0;
  Method method = Method::kMean;
  std::optional<Box3> rect;
  std::string format = "png";
  ParamMap colour;  // colormap, stretch, vmin, vmax as given (png), checked
  SpectralOptions spectral;
};
struct MomentQuery {
  MomentRequest read;
  std::string format = "fits";
  ParamMap colour;  // colormap, stretch, vmin, vmax as given (png), checked
  SpectralOptions spectral;
};
// Bounds on the parameters that scale a PV slice's work (docs/operations.md, "Limits"): a path's
// points, its width, and their product with the channels, checked by ParsePvRequest.
constexpr int kMaxPvPathPoints = 256;
constexpr double kMaxPvWidth = 4096;                        // level-0 voxels across the path
constexpr double kMaxPvSamples = double(int64_t{1} << 28);  // positions x width x channels

struct PvQuery {
  PvRequest read;
  std::string format = "fits";
  ParamMap colour;  // colormap, stretch, vmin, vmax as given (png), checked
  SpectralOptions spectral;
};

// Errors: InvalidArgument quoting the bad parameter.
Result<ValueQuery> ParseValueRequest(const Manifest& m, const ParamMap& p);
Result<SpectrumQuery> ParseSpectrumRequest(const Manifest& m, const ParamMap& p);
Result<StatsQuery> ParseStatsRequest(const Manifest& m, const ParamMap& p);
Result<HistogramQuery> ParseHistogramRequest(const Manifest& m, const ParamMap& p);
Result<SliceQuery> ParseSliceRequest(const Manifest& m, const ParamMap& p);
Result<MomentQuery> ParseMomentRequest(const Manifest& m, const ParamMap& p);
Result<PvQuery> ParsePvRequest(const Manifest& m, const ParamMap& p);

// ---- Execution: read the store, encode the answer ------------------------------------------------
// Cost: the bricks of the request's region (bounded chunks). Thread-safe (the Store is).
Result<Answer> ExecuteValue(const Store& s, const WorldCoordinates& w, const ValueQuery& q);
// `cancel` (may be null) is checked once per chunk (a brick layer of channels; per channel for PV):
// a cancelled product stops with ResourceExhausted and the token's reason. A slice is one plane,
// read at once, and a value one voxel: neither takes a token.
Result<Answer> ExecuteSpectrum(const Store& s, const WorldCoordinates& w, const SpectrumQuery& q,
                               const CancelToken* cancel = nullptr);
Result<Answer> ExecuteStats(const Store& s, const StatsQuery& q, const CancelToken* cancel = nullptr);
Result<Answer> ExecuteHistogram(const Store& s, const HistogramQuery& q, const CancelToken* cancel = nullptr);
Result<Answer> ExecuteSlice(const Store& s, const SliceQuery& q);
Result<Answer> ExecuteMoment(const Store& s, const MomentQuery& q, const CancelToken* cancel = nullptr);
Result<Answer> ExecutePv(const Store& s, const PvQuery& q, const CancelToken* cancel = nullptr);

// Parse then execute the product `kind` (a Products() name). Errors: InvalidArgument for a bad
// parameter or an unknown kind, as the product's run.
Result<Answer> RunProduct(const std::string& kind, const Store& s, const WorldCoordinates& w, const ParamMap& p,
                          const CancelToken* cancel = nullptr);

}  // namespace skybrick
