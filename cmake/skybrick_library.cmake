# skybrick_library(<target> SHARED|MODULE <source>...): every library of ours is made here, so that
# each is shared on purpose (not because a Find module set BUILD_SHARED_LIBS) and each is installed.
#
#   SHARED  a library the executable links (skybrick_store ...): alias skybrick::<name> (the target's
#           name without "skybrick_"), the warnings, installed to lib/skybrick/ with RPATH $ORIGIN.
#   MODULE  a plug-in loaded with dlopen (core/src/module.cpp): file lib<target>.so, no alias, the
#           warnings, installed to lib/skybrick/ too, beside the library that loads it (the first
#           place LoadModuleEntry looks after $SKYBRICK_..., then <exe>/../lib/skybrick/).
#
# The executable goes to bin/ with RPATH $ORIGIN/../lib/skybrick (cmd/CMakeLists.txt), so
# `cmake --install build --prefix P` gives a P/bin/skybrick that runs from any directory
# (tests/install/install_test.sh checks it). Targets, sources and options beyond these are set on the
# target as usual after the call.
set(SKYBRICK_LIBDIR lib/skybrick)

function(skybrick_library target kind)
  if(NOT kind STREQUAL "SHARED" AND NOT kind STREQUAL "MODULE")
    message(FATAL_ERROR "skybrick_library(${target} ${kind}): the kind is SHARED or MODULE")
  endif()
  add_library(${target} ${kind} ${ARGN})
  target_link_libraries(${target} PRIVATE skybrick::warnings)
  if(kind STREQUAL "SHARED")
    string(REGEX REPLACE "^skybrick_" "" short "${target}")
    add_library(skybrick::${short} ALIAS ${target})
  else()
    set_target_properties(${target} PROPERTIES PREFIX "lib")
  endif()
  skybrick_install_library(${target})
endfunction()

# Installs a shared library or module made by a bare add_library (skybrick_library calls it).
function(skybrick_install_library target)
  set_target_properties(${target} PROPERTIES INSTALL_RPATH "$ORIGIN")
  install(TARGETS ${target} LIBRARY DESTINATION ${SKYBRICK_LIBDIR})
  set_property(GLOBAL APPEND PROPERTY SKYBRICK_LIBRARIES ${target})
endfunction()

# Fails the configure step when a library of ours (a target named skybrick_*, outside tests/) was
# made with a bare add_library: it would not be installed (the installed binary would not start), or
# it would be static or shared depending on what some Find module set. Called once at the end of the
# top-level CMakeLists.txt.
function(skybrick_check_libraries)
  get_property(known GLOBAL PROPERTY SKYBRICK_LIBRARIES)
  set(dirs "${PROJECT_SOURCE_DIR}")
  while(dirs)
    list(POP_FRONT dirs dir)
    get_property(subdirs DIRECTORY "${dir}" PROPERTY SUBDIRECTORIES)
    list(APPEND dirs ${subdirs})
    string(FIND "${dir}/" "${PROJECT_SOURCE_DIR}/tests/" in_tests)
    if(in_tests EQUAL 0)
      continue()  # the tests' own helpers (skybrick_test_util) are static on purpose
    endif()
    get_property(targets DIRECTORY "${dir}" PROPERTY BUILDSYSTEM_TARGETS)
    foreach(t IN LISTS targets)
      get_target_property(type ${t} TYPE)
      if(t MATCHES "^skybrick_" AND type MATCHES "^(SHARED|MODULE|STATIC|OBJECT)_LIBRARY$"
         AND NOT t IN_LIST known)
        message(FATAL_ERROR "${t} (${dir}) is a ${type} made with add_library: make it with "
                            "skybrick_library(${t} SHARED|MODULE ...) (cmake/skybrick_library.cmake) so it is installed")
      endif()
    endforeach()
  endwhile()
endfunction()
