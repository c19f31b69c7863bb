#include "ranks.h"

#include <cstdlib>

namespace skybrick::detail {

Status Agree(Comm& comm, Status st) {
  if (comm.AllOk(st.ok())) return Status::Ok();
  if (!st.ok()) return st;
  return Internal("ingest failed on another rank (its message is above)");
}

std::string PackFiles(const std::map<std::string, FileEntry>& files) {
  std::string out;
  for (const auto& [path, e] : files)
    out += path + "\t" + std::to_string(e.size) + "\t" + std::to_string(e.crc32c) + "\n";
  return out;
}

Status UnpackFiles(const std::string& text, std::map<std::string, FileEntry>* files) {
  size_t at = 0;
  while (at < text.size()) {
    const size_t t1 = text.find('\t', at), t2 = text.find('\t', t1 + 1), nl = text.find('\n', t2 + 1);
    if (t1 == std::string::npos || t2 == std::string::npos || nl == std::string::npos)
      return Internal("a rank's file list is cut");
    FileEntry e;
    e.size = std::strtoll(text.c_str() + t1 + 1, nullptr, 10);
    e.crc32c = static_cast<uint32_t>(std::strtoul(text.c_str() + t2 + 1, nullptr, 10));
    if (!files->emplace(text.substr(at, t1 - at), e).second)
      return Internal("two ranks wrote " + text.substr(at, t1 - at));
    at = nl + 1;
  }
  return Status::Ok();
}

}  // namespace skybrick::detail
