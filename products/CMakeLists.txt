# The products (value, spectrum, stats, histogram, slice, moment, pv, tiles): one file each under
# src/ (its parameters, parse, read and encode), registered in src/registry.cpp; product_util holds
# what they share (parameters, colour, plane encoders, the chunked reader). api/ makes their routes
# and commands.
# Every file of src/ (CONFIGURE_DEPENDS: a new product's file is picked up without editing this list).
file(GLOB SKYBRICK_PRODUCT_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
skybrick_library(skybrick_products SHARED ${SKYBRICK_PRODUCT_SOURCES})
target_include_directories(skybrick_products PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# lod's encoders (FITS, npy, zfp) and WCS; render's colour maps and PNG encoder.
target_link_libraries(skybrick_products PUBLIC skybrick::lod skybrick::store TBB::tbb
  PRIVATE skybrick::render PkgConfig::WCSLIB nlohmann_json::nlohmann_json)
