# casacore (Debian casacore-dev) reads CASA and MIRIAD images. Its pkg-config file lists every
# casacore library (the Python bindings' too), so the ones the reader uses are found one by one.
find_path(CASACORE_INCLUDE_DIR casacore/images/Images/ImageFITSConverter.h REQUIRED)
set(SKYBRICK_CASACORE_LIBRARIES)
foreach(lib casa_images casa_coordinates casa_lattices casa_fits casa_measures casa_tables casa_casa
    casa_mirlib casa_scimath)
  find_library(CASACORE_LIB_${lib} ${lib} REQUIRED)
  list(APPEND SKYBRICK_CASACORE_LIBRARIES ${CASACORE_LIB_${lib}})
endforeach()

# libhdf5 (Debian libhdf5-dev, the serial build) reads IDIA-schema HDF5 images.
pkg_check_modules(HDF5 REQUIRED IMPORTED_TARGET hdf5)

add_library(skybrick_ingest src/raw_source.cpp src/fits_source.cpp src/plan.cpp src/progress.cpp src/scratch.cpp
  src/ingest.cpp src/cube_axes.cpp src/casa_source.cpp src/hdf5_source.cpp)
add_library(skybrick::ingest ALIAS skybrick_ingest)
target_include_directories(skybrick_ingest PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(skybrick_ingest SYSTEM PRIVATE ${CASACORE_INCLUDE_DIR})
target_compile_definitions(skybrick_ingest PRIVATE SKYBRICK_VERSION="${PROJECT_VERSION}")
target_link_libraries(skybrick_ingest
  PUBLIC skybrick::lod skybrick::store
  PRIVATE PkgConfig::CFITSIO ZLIB::ZLIB TBB::tbb skybrick::warnings ${SKYBRICK_CASACORE_LIBRARIES}
  PkgConfig::HDF5)
