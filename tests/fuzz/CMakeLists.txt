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
