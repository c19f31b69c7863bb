// The table of input formats (the one place a format is registered), detection, the checks of the
// options against a format, and the OpenSource factory.
#include "skybrick/ingest/input_format.h"

#include <filesystem>

namespace skybrick {

namespace fs = std::filesystem;

// The one registration point: each k<Name>Input is defined in its own file (fits_source.cpp,
// raw_source.cpp; CASA/MIRIAD and HDF5 in radio_loader.cpp, read by the radio sources module), in
// the order messages list them. A new format is one line here; raw, which claims every path, last.
#define SKYBRICK_INPUT_FORMATS(X)              \
  X(Fits)                                      \
  X(Casa)                                      \
  X(Hdf5)                                      \
  /* a new one: a line above this one */       \
  X(Raw)

#define SKYBRICK_DECLARE_INPUT(Name) extern const InputFormat k##Name##Input;
SKYBRICK_INPUT_FORMATS(SKYBRICK_DECLARE_INPUT)
#undef SKYBRICK_DECLARE_INPUT

const std::vector<const InputFormat*>& InputFormats() {
#define SKYBRICK_LIST_INPUT(Name) &k##Name##Input,
  static const std::vector<const InputFormat*> formats = {SKYBRICK_INPUT_FORMATS(SKYBRICK_LIST_INPUT)};
#undef SKYBRICK_LIST_INPUT
  return formats;
}

const InputFormat& DetectInput(const std::string& path) {
  const auto& formats = InputFormats();
  std::error_code ec;
  if (fs::is_directory(path, ec))
    for (const InputFormat* f : formats)
      if (f->is_folder && f->detect(path)) return *f;
  for (const InputFormat* f : formats)
    if (!f->is_folder && f->detect(path)) return *f;
  return *formats.back();
}

std::string FormatNames(bool (*pred)(const InputFormat& format)) {
  std::vector<const char*> names;
  for (const InputFormat* f : InputFormats())
    if (pred(*f)) names.push_back(f->name);
  std::string out;
  for (size_t i = 0; i < names.size(); ++i)
    out += (i == 0 ? "" : i + 1 == names.size() ? " and " : ", ") + std::string(names[i]);
  return out;
}

namespace {

// What the named formats are recognised by, joined by `sep`: ".fits/.fit/.../.h5/.hdf5".
std::string RecognisedBy(bool is_folder, const char* sep) {
  std::string out;
  for (const InputFormat* f : InputFormats()) {
    if (f->is_folder != is_folder || *f->recognised_by == '\0') continue;
    out += (out.empty() ? "" : sep) + std::string(f->recognised_by);
  }
  return out;
}

}  // namespace

Status CheckSourceOptions(const InputFormat& format, const SourceOptions& o) {
  std::error_code ec;
  if (!format.is_folder && !fs::is_regular_file(o.path, ec)) {
    if (fs::is_directory(o.path, ec)) return InvalidArgument(o.path + " is a folder but not " + RecognisedBy(true, " or "));
    if (fs::exists(o.path, ec)) return InvalidArgument(o.path + " is not a regular file");
    return NotFound("input " + o.path + " does not exist");
  }
  if (!format.takes_dims && o.dims)
    return InvalidArgument("--dims is for " + FormatNames([](const InputFormat& f) { return f.takes_dims; }) +
                           " input; " + FormatNames([](const InputFormat& f) { return !f.takes_dims; }) +
                           " images carry their own");
  if (format.takes_dims && !o.dims)
    return InvalidArgument(o.path + " is read as " + format.name + " (not " + RecognisedBy(false, "/") +
                           ") and needs --dims NX,NY,NZ");
  if (!format.takes_hdu && !format.takes_stokes && (o.hdu >= 0 || o.stokes >= 0))
    return InvalidArgument("--hdu and --stokes are for " +
                           FormatNames([](const InputFormat& f) { return f.takes_hdu || f.takes_stokes; }) + " input");
  if (!format.takes_hdu && o.hdu >= 0)
    return InvalidArgument("--hdu is for " + FormatNames([](const InputFormat& f) { return f.takes_hdu; }) + " input");
  if (!format.takes_stokes && o.stokes >= 0)
    return InvalidArgument("--stokes is for " + FormatNames([](const InputFormat& f) { return f.takes_stokes; }) +
                           " input");
  return Status::Ok();
}

Result<std::unique_ptr<VolumeSource>> OpenSource(const SourceOptions& options) {
  return DetectInput(options.path).open(options);
}

}  // namespace skybrick
