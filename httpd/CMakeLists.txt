pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)
add_library(skybrick_httpd src/server.cpp src/metrics.cpp src/http_status.cpp src/openapi.cpp
  src/products_http.cpp)
add_library(skybrick::httpd ALIAS skybrick_httpd)
target_include_directories(skybrick_httpd PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(skybrick_httpd
  PUBLIC skybrick::render skybrick::lod skybrick::store
  PRIVATE PkgConfig::HTTPLIB nlohmann_json::nlohmann_json skybrick::warnings)
