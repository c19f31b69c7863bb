# Fuzz targets (docs: tests/fuzz/README.md). Each is built twice:
#  - fuzz_NAME_replay (any compiler): runs the saved corpus and crash inputs as a ctest case;
#  - fuzz_NAME (SKYBRICK_FUZZ=ON, clang, the fuzz preset): the libFuzzer binary run by tests/fuzz/run.sh.
set(SKYBRICK_FUZZ_TARGETS text_parsers request_params zfp_container manifest ingest_plan fits_source
  shard_file)
foreach(name IN LISTS SKYBRICK_FUZZ_TARGETS)
  add_executable(fuzz_${name}_replay fuzz_${name}.cpp replay_main.cpp)
  target_link_libraries(fuzz_${name}_replay PRIVATE skybrick::products skybrick::render skybrick::lod skybrick::ingest skybrick::store)
  target_include_directories(fuzz_${name}_replay PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  add_test(NAME Fuzz.replay_${name} COMMAND fuzz_${name}_replay ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  if(SKYBRICK_FUZZ)
    add_executable(fuzz_${name} fuzz_${name}.cpp)
    target_link_libraries(fuzz_${name} PRIVATE skybrick::products skybrick::render skybrick::lod skybrick::ingest skybrick::store)
    target_include_directories(fuzz_${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  endif()
endforeach()
# The whole server (fuzz_server.cpp): raw bytes through a real in-process server. It needs the
# HTTP library and the accept guard (connections capped and timed as in `serve`).
add_executable(fuzz_server_replay fuzz_server.cpp replay_main.cpp)
target_link_libraries(fuzz_server_replay PRIVATE skybrick::accept_guard skybrick::httpd skybrick::ingest skybrick::store)
target_compile_definitions(fuzz_server_replay PRIVATE SKYBRICK_SAMPLE_DIR="${PROJECT_SOURCE_DIR}/data-samples")
add_test(NAME Fuzz.replay_server COMMAND fuzz_server_replay ${CMAKE_CURRENT_SOURCE_DIR}/corpus/server)
set_tests_properties(Fuzz.replay_server PROPERTIES TIMEOUT 120)
if(SKYBRICK_FUZZ)
  add_executable(fuzz_server fuzz_server.cpp)
  target_link_libraries(fuzz_server PRIVATE skybrick::accept_guard skybrick::httpd skybrick::ingest skybrick::store)
  target_compile_definitions(fuzz_server PRIVATE SKYBRICK_SAMPLE_DIR="${PROJECT_SOURCE_DIR}/data-samples")
  target_link_options(fuzz_server PRIVATE -fsanitize=fuzzer)
endif()
