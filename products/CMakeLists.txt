# The 1-D and 2-D products: reading (products.cpp) and requests (product.cpp: parameter tables,
# Parse<Kind>Request, Execute<Kind>), shared by the HTTP server and the CLI.
add_library(skybrick_products src/products.cpp src/product.cpp)
add_library(skybrick::products ALIAS skybrick_products)
target_include_directories(skybrick_products PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# lod's encoders (FITS, npy, zfp) and WCS; render's colour maps and PNG encoder.
target_link_libraries(skybrick_products PUBLIC skybrick::lod skybrick::store TBB::tbb
  PRIVATE skybrick::render PkgConfig::WCSLIB nlohmann_json::nlohmann_json skybrick::warnings)
