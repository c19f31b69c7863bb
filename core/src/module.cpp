#include "skybrick/core/module.h"

#include <dlfcn.h>
#include <unistd.h>

#include <cstdlib>
#include <vector>

namespace skybrick {

namespace {

#if defined(__SANITIZE_ADDRESS__)
#define SKYBRICK_NO_DEEPBIND 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define SKYBRICK_NO_DEEPBIND 1
#endif
#endif

std::string Folder(const std::string& path) {
  const size_t slash = path.rfind('/');
  return slash == std::string::npos ? "." : path.substr(0, slash);
}

std::vector<std::string> Places(const ModuleSpec& spec) {
  std::vector<std::string> places;
  if (const char* env = std::getenv(spec.env); env && *env) places.push_back(env);
  Dl_info info;
  if (dladdr(spec.anchor, &info) && info.dli_fname && info.dli_fname[0] == '/')
    places.push_back(Folder(info.dli_fname) + "/" + spec.file);
  char exe[4096];
  const ssize_t n = ::readlink("/proc/self/exe", exe, sizeof exe - 1);
  if (n > 0) {
    const std::string dir = Folder(std::string(exe, static_cast<size_t>(n)));
    places.push_back(dir + "/" + spec.file);
    places.push_back(dir + "/../lib/skybrick/" + spec.file);
  }
  if (spec.build_path) places.push_back(spec.build_path);
  return places;
}

}  // namespace

Result<void*> LoadModuleEntry(const ModuleSpec& spec) {
  int flags = RTLD_NOW | RTLD_LOCAL;
#ifndef SKYBRICK_NO_DEEPBIND
  if (spec.deep_bind) flags |= RTLD_DEEPBIND;
#endif
  std::string tried;
  for (const std::string& place : Places(spec)) {
    if (::access(place.c_str(), R_OK) != 0) {
      tried += (tried.empty() ? "" : ", ") + place;
      continue;
    }
    void* module = ::dlopen(place.c_str(), flags);
    if (!module) return Internal("cannot load " + place + ": " + ::dlerror());
    void* entry = ::dlsym(module, spec.entry);
    if (!entry) return Internal(place + " has no " + spec.entry);
    return entry;
  }
  return Internal(std::string(spec.what) + " " + spec.file + " is not installed (looked in " + tried + "; set " +
                  spec.env + " to its path)");
}

}  // namespace skybrick
