find_package(zfp REQUIRED)
# The raster formats: one file each in src/encoders, registered in src/encoders/registry.cpp
# (CONFIGURE_DEPENDS: a new format's file is picked up without editing this list).
file(GLOB SKYBRICK_ENCODER_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/encoders/*.cpp")
skybrick_library(skybrick_lod SHARED src/reduce.cpp src/pyramid_builder.cpp src/roi.cpp src/formats.cpp
  src/fits_format.cpp src/zfp_format.cpp src/roi_request.cpp src/zfp_api.cpp
  ${SKYBRICK_ENCODER_SOURCES})
target_include_directories(skybrick_lod PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(skybrick_lod PUBLIC skybrick::wcs skybrick::store TBB::tbb
  PRIVATE PkgConfig::CFITSIO PkgConfig::WCSLIB ${CMAKE_DL_LIBS})
# zfp is dlmopen()ed (see src/zfp_api.h); only its headers are used at build time.
target_include_directories(skybrick_lod PRIVATE $<TARGET_PROPERTY:zfp::zfp,INTERFACE_INCLUDE_DIRECTORIES>)
