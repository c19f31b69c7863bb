pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)
# The viewer's files, embedded: regenerated whenever a file under web/ changes.
file(GLOB_RECURSE SKYBRICK_WEB_FILES CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/web/*")
set(SKYBRICK_WEB_CPP "${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp")
add_custom_command(OUTPUT "${SKYBRICK_WEB_CPP}"
  COMMAND ${CMAKE_COMMAND} -DWEB_DIR=${PROJECT_SOURCE_DIR}/web -DOUT=${SKYBRICK_WEB_CPP}
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_web.cmake
  DEPENDS ${SKYBRICK_WEB_FILES} ${PROJECT_SOURCE_DIR}/cmake/embed_web.cmake
  COMMENT "Embedding the viewer (web/)")
# One concept a file (src/server_impl.h lists them): lifecycle, request hooks, routes, metrics text,
# the reserved lane, and the guards, parameters, auth, CORS, conditional requests and access log
# they call; transport.cpp and connection_guard.cpp hold all of the coupling to httplib's loop.
skybrick_library(skybrick_httpd SHARED src/server.cpp src/request_hooks.cpp src/routes.cpp src/metrics_text.cpp
  src/reserved_lane.cpp src/request_guard.cpp src/request_params.cpp src/auth.cpp src/cors.cpp src/conditional.cpp
  src/access_log.cpp src/metrics.cpp src/http_status.cpp src/openapi.cpp src/connection_guard.cpp
  src/cube_registry.cpp src/transport.cpp "${SKYBRICK_WEB_CPP}")
target_include_directories(skybrick_httpd PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(skybrick_httpd
  PUBLIC skybrick::api skybrick::products skybrick::render skybrick::lod skybrick::store
  PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json ${CMAKE_DL_LIBS})
# cpp-httplib listens with a backlog of 5: under a burst of new connections the kernel drops SYNs
# (TcpExtListenOverflows) and those clients wait a full 1 s retransmit (the soak's 1.02 s maxima).
# Every target that includes httplib.h with the server sees the same value (PUBLIC).
target_compile_definitions(skybrick_httpd PUBLIC CPPHTTPLIB_LISTEN_BACKLOG=1024)
# The accept(2) interposer (src/accept_guard.cpp), a library of its own: only the skybrick
# executable and the guard's tests link it, so no other program's accept() is taken over.
skybrick_library(skybrick_accept_guard SHARED src/accept_guard.cpp)
target_include_directories(skybrick_accept_guard PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(skybrick_accept_guard PUBLIC skybrick::httpd PRIVATE PkgConfig::HTTPLIB ${CMAKE_DL_LIBS})
