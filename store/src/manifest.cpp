#include "skybrick/store/manifest.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>

#include "skybrick/core/checksum.h"
#include "skybrick/store/pyramid.h"

namespace skybrick {

using nlohmann::json;

namespace {

json Dims(Index3 d) { return json::array({d.x, d.y, d.z}); }

// JSON has no NaN: a statistic of a cube without finite voxels is null.
json Num(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

std::string Hex32(uint32_t v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "%08x", v);
  return buf;
}

constexpr const char* kSelfChecksum = "manifest_crc32c";

// The checksum covers the canonical (compact, sorted keys) text of every other member, so any
// whitespace or key order in the file is fine, and every value is covered.
uint32_t CanonicalCrc(const json& j) {
  const std::string text = j.dump(-1, ' ', false, json::error_handler_t::replace);
  return Crc32c(0, text.data(), text.size());
}

// Header bytes that are not UTF-8 (Latin-1 from older writers, stray bytes): JSON strings hold
// only UTF-8, so such a card is written as a display string (each bad byte as U+FFFD) in "header"
// and its exact bytes, base64, in "header_raw" under its index (docs/store-format.md).
bool IsUtf8(const std::string& s) {
  size_t i = 0;
  const size_t n = s.size();
  while (i < n) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    size_t len = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xe ? 3 : (c >> 3) == 0x1e ? 4 : 0;
    if (len == 0 || i + len > n) return false;
    uint32_t cp = len == 1 ? c : len == 2 ? (c & 0x1fu) : len == 3 ? (c & 0x0fu) : (c & 0x07u);
    for (size_t k = 1; k < len; ++k) {
      const unsigned char d = static_cast<unsigned char>(s[i + k]);
      if ((d >> 6) != 0x2) return false;
      cp = (cp << 6) | (d & 0x3fu);
    }
    // Overlong forms, surrogates and values beyond U+10FFFF are not UTF-8 either.
    if ((len == 2 && cp < 0x80) || (len == 3 && cp < 0x800) || (len == 4 && cp < 0x10000) ||
        (cp >= 0xd800 && cp <= 0xdfff) || cp > 0x10ffff)
      return false;
    i += len;
  }
  return true;
}

std::string DisplayString(const std::string& s) {
  std::string out;
  for (size_t i = 0; i < s.size(); ++i) {
    // Take the longest valid UTF-8 sequence starting here, else one byte as U+FFFD.
    bool taken = false;
    for (size_t len = 4; len >= 1 && !taken; --len)
      if (i + len <= s.size() && IsUtf8(s.substr(i, len)) &&
          (len == 1 || static_cast<unsigned char>(s[i]) >= 0xc0)) {
        out += s.substr(i, len);
        i += len - 1;
        taken = true;
      }
    if (!taken) out += "\xEF\xBF\xBD";
  }
  return out;
}

const char kBase64[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

std::string Base64(const std::string& in) {
  std::string out;
  size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const uint32_t v = uint32_t{static_cast<unsigned char>(in[i])} << 16 |
                       uint32_t{static_cast<unsigned char>(in[i + 1])} << 8 | static_cast<unsigned char>(in[i + 2]);
    for (int k = 18; k >= 0; k -= 6) out += kBase64[(v >> k) & 63];
  }
  if (i < in.size()) {
    uint32_t v = uint32_t{static_cast<unsigned char>(in[i])} << 16;
    if (i + 1 < in.size()) v |= uint32_t{static_cast<unsigned char>(in[i + 1])} << 8;
    out += kBase64[(v >> 18) & 63];
    out += kBase64[(v >> 12) & 63];
    out += i + 1 < in.size() ? kBase64[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

std::optional<std::string> FromBase64(const std::string& in) {
  if (in.size() % 4 != 0) return std::nullopt;
  std::string out;
  for (size_t i = 0; i < in.size(); i += 4) {
    uint32_t v = 0;
    int pad = 0;
    for (size_t k = 0; k < 4; ++k) {
      const char ch = in[i + k];
      const char* at = ch ? std::strchr(kBase64, ch) : nullptr;
      if (ch == '=' && i + 4 == in.size() && k >= 2) {
        ++pad;
        v <<= 6;
        continue;
      }
      if (!at || pad) return std::nullopt;
      v = (v << 6) | static_cast<uint32_t>(at - kBase64);
    }
    out += static_cast<char>((v >> 16) & 0xff);
    if (pad < 2) out += static_cast<char>((v >> 8) & 0xff);
    if (pad < 1) out += static_cast<char>(v & 0xff);
  }
  return out;
}

struct Parser {
  Status status;
  void Fail(const std::string& field, const std::string& why) {
    if (status.ok()) status = DataLoss("manifest field '" + field + "' " + why);
  }
  const json* Get(const json& j, const char* key, const std::string& path) {
    if (!j.is_object() || !j.contains(key)) {
      Fail(path + key, "is missing");
      return nullptr;
    }
    return &j[key];
  }
  int64_t Int(const json& j, const char* key, const std::string& path, int64_t lo, int64_t hi) {
    const json* v = Get(j, key, path);
    if (!v) return lo;
    if (!v->is_number_integer()) {
      Fail(path + key, "is not an integer");
      return lo;
    }
    int64_t x = v->get<int64_t>();
    if (x < lo || x > hi) Fail(path + key, "= " + std::to_string(x) + " is out of range");
    return x;
  }
  double Double(const json& j, const char* key, const std::string& path) {
    const json* v = Get(j, key, path);
    if (!v) return 0;
    if (v->is_null()) return std::numeric_limits<double>::quiet_NaN();
    if (!v->is_number()) {
      Fail(path + key, "is not a number");
      return 0;
    }
    return v->get<double>();
  }
  std::string String(const json& j, const char* key, const std::string& path) {
    const json* v = Get(j, key, path);
    if (!v) return {};
    if (!v->is_string()) {
      Fail(path + key, "is not a string");
      return {};
    }
    return v->get<std::string>();
  }
  Index3 Dims3(const json& j, const char* key, const std::string& path) {
    const json* v = Get(j, key, path);
    Index3 d{1, 1, 1};
    if (!v) return d;
    if (!v->is_array() || v->size() != 3) {
      Fail(path + key, "is not [nx, ny, nz]");
      return d;
    }
    for (int a = 0; a < 3; ++a) {
      const json& e = (*v)[static_cast<size_t>(a)];
      if (!e.is_number_integer() || e.get<int64_t>() < 1 || e.get<int64_t>() > (int64_t{1} << 40)) {
        Fail(path + key, "has a bad extent");
        return {1, 1, 1};
      }
      d[a] = e.get<int64_t>();
    }
    return d;
  }
};

}  // namespace

std::string ManifestToJson(const Manifest& m, int indent) {
  json j;
  j["format"] = "skybrick-store";
  j["format_version"] = m.format_version;
  j["dims"] = Dims(m.dims);
  j["brick"] = m.brick;
  j["shard_xy"] = m.shard_xy;
  j["source_type"] = m.source_type;
  json levels = json::array();
  for (const auto& l : m.levels) {
    json jl;
    jl["level"] = l.level;
    jl["dims"] = Dims(l.dims);
    jl["grids"] = l.level == 0 ? json::array({"data"}) : json::array({"max", "mean"});
    jl["shards_stored"] = l.shards_stored;
    levels.push_back(jl);
  }
  j["levels"] = levels;
  const CubeStats& s = m.stats;
  j["stats"] = {{"min", Num(s.min)}, {"max", Num(s.max)},   {"mean", Num(s.mean)},
                {"std", Num(s.std)}, {"sum", Num(s.sum)},   {"finite", s.finite},
                {"blank", s.blank}};
  j["histogram"] = {{"lo", Num(m.histogram.lo)}, {"hi", Num(m.histogram.hi)},
                    {"counts", m.histogram.counts}};
  j["robust_range"] = json::array({Num(m.robust_min), Num(m.robust_max)});
  json header = json::array(), raw = json::object();
  for (size_t i = 0; i < m.header_cards.size(); ++i) {
    const std::string& card = m.header_cards[i];
    if (IsUtf8(card)) {
      header.push_back(card);
    } else {
      header.push_back(DisplayString(card));
      raw[std::to_string(i)] = Base64(card);
    }
  }
  j["header"] = header;
  if (!raw.empty()) j["header_raw"] = raw;
  j["axes"] = json::array({m.axes[0], m.axes[1], m.axes[2]});
  j["provenance"] = m.provenance;
  json files = json::object();
  for (const auto& [path, e] : m.files) files[path] = {{"size", e.size}, {"crc32c", Hex32(e.crc32c)}};
  j["files"] = files;
  if (!m.store_uuid.empty()) j["store_uuid"] = m.store_uuid;
  if (m.format_version >= 2) j[kSelfChecksum] = Hex32(CanonicalCrc(j));
  // Other strings (a source path in provenance) are not header bytes: shown, bad bytes replaced.
  return j.dump(indent, ' ', false, json::error_handler_t::replace) + "\n";
}

Result<Manifest> ManifestFromJson(const std::string& text) {
  json j = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) return DataLoss("manifest.json is not valid JSON");
  Parser p;
  Manifest m;

  if (p.String(j, "format", "") != "skybrick-store")
    return DataLoss("manifest.json is not a skybrick store manifest");
  m.format_version = static_cast<int>(p.Int(j, "format_version", "", 1, 1000));
  if (p.status.ok() && m.format_version > kStoreFormatVersion)
    return DataLoss("store format version " + std::to_string(m.format_version) +
                    " is newer than this skybrick reads (" + std::to_string(kStoreFormatVersion) + ")");
  if (j.contains(kSelfChecksum)) {
    const json c = j[kSelfChecksum];
    j.erase(kSelfChecksum);
    const std::string want = c.is_string() ? c.get<std::string>() : std::string();
    const std::string got = Hex32(CanonicalCrc(j));
    if (want != got)
      return DataLoss("manifest.json is corrupt or was edited: its content's CRC-32C is " + got +
                      ", its manifest_crc32c says " + (c.is_string() ? want : c.dump()));
    m.self_checked = true;
  }
  if (p.status.ok() && m.format_version >= 2 && !m.self_checked)
    return DataLoss("manifest.json of format version " + std::to_string(m.format_version) +
                    " has no manifest_crc32c: it was cut or edited");
  if (j.contains("store_uuid")) {
    m.store_uuid = p.String(j, "store_uuid", "");
    if (m.store_uuid.empty() || m.store_uuid.size() > 64) p.Fail("store_uuid", "is not a store id");
  }
  m.dims = p.Dims3(j, "dims", "");
  // Each extent is at most 2^40; their product is held to 2^48 voxels (1 PiB of float32, far past
  // any telescope's cube), so that no count of voxels, bricks or bytes derived from it overflows.
  if (p.status.ok() && static_cast<double>(m.dims.x) * static_cast<double>(m.dims.y) * static_cast<double>(m.dims.z) >
                           static_cast<double>(int64_t{1} << 48))
    p.Fail("dims", "hold more than 2^48 voxels");
  m.brick = static_cast<int>(p.Int(j, "brick", "", 8, 256));
  m.shard_xy = static_cast<int>(p.Int(j, "shard_xy", "", 8, 65536));
  if (p.status.ok() && ((m.brick & (m.brick - 1)) != 0 || m.shard_xy % m.brick != 0))
    p.Fail("brick", "must be a power of two dividing shard_xy");
  m.source_type = p.String(j, "source_type", "");
  if (const json* lv = p.Get(j, "levels", ""); lv && lv->is_array()) {
    for (size_t i = 0; i < lv->size(); ++i) {
      std::string path = "levels[" + std::to_string(i) + "].";
      LevelInfo l;
      l.level = static_cast<int>(p.Int((*lv)[i], "level", path, 0, kMaxLevels));
      l.dims = p.Dims3((*lv)[i], "dims", path);
      l.shards_stored = p.Int((*lv)[i], "shards_stored", path, 0, int64_t{1} << 40);
      if (p.status.ok() && (l.level != static_cast<int>(i) || l.dims != LevelDims(m.dims, l.level)))
        p.Fail(path + "dims", "do not follow the pyramid convention");
      m.levels.push_back(l);
    }
  } else {
    p.Fail("levels", "is not an array");
  }
  if (p.status.ok() && m.levels.empty()) p.Fail("levels", "is empty");
  if (const json* st = p.Get(j, "stats", "")) {
    m.stats.min = p.Double(*st, "min", "stats.");
    m.stats.max = p.Double(*st, "max", "stats.");
    m.stats.mean = p.Double(*st, "mean", "stats.");
    m.stats.std = p.Double(*st, "std", "stats.");
    m.stats.sum = p.Double(*st, "sum", "stats.");
    m.stats.finite = p.Int(*st, "finite", "stats.", 0, std::numeric_limits<int64_t>::max());
    m.stats.blank = p.Int(*st, "blank", "stats.", 0, std::numeric_limits<int64_t>::max());
  }
  if (const json* h = p.Get(j, "histogram", "")) {
    m.histogram.lo = p.Double(*h, "lo", "histogram.");
    m.histogram.hi = p.Double(*h, "hi", "histogram.");
    if (const json* c = p.Get(*h, "counts", "histogram."); c && c->is_array()) {
      for (const auto& e : *c) {
        if (!e.is_number_integer()) {
          p.Fail("histogram.counts", "holds a non-integer");
          break;
        }
        m.histogram.counts.push_back(e.get<int64_t>());
      }
    }
  }
  if (const json* r = p.Get(j, "robust_range", ""); r && r->is_array() && r->size() == 2) {
    m.robust_min = (*r)[0].is_number() ? (*r)[0].get<double>() : 0.0;
    m.robust_max = (*r)[1].is_number() ? (*r)[1].get<double>() : 0.0;
  }
  if (const json* hd = p.Get(j, "header", ""); hd && hd->is_array()) {
    for (const auto& c : *hd)
      if (c.is_string()) m.header_cards.push_back(c.get<std::string>());
      else p.Fail("header", "holds a non-string");
  }
  if (j.contains("header_raw")) {
    const json& raw = j["header_raw"];
    if (!raw.is_object()) p.Fail("header_raw", "is not an object");
    else
      for (auto it = raw.begin(); it != raw.end(); ++it) {
        char* end = nullptr;
        const unsigned long i = std::strtoul(it.key().c_str(), &end, 10);
        std::optional<std::string> bytes;
        if (it->is_string()) bytes = FromBase64(it->get<std::string>());
        if (it.key().empty() || *end != '\0' || i >= m.header_cards.size()) p.Fail("header_raw." + it.key(), "is not a card index");
        else if (!bytes) p.Fail("header_raw." + it.key(), "is not base64");
        else m.header_cards[i] = *bytes;
      }
  }
  if (j.contains("axes")) {
    const json& ax = j["axes"];
    if (!ax.is_array() || ax.size() != 3) {
      p.Fail("axes", "is not [a1, a2, a3]");
    } else {
      for (int a = 0; a < 3; ++a) {
        const json& e = ax[static_cast<size_t>(a)];
        if (!e.is_number_integer() || e.get<int>() < 1 || e.get<int>() > 999) p.Fail("axes", "has a bad axis number");
        else m.axes[a] = e.get<int>();
      }
    }
  }
  if (j.contains("provenance") && j["provenance"].is_object()) {
    for (auto it = j["provenance"].begin(); it != j["provenance"].end(); ++it)
      if (it->is_string()) m.provenance[it.key()] = it->get<std::string>();
  }
  if (const json* f = p.Get(j, "files", ""); f && f->is_object()) {
    for (auto it = f->begin(); it != f->end(); ++it) {
      FileEntry e;
      e.size = p.Int(*it, "size", "files." + it.key() + ".", 0, int64_t{1} << 50);
      std::string crc = p.String(*it, "crc32c", "files." + it.key() + ".");
      char* end = nullptr;
      e.crc32c = static_cast<uint32_t>(std::strtoul(crc.c_str(), &end, 16));
      if (crc.size() != 8 || *end != '\0') p.Fail("files." + it.key() + ".crc32c", "is not 8 hex digits");
      if (it.key().find("..") != std::string::npos || it.key().empty() || it.key()[0] == '/')
        p.Fail("files." + it.key(), "is not a store-relative path");
      m.files[it.key()] = e;
    }
  }
  if (!p.status.ok()) return p.status;
  return m;
}

// A header card's value (numeric or quoted string, trimmed), if the keyword is present.
std::optional<std::string> HeaderValue(const Manifest& m, const std::string& key) {
  for (const std::string& c : m.header_cards) {
    if (c.size() < 10 || c.compare(0, key.size(), key) != 0) continue;
    if (c.find_first_not_of(' ', key.size()) != 8 || c[8] != '=') continue;
    std::string v = c.substr(10);
    const size_t q = v.find('\'');
    if (q != std::string::npos) {
      const size_t e = v.find('\'', q + 1);
      v = v.substr(q + 1, e == std::string::npos ? std::string::npos : e - q - 1);
    } else {
      const size_t slash = v.find('/');
      if (slash != std::string::npos) v = v.substr(0, slash);
    }
    const size_t a = v.find_first_not_of(' '), z = v.find_last_not_of(' ');
    return a == std::string::npos ? std::string() : v.substr(a, z - a + 1);
  }
  return std::nullopt;
}

std::optional<double> HeaderNumber(const Manifest& m, const std::string& key) {
  auto v = HeaderValue(m, key);
  if (!v || v->empty()) return std::nullopt;
  char* end = nullptr;
  const double d = std::strtod(v->c_str(), &end);
  if (end == v->c_str()) return std::nullopt;
  return d;
}

}  // namespace skybrick
