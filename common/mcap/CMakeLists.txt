# vorloop::mcap: MCAP writer and reader written from the MCAP Format Specification (mcap.h).
# zstd and LZ4 (frame format) compress the chunks; zlib's crc32 is MCAP's CRC32.
find_package(PkgConfig REQUIRED)
pkg_check_modules(VL_ZSTD REQUIRED IMPORTED_TARGET libzstd)
pkg_check_modules(VL_LZ4 REQUIRED IMPORTED_TARGET liblz4)
find_package(ZLIB REQUIRED)
add_library(vorloop_mcap STATIC format.cpp writer.cpp reader.cpp recover.cpp)
add_library(vorloop::mcap ALIAS vorloop_mcap)
# The repository root, so that "common/mcap/mcap.h" resolves however this directory is added.
target_include_directories(vorloop_mcap PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/../..)
target_link_libraries(vorloop_mcap PRIVATE PkgConfig::VL_ZSTD PkgConfig::VL_LZ4 ZLIB::ZLIB
                                           vorloop::build_flags)
target_compile_features(vorloop_mcap PUBLIC cxx_std_20)
