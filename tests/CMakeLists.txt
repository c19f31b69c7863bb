find_package(GTest REQUIRED)
include(GoogleTest)

add_library(skybrick_test_util STATIC common/test_util.cpp common/damage.cpp)
target_include_directories(skybrick_test_util PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(skybrick_test_util PUBLIC skybrick::ingest skybrick::store GTest::gtest
  PkgConfig::CFITSIO ZLIB::ZLIB)
# The real cubes live beside the repository in ../shared/data; the bundled copies in data-samples/.
set(SKYBRICK_SHARED_DATA "${PROJECT_SOURCE_DIR}/data-samples")
target_compile_definitions(skybrick_test_util PUBLIC
  SKYBRICK_BIN="$<TARGET_FILE:skybrick>"
  SKYBRICK_SHARED_DATA="${SKYBRICK_SHARED_DATA}")

function(skybrick_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE skybrick_test_util skybrick::ingest skybrick::products skybrick::lod
    skybrick::store PkgConfig::CFITSIO GTest::gtest_main)
  add_dependencies(${name} skybrick)
  # Label "unit": the cases scripts/sanitize.sh runs in the sanitizer build (the GoogleTest ones).
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300 LABELS unit)
  set_property(GLOBAL APPEND PROPERTY SKYBRICK_UNIT_TESTS ${name})
endfunction()

skybrick_test(store_test store/geometry_test.cpp store/manifest_cache_test.cpp store/store_test.cpp
  store/damage_test.cpp store/brick_memory_test.cpp)
skybrick_test(lod_test lod/roi_test.cpp)
skybrick_test(ingest_test ingest/pyramid_test.cpp ingest/extremes_test.cpp ingest/fits_test.cpp
  ingest/plan_test.cpp ingest/header_bytes_test.cpp)
target_link_libraries(ingest_test PRIVATE nlohmann_json::nlohmann_json)
# The parallel ingest under Open MPI's mpirun (local ranks): needs MPI found at configure time.
if(MPI_C_FOUND AND MPIEXEC_EXECUTABLE)
  skybrick_test(mpi_ingest_test ingest/mpi_ingest_test.cpp)
  target_link_libraries(mpi_ingest_test PRIVATE nlohmann_json::nlohmann_json)
  target_compile_definitions(mpi_ingest_test PRIVATE SKYBRICK_MPIRUN="${MPIEXEC_EXECUTABLE}")
else()
  message(WARNING "mpirun not found: the parallel ingest tests are not built (scripts/install-deps.sh installs openmpi-bin)")
endif()
# The fleet (deploy/local-fleet.sh: replicas behind HAProxy): needs haproxy and curl.
find_program(SKYBRICK_HAPROXY haproxy)
find_program(SKYBRICK_CURL curl)
if(SKYBRICK_HAPROXY AND SKYBRICK_CURL)
  foreach(mode load reingest)
    add_test(NAME Fleet.${mode}
      COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/deploy/fleet_test.py $<TARGET_FILE:skybrick>
              ${PROJECT_SOURCE_DIR}/deploy/local-fleet.sh ${SKYBRICK_SHARED_DATA} ${mode})
    set_tests_properties(Fleet.${mode} PROPERTIES TIMEOUT 180 SKIP_RETURN_CODE 77)
  endforeach()
else()
  message(WARNING "haproxy or curl not found: the fleet tests are not built (scripts/install-deps.sh installs them)")
endif()
skybrick_test(cmd_test cmd/cli_test.cpp)
# CASA images and IDIA HDF5: inputs made at test time by ingest/radio_inputs.py.
skybrick_test(radio_test ingest/radio_test.cpp)
target_compile_definitions(radio_test PRIVATE SKYBRICK_TEST_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
# The MIRIAD test writes its image with casacore's copy of MIRIAD's I/O library,
# and the per-channel beam test sets beams through casacore.
target_link_libraries(radio_test PRIVATE ${CASACORE_LIB_casa_mirlib} ${CASACORE_LIB_casa_images}
  ${CASACORE_LIB_casa_coordinates} ${CASACORE_LIB_casa_lattices} ${CASACORE_LIB_casa_tables}
  ${CASACORE_LIB_casa_casa} ${CASACORE_LIB_casa_scimath})
skybrick_test(render_test render/render_test.cpp render/skip_test.cpp render/golden_test.cpp render/padded_test.cpp)
target_include_directories(render_test PRIVATE ${PROJECT_SOURCE_DIR}/render/src)  # brick_table.h
target_link_libraries(render_test PRIVATE skybrick::render)
skybrick_test(httpd_test httpd/server_test.cpp)
target_link_libraries(httpd_test PRIVATE skybrick::accept_guard skybrick::httpd PkgConfig::HTTPLIB PkgConfig::WCSLIB
  nlohmann_json::nlohmann_json)
target_include_directories(httpd_test PRIVATE ${PROJECT_SOURCE_DIR}/httpd/src)  # admission.h
skybrick_test(httpd_damage_test httpd/damage_serve_test.cpp)
target_link_libraries(httpd_damage_test PRIVATE skybrick::httpd PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
skybrick_test(products_test products/products_test.cpp products/astro_test.cpp)
target_link_libraries(products_test PRIVATE skybrick::httpd PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
skybrick_test(httpd_hardening_test httpd/hardening_test.cpp)
target_link_libraries(httpd_hardening_test PRIVATE skybrick::accept_guard skybrick::httpd PkgConfig::HTTPLIB
  nlohmann_json::nlohmann_json)
# The transport writes each answer as one unit (issue 15): BufferedSocketStream (httpd/src).
skybrick_test(httpd_transport_test httpd/transport_test.cpp httpd/tcp_segments.cpp)
target_link_libraries(httpd_transport_test PRIVATE skybrick::httpd PkgConfig::HTTPLIB)
target_include_directories(httpd_transport_test PRIVATE ${PROJECT_SOURCE_DIR}/httpd/src)

# The viewer in a real browser (tests/browser/viewer.test.mjs): needs node, chromium and
# `npm ci --prefix tests/browser` (scripts/test.sh does all three). Screenshots go to
# build/.../tests/browser-out.
find_program(SKYBRICK_NODE node)
find_program(SKYBRICK_CHROMIUM NAMES chromium chromium-browser)
if(SKYBRICK_NODE AND SKYBRICK_CHROMIUM)
  add_test(NAME Browser.viewer_lod_hq_alignment_and_readout
    COMMAND ${SKYBRICK_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/browser/viewer.test.mjs $<TARGET_FILE:skybrick>
            ${SKYBRICK_SHARED_DATA}/l1448_13co.fits ${CMAKE_CURRENT_BINARY_DIR}/browser-out
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/browser)
  set_tests_properties(Browser.viewer_lod_hq_alignment_and_readout PROPERTIES TIMEOUT 300
    ENVIRONMENT "CHROMIUM=${SKYBRICK_CHROMIUM}")
else()
  message(WARNING "node or chromium not found: the browser test is not built (scripts/install-deps.sh installs them)")
endif()
add_subdirectory(fuzz)
# `cmake --install` into a temporary prefix, then the installed binary from another directory
# (tests/install/install_test.sh). It installs the whole build: not for a build of a few targets.
add_test(NAME Install.prefix_binary_runs_from_any_directory
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install/install_test.sh ${CMAKE_BINARY_DIR} $<TARGET_FILE:skybrick>
          ${PROJECT_SOURCE_DIR})
set_tests_properties(Install.prefix_binary_runs_from_any_directory PROPERTIES TIMEOUT 120)
# The native shard reader against OpenVDB's parse (store/src/shard_reader.h, vdb_codec.h: private).
skybrick_test(shard_reader_test store/shard_reader_test.cpp)
target_include_directories(shard_reader_test PRIVATE ${PROJECT_SOURCE_DIR}/store/src)
# Every GoogleTest executable, for scripts/sanitize.sh (which builds only these and what they need).
get_property(SKYBRICK_UNIT_TEST_TARGETS GLOBAL PROPERTY SKYBRICK_UNIT_TESTS)
add_custom_target(unit_tests)
add_dependencies(unit_tests ${SKYBRICK_UNIT_TEST_TARGETS})
