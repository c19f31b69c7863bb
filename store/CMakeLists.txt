add_library(skybrick_store
  src/box.cpp src/pyramid.cpp src/units.cpp src/manifest.cpp src/brick_cache.cpp
  src/writer.cpp src/store.cpp src/checksum.cpp src/shard_source.cpp)
add_library(skybrick::store ALIAS skybrick_store)
target_include_directories(skybrick_store PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(skybrick_store
  PUBLIC TBB::tbb
  PRIVATE OpenVDB::openvdb nlohmann_json::nlohmann_json ZLIB::ZLIB skybrick::warnings)
