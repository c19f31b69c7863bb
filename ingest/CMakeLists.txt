add_library(skybrick_ingest src/raw_source.cpp src/fits_source.cpp src/plan.cpp src/progress.cpp src/scratch.cpp
  src/comm.cpp src/ingest.cpp)
add_library(skybrick::ingest ALIAS skybrick_ingest)
target_include_directories(skybrick_ingest PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_definitions(skybrick_ingest PRIVATE SKYBRICK_VERSION="${PROJECT_VERSION}")
target_link_libraries(skybrick_ingest
  PUBLIC skybrick::lod skybrick::store
  PRIVATE PkgConfig::CFITSIO ZLIB::ZLIB TBB::tbb skybrick::warnings)
# Open MPI (or any MPI) for `mpirun -np N skybrick ingest`: optional, and only initialised when an MPI
# launcher started the process, so serial runs and the tests never touch it.
if(MPI_C_FOUND)
  target_link_libraries(skybrick_ingest PRIVATE MPI::MPI_C)
  target_compile_definitions(skybrick_ingest PRIVATE SKYBRICK_HAVE_MPI OMPI_SKIP_MPICXX=1)
else()
  message(WARNING "MPI not found: skybrick ingest runs serially only (scripts/install-deps.sh installs libopenmpi-dev)")
endif()
