# OpenImageIO's CMake config names a missing /usr/include/opencv4: link it through pkg-config.
pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)
add_library(skybrick_render src/camera.cpp src/transfer.cpp src/render.cpp src/encode.cpp
  src/render_params.cpp src/kernels.cpp src/padded_brick.cpp src/cost_model.cpp)
add_library(skybrick::render ALIAS skybrick_render)
target_include_directories(skybrick_render PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(skybrick_render PUBLIC skybrick::store TBB::tbb
  PRIVATE PkgConfig::OIIO skybrick::warnings)
