// A server that outlives its stores: damaged stores served beside a healthy one by one process,
// re-scans that pick up added, removed and replaced stores, and links that lead outside.
#include <gtest/gtest.h>
#include <httplib.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <thread>

#include "common/damage.h"
#include "common/test_util.h"
#include "skybrick/httpd/server.h"
#include "skybrick/ingest/ingest.h"

namespace skybrick {
namespace {

using nlohmann::json;
using testing::TempDir;
namespace fs = std::filesystem;

class Running {
 public:
  explicit Running(const std::vector<std::string>& paths, double rescan_seconds = 0) {
    ServerOptions so;
    so.port = 0;
    so.access_log = false;
    so.rescan_seconds = rescan_seconds;
    auto s = Server::Create(paths, so);
    EXPECT_TRUE(s.ok()) << s.status().message();
    if (!s.ok()) return;
    server_ = std::move(s).value();
    EXPECT_TRUE(server_->Bind().ok());
    thread_ = std::thread([this] { server_->Run(); });
  }
  ~Running() {
    if (!server_) return;
    server_->Stop();
    thread_.join();
  }
  bool ok() const { return server_ != nullptr; }
  Server& server() { return *server_; }
  httplib::Client Client() {
    httplib::Client c("127.0.0.1", server_->port());
    c.set_read_timeout(30);
    return c;
  }

 private:
  std::unique_ptr<Server> server_;
  std::thread thread_;
};

// Routes of every kind a cube has: ROI-LOD, render, a 1-D product, a tile, metadata.
const std::vector<std::string>& DataRoutes() {
  static const std::vector<std::string> r = {
      "/roi?level=0&format=f32", "/roi?box=0:16,0:16,0:8&level=0&format=npy", "/roi?level=1&method=mean&format=fits",
      "/render?width=48&height=32&mode=mip", "/spectrum?x=3&y=4", "/tiles/z/5/0/0/0?format=f32",
      "/tiles/z/5/0/0/0", "/stats?box=0:40,0:40,0:20", ""};
  return r;
}

json Cubes(httplib::Client& c) {
  auto r = c.Get("/api/v1/cubes");
  EXPECT_TRUE(r && r->status == 200);
  return r ? json::parse(r->body) : json();
}

json Entry(const json& list, const std::string& id) {
  for (const auto& e : list["cubes"])
    if (e["id"] == id) return e;
  return json();
}

void ExpectDamagedAnswers(httplib::Client& c, const std::string& id, const std::string& file) {
  for (const std::string& route : DataRoutes()) {
    auto r = c.Get("/api/v1/cubes/" + id + route);
    ASSERT_TRUE(r) << "the server died on " << route;
    EXPECT_EQ(r->status, 500) << id << route << ": " << r->body;
    json j = json::parse(r->body, nullptr, false);
    ASSERT_FALSE(j.is_discarded()) << r->body;
    EXPECT_EQ(j["error"]["status"], 500);
    EXPECT_NE(j["error"]["message"].get<std::string>().find(file), std::string::npos) << id << route << ": " << r->body;
  }
}

// Waits (bounded) until `done` holds, re-checking every 50 ms.
bool Eventually(const std::function<bool()>& done, double seconds = 10) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < until) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return done();
}

TEST(ServeAroundDamage, when_stores_are_damaged_then_serve_starts_lists_them_damaged_answers_500_naming_the_file_and_the_healthy_cube_is_unchanged) {
  TempDir t;
  const testing::Cube c = testing::MakeCube({40, 40, 20}, 8);
  fs::create_directories(t / "stores");
  const std::string good = testing::IngestCube(t / "stores", c, "good", 8, 16);
  ASSERT_FALSE(good.empty());
  // The healthy cube's answers, from a server that holds nothing else.
  std::map<std::string, std::string> before;
  {
    Running ref({good});
    ASSERT_TRUE(ref.ok());
    auto cl = ref.Client();
    for (const std::string& route : DataRoutes()) {
      auto r = cl.Get("/api/v1/cubes/good" + route);
      ASSERT_TRUE(r && r->status == 200) << route;
      before[route] = r->body;
    }
  }
  const std::string shard = "L0/z00000/x0000_y0000.vdb";
  struct Damage {
    std::string id, file;
    std::function<void(const std::string& store)> apply;
  };
  const std::vector<Damage> damages = {
      {"half", shard, [&](const std::string& s) { fs::resize_file(s + "/" + shard, fs::file_size(s + "/" + shard) / 2); }},
      {"empty", "L0/z00001/x0001_y0001.vdb", [](const std::string& s) { fs::resize_file(s + "/L0/z00001/x0001_y0001.vdb", 0); }},
      {"gone", "L1/z00000/x0000_y0000.vdb", [](const std::string& s) { fs::remove(s + "/L1/z00000/x0000_y0000.vdb"); }},
      {"cutmanifest", "manifest.json", [](const std::string& s) {
         const std::string m = testing::ReadBytes(s + "/manifest.json");
         testing::WriteBytes(s + "/manifest.json", m.substr(0, m.size() / 3));
       }},
  };
  for (const Damage& d : damages) {
    const std::string s = testing::IngestCube(t / "stores", c, d.id, 8, 16);
    ASSERT_FALSE(s.empty());
    d.apply(s);
  }
  ::testing::internal::CaptureStderr();
  Running srv({t / "stores"});
  const std::string log = ::testing::internal::GetCapturedStderr();
  ASSERT_TRUE(srv.ok()) << "serve must start whatever the state of its stores";
  EXPECT_EQ(srv.server().cube_count(), 5u);
  auto cl = srv.Client();
  const json list = Cubes(cl);
  EXPECT_EQ(Entry(list, "good")["status"], "ok");
  EXPECT_EQ(Entry(list, "good").count("reason"), 0u);
  for (const Damage& d : damages) {
    const json e = Entry(list, d.id);
    EXPECT_EQ(e["status"], "damaged") << e.dump();
    EXPECT_NE(e["reason"].get<std::string>().find(d.id + ".skyb: "), std::string::npos) << e.dump();
    EXPECT_NE(e["reason"].get<std::string>().find(d.file), std::string::npos) << e.dump();
    EXPECT_EQ(e["reason"].get<std::string>().find(t.path()), std::string::npos) << e.dump();
    // One log line per damaged store, naming it.
    EXPECT_NE(log.find("cube '" + d.id + "' is damaged: "), std::string::npos) << log;
    ExpectDamagedAnswers(cl, d.id, d.file);
  }
  const std::string metrics = cl.Get("/metrics")->body;
  EXPECT_NE(metrics.find("\nskybrick_cubes_damaged 4\n"), std::string::npos) << metrics;
  EXPECT_NE(metrics.find("\nskybrick_cube_damaged{cube=\"half\"} 1\n"), std::string::npos);
  EXPECT_EQ(metrics.find("skybrick_cube_damaged{cube=\"good\"}"), std::string::npos);
  for (const std::string& route : DataRoutes()) {
    auto r = cl.Get("/api/v1/cubes/good" + route);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << route;
    EXPECT_EQ(r->body, before[route]) << "the healthy cube answers byte for byte as before: " << route;
  }
}

TEST(ServeAroundDamage, when_every_case_of_the_damage_matrix_is_served_beside_a_healthy_cube_then_no_answer_is_wrong_data) {
  TempDir t;
  const testing::Cube c = testing::MakeCube({40, 40, 20}, 12);
  fs::create_directories(t / "stores");
  const std::string good = testing::IngestCube(t / "stores", c, "good", 8, 16);
  ASSERT_FALSE(good.empty());
  const std::vector<std::string> routes = {
      "/roi?level=0&format=f32", "/roi?level=1&method=mean&format=f32", "/roi?level=1&method=max&format=f32",
      "/render?width=48&height=32&mode=mip&level=0", "/spectrum?x=3&y=4", "/tiles/z/5/0/0/0?format=f32"};
  std::map<std::string, std::string> before;
  {
    Running ref({good});
    ASSERT_TRUE(ref.ok());
    auto cl = ref.Client();
    for (const std::string& route : routes) {
      auto r = cl.Get("/api/v1/cubes/good" + route);
      ASSERT_TRUE(r && r->status == 200) << route;
      before[route] = r->body;
    }
  }
  const auto cases = testing::DamageMatrix(good);
  ASSERT_GE(cases.size(), 20u);
  for (size_t i = 0; i < cases.size(); ++i) {
    const std::string copy = t / ("stores/d" + std::to_string(i) + ".skyb");
    testing::CopyStore(good, copy);
    cases[i].apply(copy);
  }
  ::testing::internal::CaptureStderr();
  Running srv({t / "stores"});
  const std::string log = ::testing::internal::GetCapturedStderr();
  ASSERT_TRUE(srv.ok()) << "serve starts: " << log;
  EXPECT_EQ(srv.server().cube_count(), cases.size() + 1);
  auto cl = srv.Client();
  for (size_t i = 0; i < cases.size(); ++i) {
    const auto& dc = cases[i];
    SCOPED_TRACE(dc.label);
    const std::string id = "d" + std::to_string(i);
    int errors = 0;
    for (const std::string& route : routes) {
      auto r = cl.Get("/api/v1/cubes/" + id + route);
      ASSERT_TRUE(r) << "the server died on " << route;
      if (r->status == 200) {
        EXPECT_EQ(r->body, before[route]) << "200 with different data: " << route;
        continue;
      }
      ++errors;
      EXPECT_EQ(r->status, 500) << route << ": " << r->body;
      bool named = false;
      for (const std::string& n : dc.names) named |= r->body.find(n) != std::string::npos;
      EXPECT_TRUE(named) << route << ": " << r->body;
    }
    EXPECT_GT(errors, 0) << "the damage went unseen";
    EXPECT_EQ(Entry(Cubes(cl), id)["status"], "damaged");
  }
  EXPECT_EQ(cl.Get("/healthz")->status, 200);
  for (const std::string& route : routes) {
    auto r = cl.Get("/api/v1/cubes/good" + route);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << route;
    EXPECT_EQ(r->body, before[route]) << "the healthy cube answers byte for byte as before: " << route;
  }
  EXPECT_EQ(Entry(Cubes(cl), "good")["status"], "ok");
}

TEST(ServeAroundDamage, when_a_read_meets_damage_at_request_time_then_the_cube_becomes_damaged_and_the_others_go_on) {
  TempDir t;
  const testing::Cube c = testing::MakeCube({40, 40, 20}, 9);
  fs::create_directories(t / "stores");
  const std::string a = testing::IngestCube(t / "stores", c, "a", 8, 16);
  const std::string b = testing::IngestCube(t / "stores", c, "b", 8, 16);
  Running srv({t / "stores"});
  ASSERT_TRUE(srv.ok());
  auto cl = srv.Client();
  EXPECT_EQ(Entry(Cubes(cl), "a")["status"], "ok");
  // Cut in place while served (the manifest is unchanged, so this is damage, not a new version).
  fs::resize_file(a + "/L0/z00000/x0000_y0000.vdb", 100);
  auto r = cl.Get("/api/v1/cubes/a/roi?box=0:8,0:8,0:8&level=0&format=f32");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 500) << r->body;
  EXPECT_NE(r->body.find("a.skyb: store file L0/z00000/x0000_y0000.vdb"), std::string::npos) << r->body;
  EXPECT_EQ(r->body.find(t.path()), std::string::npos) << "no path of the server's machine: " << r->body;
  const json e = Entry(Cubes(cl), "a");
  EXPECT_EQ(e["status"], "damaged");
  EXPECT_EQ(e["dims"], json::array({40, 40, 20})) << "a cube damaged at request time still says what it is";
  // Even a route that would not touch that shard now answers 500 at once.
  ExpectDamagedAnswers(cl, "a", "x0000_y0000.vdb");
  EXPECT_NE(cl.Get("/metrics")->body.find("skybrick_cube_damaged{cube=\"a\"} 1"), std::string::npos);
  EXPECT_EQ(cl.Get("/api/v1/cubes/b/roi?level=0&format=f32")->status, 200);
  // A periodic re-scan does not clear damage found at request time (the store did not change) ...
  srv.server().Rescan();  // (SIGHUP's re-scan retries damaged stores: this one fails again at open)
  EXPECT_EQ(Entry(Cubes(cl), "a")["status"], "damaged");
  // ... and a repaired store is served again after the next re-scan.
  fs::remove_all(a);
  ASSERT_EQ(testing::IngestCube(t / "stores", c, "a", 8, 16), a);
  srv.server().Rescan();
  EXPECT_EQ(Entry(Cubes(cl), "a")["status"], "ok");
  EXPECT_EQ(cl.Get("/api/v1/cubes/a/roi?box=0:8,0:8,0:8&level=0&format=f32")->status, 200);
}

TEST(ServeAroundDamage, when_stores_are_added_removed_and_replaced_then_the_periodic_rescan_serves_them_with_new_etags) {
  TempDir t;
  const testing::Cube c1 = testing::MakeCube({24, 24, 16}, 1), c2 = testing::MakeCube({24, 24, 16}, 2);
  fs::create_directories(t / "stores");
  const std::string r = testing::IngestCube(t / "stores", c1, "r", 8, 16);
  const std::string gone = testing::IngestCube(t / "stores", c1, "gone", 8, 16);
  Running srv({t / "stores"}, /*rescan_seconds=*/0.2);
  ASSERT_TRUE(srv.ok());
  auto cl = srv.Client();
  const std::string roi = "/api/v1/cubes/r/roi?box=0:24,0:24,0:16&level=0&format=f32";
  auto old_meta = cl.Get("/api/v1/cubes/r");
  auto old_roi = cl.Get(roi);
  ASSERT_TRUE(old_meta && old_roi && old_roi->status == 200);
  const std::string old_meta_etag = old_meta->get_header_value("ETag"), old_roi_etag = old_roi->get_header_value("ETag");
  ASSERT_FALSE(old_roi_etag.empty());
  std::vector<float> want1(c1.v.begin(), c1.v.end()), got(want1.size());
  std::memcpy(got.data(), old_roi->body.data(), got.size() * 4);
  EXPECT_EQ(got, want1);

  // Added: a new store appears without a restart.
  ASSERT_FALSE(testing::IngestCube(t / "stores", c2, "added", 8, 16).empty());
  EXPECT_TRUE(Eventually([&] { return cl.Get("/api/v1/cubes/added/roi?level=0&format=f32")->status == 200; }));
  // Removed: its routes are 404 and it leaves the list.
  fs::remove_all(gone);
  EXPECT_TRUE(Eventually([&] { return cl.Get("/api/v1/cubes/gone")->status == 404; }));
  EXPECT_TRUE(Entry(Cubes(cl), "gone").is_null());
  // Replaced by ingest --force: the new version, with new ETags; the old ETag no longer matches.
  IngestOptions o;
  testing::WriteRawF32(t / "c2.raw", c2);
  o.input = t / "c2.raw";
  o.output = r;
  o.dims = c2.dims;
  o.brick = 8;
  o.shard_xy = 16;
  o.force = true;
  o.progress = false;
  ASSERT_TRUE(Ingest(o).ok());
  EXPECT_TRUE(Eventually([&] {
    auto m = cl.Get("/api/v1/cubes/r");
    return m && m->status == 200 && m->get_header_value("ETag") != old_meta_etag;
  }));
  auto new_roi = cl.Get(roi, {{"If-None-Match", old_roi_etag}});
  ASSERT_TRUE(new_roi);
  EXPECT_EQ(new_roi->status, 200) << "the old ETag must not match the new version";
  EXPECT_NE(new_roi->get_header_value("ETag"), old_roi_etag);
  std::vector<float> want2(c2.v.begin(), c2.v.end());
  ASSERT_EQ(new_roi->body.size(), want2.size() * 4);
  std::memcpy(got.data(), new_roi->body.data(), got.size() * 4);
  EXPECT_EQ(got, want2) << "the new version's data, not the old one's";
  EXPECT_EQ(Entry(Cubes(cl), "r")["status"], "ok");
  EXPECT_EQ(srv.server().cube_count(), 2u);  // r and added
}

TEST(ServeAroundDamage, when_a_store_is_replaced_under_a_request_then_no_answer_mixes_the_two_versions) {
  TempDir t;
  // Two versions whose shard files have the same sizes, so that only the folder tells them apart.
  testing::Cube v1 = testing::MakeCube({32, 32, 16}, 1), v2 = v1;
  std::fill(v1.v.begin(), v1.v.end(), 1.f);
  std::fill(v2.v.begin(), v2.v.end(), 2.f);
  fs::create_directories(t / "stores");
  const std::string store = testing::IngestCube(t / "stores", v1, "v", 8, 16);
  const std::string other = testing::IngestCube(t.path(), v2, "v", 8, 16);  // beside, to compare sizes
  const std::string shard = "/L0/z00001/x0001_y0001.vdb";
  ASSERT_EQ(fs::file_size(store + shard), fs::file_size(other + shard));
  Running srv({t / "stores"});  // no periodic re-scan: the old version stays served until asked
  ASSERT_TRUE(srv.ok());
  auto cl = srv.Client();
  // One shard of version 1 is opened (and kept open) by this read.
  auto first = cl.Get("/api/v1/cubes/v/roi?box=0:8,0:8,0:8&level=0&format=f32");
  ASSERT_TRUE(first && first->status == 200);
  IngestOptions o;
  o.input = t / "v.raw";
  o.output = store;
  o.dims = v2.dims;
  o.brick = 8;
  o.shard_xy = 16;
  o.force = true;
  o.progress = false;
  ASSERT_TRUE(Ingest(o).ok());
  // The whole cube, read by the old Store: the open shard is version 1, the others would be
  // version 2 if they were looked up by path. The answer is never a mix: 503, then the new one.
  const std::string whole = "/api/v1/cubes/v/roi?level=0&format=f32";
  auto r = cl.Get(whole);
  ASSERT_TRUE(r);
  if (r->status == 200) {
    std::vector<float> got(r->body.size() / 4);
    std::memcpy(got.data(), r->body.data(), r->body.size());
    EXPECT_EQ(std::count(got.begin(), got.end(), 1.f), static_cast<long>(got.size())) << "mixed versions";
  } else {
    EXPECT_EQ(r->status, 503) << r->body;
    EXPECT_EQ(r->get_header_value("Retry-After"), "1");
    EXPECT_NE(r->body.find("was replaced or removed while this request read it"), std::string::npos) << r->body;
  }
  auto again = cl.Get(whole);
  ASSERT_TRUE(again);
  ASSERT_EQ(again->status, 200) << again->body;
  std::vector<float> got(again->body.size() / 4);
  std::memcpy(got.data(), again->body.data(), again->body.size());
  EXPECT_EQ(std::count(got.begin(), got.end(), 2.f), static_cast<long>(got.size())) << "the new version, whole";
  EXPECT_EQ(Entry(Cubes(cl), "v")["status"], "ok") << "a replaced store is not damage";
}

TEST(ServeAroundDamage, when_a_store_holds_links_leading_outside_the_served_folder_then_it_is_not_served) {
  TempDir t;
  const testing::Cube c = testing::MakeCube({16, 16, 8}, 4);
  fs::create_directories(t / "served");
  fs::create_directories(t / "private");
  ASSERT_FALSE(testing::IngestCube(t / "served", c, "plain", 8, 16).empty());
  const std::string secret = testing::IngestCube(t / "private", c, "secret", 8, 16);
  ASSERT_FALSE(secret.empty());
  // A store folder whose manifest and level folders are links to the store outside.
  fs::create_directories(t / "served/manifest_link.skyb");
  fs::create_symlink(secret + "/manifest.json", t / "served/manifest_link.skyb/manifest.json");
  for (const auto& e : fs::directory_iterator(secret))
    if (e.path().filename() != "manifest.json")
      fs::create_directory_symlink(e.path(), t / "served/manifest_link.skyb" / e.path().filename());
  // A real store with its own manifest, one of whose level folders leads outside.
  const std::string level_link = testing::IngestCube(t / "served", c, "level_link", 8, 16);
  fs::remove_all(level_link + "/L1");
  fs::create_directory_symlink(secret + "/L1", level_link + "/L1");
  // A real store, one of whose shard files leads outside.
  const std::string shard_link = testing::IngestCube(t / "served", c, "shard_link", 8, 16);
  fs::remove(shard_link + "/L0/z00000/x0000_y0000.vdb");
  fs::create_symlink(secret + "/L0/z00000/x0000_y0000.vdb", shard_link + "/L0/z00000/x0000_y0000.vdb");
  // A link that stays inside the served folder leads nowhere forbidden, but a store reads only
  // plain files of its own: such a store is served as damaged, with the store's reason.
  const std::string inner = testing::IngestCube(t / "served", c, "inner_link", 8, 16);
  fs::remove_all(inner + "/L1");
  fs::create_directory_symlink(t / "served/plain.skyb/L1", inner + "/L1");

  ::testing::internal::CaptureStderr();
  Running srv({t / "served"});
  const std::string log = ::testing::internal::GetCapturedStderr();
  ASSERT_TRUE(srv.ok());
  auto cl = srv.Client();
  const json list = Cubes(cl);
  EXPECT_EQ(list["cubes"].size(), 2u) << list.dump();
  EXPECT_EQ(Entry(list, "plain")["status"], "ok");
  EXPECT_EQ(Entry(list, "inner_link")["status"], "damaged");
  EXPECT_NE(Entry(list, "inner_link")["reason"].get<std::string>().find("L1"), std::string::npos) << list.dump();
  for (const std::string& id : {"manifest_link", "level_link", "shard_link"}) {
    EXPECT_EQ(cl.Get("/api/v1/cubes/" + id + "/roi?level=0&format=f32")->status, 404) << id;
    EXPECT_NE(log.find(id + ".skyb: "), std::string::npos) << log;
  }
  EXPECT_NE(log.find("manifest_link.skyb: manifest.json leads outside"), std::string::npos) << log;
  EXPECT_NE(log.find("level_link.skyb: L1 leads outside"), std::string::npos) << log;
  EXPECT_NE(log.find("shard_link.skyb: L0/z00000/x0000_y0000.vdb leads outside"), std::string::npos) << log;
  // A re-scan says nothing new about them (one line per store, not one per re-scan).
  ::testing::internal::CaptureStderr();
  srv.server().Rescan();
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
  EXPECT_EQ(srv.server().cube_count(), 2u);
}

}  // namespace
}  // namespace skybrick
