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

# The input formats' readers: every src/*_source.cpp (CONFIGURE_DEPENDS: a new format's file is
# picked up without editing this list) but the radio module's, which load casacore and libhdf5.
file(GLOB SKYBRICK_INPUT_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*_source.cpp")
set(SKYBRICK_RADIO_READERS "${CMAKE_CURRENT_SOURCE_DIR}/src/casa_source.cpp" "${CMAKE_CURRENT_SOURCE_DIR}/src/hdf5_source.cpp")
list(REMOVE_ITEM SKYBRICK_INPUT_SOURCES ${SKYBRICK_RADIO_READERS})
skybrick_library(skybrick_ingest SHARED ${SKYBRICK_INPUT_SOURCES} src/plan.cpp src/progress.cpp src/scratch.cpp
  src/comm.cpp src/ingest.cpp src/cube_axes.cpp src/radio_loader.cpp src/input_formats.cpp src/stokes.cpp
  src/stages.cpp src/statistics.cpp src/ranks.cpp)
target_include_directories(skybrick_ingest PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_definitions(skybrick_ingest PRIVATE SKYBRICK_VERSION="${PROJECT_VERSION}")
target_link_libraries(skybrick_ingest
  PUBLIC skybrick::lod skybrick::store
  PRIVATE PkgConfig::CFITSIO ZLIB::ZLIB TBB::tbb ${CMAKE_DL_LIBS})

# The CASA/MIRIAD and HDF5 readers live in a module that the ingest library loads with dlopen when
# such an input is opened (src/radio_loader.cpp), so that no other command pays for casacore's
# libraries and static initialisers. It is written beside libskybrick_ingest (found there first);
# installs put it beside the executable or in ../lib/skybrick/ (cmake/skybrick_library.cmake).
skybrick_library(skybrick_radio_sources MODULE src/radio_module.cpp ${SKYBRICK_RADIO_READERS} src/cube_axes.cpp)
target_include_directories(skybrick_radio_sources PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(skybrick_radio_sources SYSTEM PRIVATE ${CASACORE_INCLUDE_DIR})
target_link_libraries(skybrick_radio_sources PRIVATE skybrick::store ${SKYBRICK_CASACORE_LIBRARIES}
  PkgConfig::HDF5)
set_target_properties(skybrick_radio_sources PROPERTIES CXX_VISIBILITY_PRESET hidden)
add_dependencies(skybrick_ingest skybrick_radio_sources)
target_compile_definitions(skybrick_ingest PRIVATE
  SKYBRICK_RADIO_SOURCES_BUILD_PATH="$<TARGET_FILE:skybrick_radio_sources>")
# Open MPI (or any MPI) for `mpirun -np N skybrick ingest`: optional, and only initialised when an MPI
# launcher started the process, so serial runs and the tests never touch it.
if(MPI_C_FOUND)
  target_link_libraries(skybrick_ingest PRIVATE MPI::MPI_C)
  target_compile_definitions(skybrick_ingest PRIVATE SKYBRICK_HAVE_MPI OMPI_SKIP_MPICXX=1)
else()
  message(WARNING "MPI not found: skybrick ingest runs serially only (scripts/install-deps.sh installs libopenmpi-dev)")
endif()
