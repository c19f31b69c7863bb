# OpenImageIO's CMake config names a missing /usr/include/opencv4: link it through pkg-config.
pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)
skybrick_library(skybrick_render SHARED src/camera.cpp src/transfer.cpp src/render.cpp src/image_codecs.cpp
  src/render_params.cpp src/kernels.cpp src/padded_brick.cpp src/brick_runs.cpp src/integrators.cpp src/cost_model.cpp
  src/render_modes.cpp src/padded_reader.cpp)
target_include_directories(skybrick_render PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(skybrick_render PUBLIC skybrick::store TBB::tbb
  PRIVATE ${CMAKE_DL_LIBS})
# The image encoders (OpenImageIO and its ~260 libraries) live in a module that EncodeImage loads
# with dlopen on the first encode (src/image_codecs.cpp), so that commands writing no image start
# fast. It is written beside libskybrick_render (found there first); installs put it beside the
# executable or in ../lib/skybrick/ (cmake/skybrick_library.cmake).
skybrick_library(skybrick_image_codecs MODULE src/encode.cpp)
target_include_directories(skybrick_image_codecs PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include
  ${PROJECT_SOURCE_DIR}/store/include ${PROJECT_SOURCE_DIR}/core/include)
target_link_libraries(skybrick_image_codecs PRIVATE PkgConfig::OIIO)
set_target_properties(skybrick_image_codecs PROPERTIES CXX_VISIBILITY_PRESET hidden)
add_dependencies(skybrick_render skybrick_image_codecs)
target_compile_definitions(skybrick_render PRIVATE
  SKYBRICK_IMAGE_CODECS_BUILD_PATH="$<TARGET_FILE:skybrick_image_codecs>")
