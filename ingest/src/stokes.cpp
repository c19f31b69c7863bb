// The Stokes axis: the planes' names, a plane chosen by name, and `--stokes all` (one store per plane).
#include <filesystem>

#include "driver.h"
#include "skybrick/store/manifest.h"

namespace skybrick {

namespace fs = std::filesystem;

namespace {

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

}  // namespace

Result<std::vector<std::string>> ListStokes(const IngestOptions& o) {
  std::error_code ec;
  if (!fs::exists(o.input, ec)) return NotFound("input " + o.input + " does not exist");
  fs::path parent = fs::absolute(o.output, ec).parent_path();
  if (!fs::is_directory(parent, ec)) return NotFound("the folder of " + o.output + " does not exist");
  const InputFormat& format = DetectInput(o.input);
  if (!format.takes_stokes)
    return InvalidArgument("--stokes is for " + FormatNames([](const InputFormat& f) { return f.takes_stokes; }) +
                           " input");
  SKYBRICK_ASSIGN_OR_RETURN(auto source, format.open(detail::SourceOptionsOf(o, 0, parent.string())));
  if (source->info().stokes_names.empty())
    return InvalidArgument(o.input + " has no Stokes axis (CTYPE STOKES); drop --stokes");
  return source->info().stokes_names;
}

std::string StokesOutputPath(const std::string& output, const std::string& name) {
  std::string base = output;
  while (base.size() > 1 && base.back() == '/') base.pop_back();
  const std::string suffix = ".skyb";
  if (base.size() > suffix.size() && Lower(base.substr(base.size() - suffix.size())) == suffix)
    return base.substr(0, base.size() - suffix.size()) + "-" + name + base.substr(base.size() - suffix.size());
  return base + "-" + name;
}

Result<std::vector<IngestReport>> IngestEachStokes(const IngestOptions& o) {
  SKYBRICK_ASSIGN_OR_RETURN(std::vector<std::string> names, ListStokes(o));
  std::vector<std::string> outputs;
  for (size_t i = 0; i < names.size(); ++i) {
    for (size_t j = 0; j < i; ++j)
      if (Lower(names[j]) == Lower(names[i]))
        return InvalidArgument(o.input + ": Stokes planes " + std::to_string(j) + " and " + std::to_string(i) +
                               " are both " + names[i] + "; ingest them one by one with --stokes N");
    outputs.push_back(StokesOutputPath(o.output, names[i]));
    std::error_code ec;
    if (fs::exists(fs::symlink_status(outputs.back(), ec))) {
      if (!o.force) return AlreadyExists("store " + outputs.back() + " exists; use --force to replace it");
      // As Ingest would refuse, but before any plane is written.
      if (!fs::is_regular_file(fs::path(outputs.back()) / kManifestName, ec))
        return AlreadyExists(outputs.back() + " exists and is not a skybrick store; refusing to replace it");
    }
  }
  std::vector<IngestReport> reports;
  for (size_t i = 0; i < names.size(); ++i) {
    IngestOptions one = o;
    one.stokes = static_cast<int>(i);
    one.stokes_name.clear();
    one.output = outputs[i];
    one.command_line = o.command_line;
    auto r = Ingest(one);
    if (!r.ok())
      return Status(r.status().code(), "Stokes " + names[i] + " (plane " + std::to_string(i) + "): " +
                                           r.status().message());
    reports.push_back(std::move(*r));
  }
  return reports;
}

namespace detail {

Status ResolveStokesName(IngestOptions* o) {
  if (o->stokes_name.empty()) return Status::Ok();
  SKYBRICK_ASSIGN_OR_RETURN(std::vector<std::string> names, ListStokes(*o));
  o->stokes = -1;
  for (size_t i = 0; i < names.size() && o->stokes < 0; ++i)
    if (Lower(names[i]) == Lower(o->stokes_name)) o->stokes = static_cast<int>(i);
  if (o->stokes < 0) {
    std::string all;
    for (const auto& n : names) all += (all.empty() ? "" : " ") + n;
    return InvalidArgument("--stokes " + o->stokes_name + ": " + o->input + " has Stokes " + all);
  }
  o->stokes_name.clear();
  return Status::Ok();
}

}  // namespace detail

}  // namespace skybrick
