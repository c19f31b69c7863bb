# World coordinates through wcslib: a cube's WCS (positions, spectral conversions), its summary,
# and the header fixes FITS answers share.
pkg_check_modules(WCSLIB REQUIRED IMPORTED_TARGET GLOBAL wcslib)
skybrick_library(skybrick_wcs SHARED src/world.cpp src/wcs_summary.cpp)
target_include_directories(skybrick_wcs PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(skybrick_wcs PUBLIC skybrick::store PRIVATE PkgConfig::WCSLIB)
