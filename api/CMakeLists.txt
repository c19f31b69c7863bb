# The endpoint table: roi, render and every product declared once (parameters, help, example,
# plan and run), read by the HTTP routes, the CLI's commands, the OpenAPI document and the metrics.
skybrick_library(skybrick_api SHARED src/registry.cpp src/roi_endpoint.cpp src/render_endpoint.cpp
  src/product_endpoints.cpp src/describe.cpp)
target_include_directories(skybrick_api PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(skybrick_api PUBLIC skybrick::products skybrick::lod skybrick::store
  PRIVATE skybrick::render PkgConfig::WCSLIB nlohmann_json::nlohmann_json)
