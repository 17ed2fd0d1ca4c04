# vorloop::common: what every room shares (typed YAML config reading with file:line errors, SHA-256).
find_package(OpenSSL REQUIRED)
find_package(ZLIB REQUIRED)  # CRC-32 of state files
add_library(vorloop_common STATIC checked_io.cpp config.cpp heap.cpp sha256.cpp server_args.cpp state/state_io.cpp
                               state/state_file.cpp)
add_library(vorloop::common ALIAS vorloop_common)
target_include_directories(vorloop_common PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}/generated)
configure_file(version.h.in ${PROJECT_BINARY_DIR}/generated/vorloop/version.h @ONLY)
target_link_libraries(vorloop_common PUBLIC yaml-cpp PRIVATE OpenSSL::Crypto ZLIB::ZLIB
                                            nlohmann_json::nlohmann_json vorloop::build_flags)
target_compile_features(vorloop_common PUBLIC cxx_std_20)
