pkg_check_modules(WCSLIB REQUIRED IMPORTED_TARGET GLOBAL wcslib)
find_package(zfp REQUIRED)
skybrick_library(skybrick_lod SHARED src/reduce.cpp src/pyramid_builder.cpp src/roi.cpp src/formats.cpp
  src/fits_format.cpp src/zfp_format.cpp src/roi_request.cpp src/wcs_summary.cpp src/zfp_api.cpp
  src/world.cpp src/answer_buffers.cpp)
target_include_directories(skybrick_lod PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(skybrick_lod PUBLIC skybrick::store TBB::tbb
  PRIVATE PkgConfig::CFITSIO PkgConfig::WCSLIB ${CMAKE_DL_LIBS})
# zfp is dlmopen()ed (see src/zfp_api.h); only its headers are used at build time.
target_include_directories(skybrick_lod PRIVATE $<TARGET_PROPERTY:zfp::zfp,INTERFACE_INCLUDE_DIRECTORIES>)
