add_library(skybrick_ingest src/raw_source.cpp src/fits_source.cpp src/plan.cpp src/progress.cpp src/scratch.cpp
  src/ingest.cpp)
add_library(skybrick::ingest ALIAS skybrick_ingest)
target_include_directories(skybrick_ingest PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_definitions(skybrick_ingest PRIVATE SKYBRICK_VERSION="${PROJECT_VERSION}")
target_link_libraries(skybrick_ingest
  PUBLIC skybrick::lod skybrick::store
  PRIVATE PkgConfig::CFITSIO ZLIB::ZLIB TBB::tbb skybrick::warnings)
