add_library(skybrick_lod src/reduce.cpp src/pyramid_builder.cpp src/roi.cpp src/formats.cpp)
add_library(skybrick::lod ALIAS skybrick_lod)
target_include_directories(skybrick_lod PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(skybrick_lod PUBLIC skybrick::store TBB::tbb PRIVATE skybrick::warnings)
