add_executable(gen_cube gen_cube.cpp)
target_link_libraries(gen_cube PRIVATE PkgConfig::CFITSIO)
