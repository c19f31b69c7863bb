#include "common/damage.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>

#include "common/test_util.h"

namespace skybrick::testing {

namespace fs = std::filesystem;

void CopyStore(const std::string& from, const std::string& to) {
  fs::copy(from, to, fs::copy_options::recursive);
}

void RewriteManifest(const std::string& store, const std::function<void(Manifest& m)>& edit) {
  auto m = ManifestFromJson(ReadBytes(store + "/manifest.json"));
  ASSERT_TRUE(m.ok()) << m.status().message();
  edit(*m);
  WriteBytes(store + "/manifest.json", ManifestToJson(*m));
}

namespace {

void XorAt(const std::string& path, size_t at, size_t n) {
  std::string b = ReadBytes(path);
  for (size_t i = at; i < at + n && i < b.size(); ++i) b[i] = static_cast<char>(b[i] ^ 0x5a);
  WriteBytes(path, b);
}

// The manifest's "manifest_crc32c" value in `text`.
std::string SelfChecksum(const std::string& text) {
  const std::string key = "\"manifest_crc32c\": \"";
  const size_t at = text.find(key);
  return at == std::string::npos ? std::string() : text.substr(at + key.size(), 8);
}

// An edit of the manifest's values that keeps its old checksum (what a careless tool would do).
void EditKeepingChecksum(const std::string& store, const std::function<void(Manifest& m)>& edit) {
  const std::string path = store + "/manifest.json";
  const std::string old_crc = SelfChecksum(ReadBytes(path));
  ASSERT_EQ(old_crc.size(), 8u);
  RewriteManifest(store, edit);
  std::string t = ReadBytes(path);
  const std::string new_crc = SelfChecksum(t);
  t.replace(t.find(new_crc), 8, old_crc);
  WriteBytes(path, t);
}

}  // namespace

std::vector<DamageCase> DamageMatrix(const std::string& store) {
  std::vector<DamageCase> out;
  auto m = ManifestFromJson(ReadBytes(store + "/manifest.json"));
  EXPECT_TRUE(m.ok());
  if (!m.ok()) return out;
  std::vector<std::pair<int64_t, std::string>> l0, l1;
  for (const auto& [rel, e] : m->files) {
    if (rel.rfind("L0/", 0) == 0) l0.emplace_back(e.size, rel);
    if (rel.rfind("L1/", 0) == 0) l1.emplace_back(e.size, rel);
  }
  EXPECT_GE(l0.size(), 2u);
  if (l0.size() < 2) return out;
  std::sort(l0.rbegin(), l0.rend());
  const std::string big = l0[0].second, other = l0[1].second;
  const size_t size = static_cast<size_t>(l0[0].first);
  const std::string bytes = ReadBytes(store + "/" + big);
  // Offsets by what lies there: find the identity metadata and the grid name in the file itself.
  const size_t meta = bytes.find("skybrick_store");
  const size_t grid = bytes.find("data", meta == std::string::npos ? 0 : meta + 20);
  std::vector<std::pair<size_t, std::string>> offsets = {
      {0, "file header (magic)"}, {8, "file header (version)"}, {24, "file header (uuid)"}};
  if (meta != std::string::npos) offsets.push_back({meta, "file metadata (shard identity)"});
  if (grid != std::string::npos) {
    offsets.push_back({grid, "grid descriptor (name)"});
    offsets.push_back({grid + 80, "grid metadata / transform"});
    offsets.push_back({grid + 400, "topology"});
  }
  for (int pct : {10, 25, 40, 55, 70, 85, 97}) offsets.push_back({size * pct / 100, std::to_string(pct) + "% (leaf data)"});
  offsets.push_back({size - 16, "tail"});
  for (const auto& [at, what] : offsets) {
    DamageCase d;
    d.label = "xor 16 bytes at " + std::to_string(at) + " of " + std::to_string(size) + ", " + what +
              ", of " + big;
    d.names = {big};
    d.apply = [big, at = at](const std::string& s) { XorAt(s + "/" + big, at, 16); };
    out.push_back(d);
  }
  for (size_t cut : {size / 2, size_t{0}}) {
    DamageCase d;
    d.label = "cut " + big + " to " + std::to_string(cut) + " bytes";
    d.names = {big};
    d.at_open = true;
    d.apply = [big, cut](const std::string& s) { fs::resize_file(s + "/" + big, cut); };
    out.push_back(d);
  }
  {
    DamageCase d;
    d.label = "swap " + big + " and " + other + " with their manifest entries (re-checksummed)";
    d.names = {big, other};
    d.apply = [big, other](const std::string& s) {
      const std::string a = s + "/" + big, b = s + "/" + other, t = s + "/swap.tmp";
      fs::rename(a, t);
      fs::rename(b, a);
      fs::rename(t, b);
      RewriteManifest(s, [&](Manifest& mm) { std::swap(mm.files[big], mm.files[other]); });
    };
    out.push_back(d);
  }
  if (!l1.empty()) {
    // A level-1 shard moved into the place of a level-0 one (both entries consistent).
    const std::string from = l1[0].second, to = other;
    DamageCase d;
    d.label = "level-1 shard " + from + " copied over " + to + " with its entry";
    d.names = {to};
    d.apply = [from, to](const std::string& s) {
      fs::copy_file(s + "/" + from, s + "/" + to, fs::copy_options::overwrite_existing);
      RewriteManifest(s, [&](Manifest& mm) { mm.files[to] = mm.files[from]; });
    };
    out.push_back(d);
  }
  {
    DamageCase d;
    d.label = "manifest.json cut to half";
    d.names = {"manifest.json"};
    d.at_open = true;
    d.apply = [](const std::string& s) {
      fs::resize_file(s + "/manifest.json", fs::file_size(s + "/manifest.json") / 2);
    };
    out.push_back(d);
  }
  {
    DamageCase d;
    d.label = "manifest.json stats.sum edited";
    d.names = {"manifest.json"};
    d.at_open = true;
    d.apply = [](const std::string& s) {
      EditKeepingChecksum(s, [](Manifest& mm) { mm.stats.sum += 1; });
    };
    out.push_back(d);
  }
  {
    DamageCase d;
    d.label = "manifest.json files entry of " + big + " edited (crc32c)";
    d.names = {"manifest.json"};
    d.at_open = true;
    d.apply = [big](const std::string& s) {
      EditKeepingChecksum(s, [&](Manifest& mm) { mm.files[big].crc32c ^= 1u; });
    };
    out.push_back(d);
  }
  {
    DamageCase d;
    d.label = "files entry of " + big + " removed (re-checksummed)";
    d.names = {big};
    d.at_open = true;
    d.apply = [big](const std::string& s) { RewriteManifest(s, [&](Manifest& mm) { mm.files.erase(big); }); };
    out.push_back(d);
  }
  {
    DamageCase d;
    d.label = "an unlisted file L0/z00000/stray.vdb";
    d.names = {"L0/z00000/stray.vdb"};
    d.at_open = true;
    d.apply = [big](const std::string& s) {
      fs::copy_file(s + "/" + big, s + "/L0/z00000/stray.vdb");
    };
    out.push_back(d);
  }
  return out;
}

}  // namespace skybrick::testing
