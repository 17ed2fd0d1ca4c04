# vorloop::common: what every room shares (typed YAML config reading with file:line errors, SHA-256).
find_package(OpenSSL REQUIRED)
add_library(vorloop_common STATIC config.cpp sha256.cpp server_args.cpp)
add_library(vorloop::common ALIAS vorloop_common)
target_include_directories(vorloop_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(vorloop_common PUBLIC yaml-cpp PRIVATE OpenSSL::Crypto vorloop::build_flags)
target_compile_features(vorloop_common PUBLIC cxx_std_20)
