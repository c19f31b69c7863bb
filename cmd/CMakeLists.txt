add_executable(skybrick main.cpp common.cpp ingest_cmd.cpp info_cmd.cpp serve_cmd.cpp endpoint_cmd.cpp)
target_compile_definitions(skybrick PRIVATE SKYBRICK_VERSION="${PROJECT_VERSION}")
target_link_libraries(skybrick PRIVATE skybrick::api skybrick::products skybrick::accept_guard skybrick::httpd skybrick::render skybrick::ingest skybrick::lod skybrick::store CLI11::CLI11
  skybrick::warnings)
# Installed as bin/skybrick; its libraries and modules in lib/skybrick/ (cmake/skybrick_library.cmake).
set_target_properties(skybrick PROPERTIES INSTALL_RPATH "$ORIGIN/../${SKYBRICK_LIBDIR}")
install(TARGETS skybrick RUNTIME DESTINATION bin)
