# What every module uses: Status and Result (and SKYBRICK_CHECK), cancel tokens, units and number
# parsing, CRC-32C, the module loader, the uninitialised allocator and the answer buffers.
skybrick_library(skybrick_core SHARED src/units.cpp src/checksum.cpp src/module.cpp src/answer_buffers.cpp)
target_include_directories(skybrick_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(skybrick_core PRIVATE ${CMAKE_DL_LIBS})
