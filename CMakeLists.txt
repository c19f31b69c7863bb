cmake_minimum_required(VERSION 3.20)
# zfp's CMake config needs OpenMP for C, hence C as well as C++.
project(skybrick VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "" FORCE)
endif()

option(SKYBRICK_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(SKYBRICK_FUZZ "Build the libFuzzer targets (clang; use the fuzz preset)" OFF)
option(SKYBRICK_BUILD_TESTS "Build the GoogleTest suite" ON)
option(SKYBRICK_WERROR "Warnings are errors (scripts/test.sh turns it on; a build for use leaves it off)" OFF)

# Debian ships FindOpenVDB.cmake outside CMake's default module path. It also sets BUILD_SHARED_LIBS
# ON as a side effect; nothing of ours depends on that: every library says its kind
# (skybrick_library, cmake/skybrick_library.cmake).
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(OpenVDB REQUIRED)
find_package(TBB REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(ZLIB REQUIRED)
find_package(MPI COMPONENTS C)  # optional: `mpirun -np N skybrick ingest` (ingest/CMakeLists.txt)
find_package(PkgConfig REQUIRED)
pkg_check_modules(CFITSIO REQUIRED IMPORTED_TARGET cfitsio)

add_library(skybrick_warnings INTERFACE)
target_compile_options(skybrick_warnings INTERFACE -Wall -Wextra -Wconversion -Wno-sign-conversion
  $<$<BOOL:${SKYBRICK_WERROR}>:-Werror>)
add_library(skybrick::warnings ALIAS skybrick_warnings)
include(cmake/skybrick_library.cmake)

if(SKYBRICK_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(SKYBRICK_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

add_subdirectory(core)
add_subdirectory(store)
add_subdirectory(wcs)
add_subdirectory(lod)
add_subdirectory(ingest)
add_subdirectory(render)
add_subdirectory(products)
add_subdirectory(api)
add_subdirectory(httpd)
add_subdirectory(cmd)
add_subdirectory(bench)

if(SKYBRICK_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
skybrick_check_libraries()
