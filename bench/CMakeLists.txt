add_executable(gen_cube gen_cube.cpp)
target_link_libraries(gen_cube PRIVATE PkgConfig::CFITSIO)
add_executable(roi_bench roi_bench.cpp)
target_link_libraries(roi_bench PRIVATE skybrick::lod skybrick::store)
