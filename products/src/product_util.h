// What the product files share: parameter parsing (level, method, box, channel ranges, the spectral
// axis, colour), the plane encoders (PNG, npy, f32), the chunked reader of a box and the checks of
// planes and channel ranges. Internal to products/: a new product's file includes it.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>
#include <nlohmann/json.hpp>

#include "skybrick/lod/encoder.h"
#include "skybrick/wcs/world.h"
#include "skybrick/products/product.h"
#include "skybrick/render/transfer.h"
#include "skybrick/store/box.h"
#include "skybrick/core/cancel.h"
#include "skybrick/store/store.h"

namespace skybrick::products_detail {

using nlohmann::json;

// ---- Parameters -----------------------------------------------------------------------------
// A finite number as JSON, NaN and infinities as null.
json Num(double v);
// The value of parameter k, if given.
std::optional<std::string> Get(const ParamMap& p, const char* k);
// method= (max or mean), `def` when absent.
Result<Method> MethodParam(const ParamMap& p, Method def);
// box= as a non-empty level-0 box inside the cube (default the whole cube).
Result<Box3> BoxParam(const ParamMap& p, const Manifest& m);
// "a:b" (a half-open channel range); errors quote `what`.
Result<std::pair<int64_t, int64_t>> RangeParam(const std::string& text, const std::string& what);
// A position's world coordinates as the value product writes them (null without a valid WCS).
json WorldJson(const WorldCoordinates& w, double x, double y, double z);
// The FITS CTYPE stem of a spectral kind ("" for native).
const char* SpectralCtype(SpectralKind k);
// The cube's WCS with the spectral axis as asked (null: the cube's own will do).
Result<std::unique_ptr<WorldCoordinates>> SpectralWorld(const Manifest& m, const SpectralOptions& o);
// spectral=native|freq|vrad|vopt|wave and restfreq= (Hz), checked against the cube's WCS.
Result<SpectralOptions> SpectralParams(const ParamMap& p, const Manifest& m);

// The spectral parameters' specs (spectral, restfreq), appended to a product's own.
std::vector<ParamSpec> WithSpectral(std::vector<ParamSpec> p);

// ---- Colour (PNG answers) -------------------------------------------------------------------
// The colour parameters' specs (colormap, vmin, vmax, stretch), appended to a product's own.
std::vector<ParamSpec> WithColour(std::vector<ParamSpec> p);
// The colour parameters of p, alone.
ParamMap ColourParams(const ParamMap& p);
// colormap, stretch, vmin, vmax into *tf, with the defaults given; a non-finite default range
// (an all-blank map) becomes 0..1. Errors: InvalidArgument for a bad name or number, or vmax < vmin.
Status ParseColour(const ParamMap& p, double default_vmin, double default_vmax, TransferFunction* tf);
// A plane (u fastest, v increasing) as PNG, north up (rows flipped); blank pixels transparent.
Result<std::string> ColourPng(const std::vector<float>& values, int width, int height, const TransferFunction& tf);

// ---- Plane answers --------------------------------------------------------------------------
// "png, npy, fits or f32": png (a colour image) and the raster formats for `use`.
std::string FormatList(EncoderUse use);
// format= among png and the raster formats for `use` (`def` when absent).
Result<std::string> FormatParam(const ParamMap& p, const char* def, EncoderUse use = kPlaneAnswers);
// The plane (u fastest, w x h) in a raster format of lod/encoder.h, into a's body and type; `fits`
// is the header a FITS answer carries (may be null for the others).
Status EncodePlane(const std::string& format, const std::vector<float>& values, int w, int h, EncoderUse use,
                   const FitsImage* fits, double tolerance, Answer* a);

// ---- Reading --------------------------------------------------------------------------------
Status CheckLevel(const Manifest& m, int level);
// An axis (0..2), a level-0 index on it and a level, all inside the cube.
Status CheckPlane(const Manifest& m, int axis, int64_t index, int level);
// A non-empty level-0 channel range [z0, z1) inside the cube.
Status CheckChannels(Index3 d, int64_t z0, int64_t z1);
// Reads `box` (level voxels) in chunks of whole brick layers in z (and bands of rows when a layer
// is too large: at most 8 Mi voxels a chunk), calling fn(chunk, values) for each. `cancel` (may be
// null) is checked before each chunk: a cancelled read stops with ResourceExhausted and the
// token's reason. The one chunked reader of the products.
Status ForEachChunk(const Store& store, int level, Method method, const Box3& box, ReadStats* stats,
                    const CancelToken* cancel, const std::function<void(const Box3&, const float*)>& fn);
// |v(z1) - v(z0)| in m/s at continuous level-0 z0, z1: radio velocity where the spectral axis
// converts to it (a rest frequency), else the axis itself when it is a velocity. *definition
// names the velocity used ("radio", "optical", "relativistic").
Result<double> VelocityWidth(const WorldCoordinates& wc, double cx, double cy, double z0, double z1,
                             std::string* definition);
std::string Upper(std::string s);

}  // namespace skybrick::products_detail
