skybrick_library(skybrick_store SHARED
  src/box.cpp src/pyramid.cpp src/manifest.cpp src/brick_cache.cpp
  src/writer.cpp src/store.cpp src/shard_reader.cpp src/shard_source.cpp src/vdb_codec_loader.cpp src/brick_memory.cpp)
target_include_directories(skybrick_store PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(skybrick_store
  PUBLIC skybrick::core TBB::tbb
  PRIVATE nlohmann_json::nlohmann_json ZLIB::ZLIB ${CMAKE_DL_LIBS})
# The shard codec (OpenVDB and its libraries: boost, Imath, blosc, log4cplus...) lives in a module
# that the store loads with dlopen on the first shard it parses or writes (src/vdb_codec_loader.cpp),
# so that commands touching no shard (--help, info) start fast. The module's references to the
# store's own functions (MethodName, LevelGrid, Box3) are bound at load time to the
# libskybrick_store that loads it (linking it here would make a dependency cycle). It is written
# beside libskybrick_store (found there first); installs put it beside the executable or in
# ../lib/skybrick/ (cmake/skybrick_library.cmake).
skybrick_library(skybrick_vdb_codec MODULE src/vdb_codec.cpp)
target_include_directories(skybrick_vdb_codec PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include
  $<TARGET_PROPERTY:skybrick_core,INTERFACE_INCLUDE_DIRECTORIES>)
target_link_libraries(skybrick_vdb_codec PRIVATE OpenVDB::openvdb TBB::tbb)
# Default visibility: the OpenVDB templates it instantiates (a tree's static type name, which
# openvdb::initialize() fills) must bind to libopenvdb's own objects; hidden copies crash there.
add_dependencies(skybrick_store skybrick_vdb_codec)
target_compile_definitions(skybrick_store PRIVATE
  SKYBRICK_VDB_CODEC_BUILD_PATH="$<TARGET_FILE:skybrick_vdb_codec>")
