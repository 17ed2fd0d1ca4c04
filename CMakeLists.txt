cmake_minimum_required(VERSION 3.25)
project(vorloop VERSION 0.3.0 LANGUAGES C CXX)

# One room = one library target with a thin main (docs/architecture.md, "Rooms").
option(VL_WERROR "Treat warnings as errors (CI turns this on)" OFF)
option(VL_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
option(VL_BUILD_TESTS "Build the GoogleTest suites" ${PROJECT_IS_TOP_LEVEL})
option(VL_BUILD_BENCHMARKS "Build the Google Benchmark programs" ${PROJECT_IS_TOP_LEVEL})
# libFuzzer targets (clang only; scripts/fuzz.sh configures build-fuzz with it, tests/fuzz/README.md)
option(VL_FUZZ "Build the libFuzzer targets of tests/fuzz with clang, ASan and UBSan" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

# Warnings and sanitizers are applied per target through this interface library,
# never by editing global flags.
add_library(vorloop_build_flags INTERFACE)
add_library(vorloop::build_flags ALIAS vorloop_build_flags)
target_compile_options(vorloop_build_flags INTERFACE -Wall -Wextra $<$<BOOL:${VL_WERROR}>:-Werror>)
# Bit-identical results on every x86-64 machine: without this, g++ contracts a*b+c into FMA in the
# AVX-512 clones of the brain's kernels (target_clones) but not in the AVX2/baseline ones, so the
# membrane potentials would depend on the CPU (docs/brain.md, "Determinism across machines").
target_compile_options(vorloop_build_flags INTERFACE -ffp-contract=off)
if(VL_SANITIZE)
  target_compile_options(vorloop_build_flags INTERFACE -fsanitize=address,undefined
                                                       -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  target_link_options(vorloop_build_flags INTERFACE -fsanitize=address,undefined)
endif()

if(VL_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "VL_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  target_compile_options(vorloop_build_flags INTERFACE -fsanitize=fuzzer-no-link,address,undefined
                                                       -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g)
  target_link_options(vorloop_build_flags INTERFACE -fsanitize=address,undefined)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(fastcdr REQUIRED)
find_package(fastrtps 2.9 REQUIRED)
find_package(Simbody REQUIRED)
# Debian's urdfdom 3.0 installs no CMake version file: a versioned find_package fails (docs/build.md).
find_package(urdfdom REQUIRED)
find_package(Threads REQUIRED)
find_package(nlohmann_json 3 REQUIRED)  # summary.json and other small JSON outputs

# Debian's libsimbody is built without NDEBUG and some Simbody classes change layout under NDEBUG:
# every TU that includes Simbody must be compiled with -UNDEBUG (docs/build.md,
# "Simbody and NDEBUG").
add_library(vorloop_simbody INTERFACE)
add_library(vorloop::simbody ALIAS vorloop_simbody)
target_link_libraries(vorloop_simbody INTERFACE SimTKsimbody SimTKmath SimTKcommon)
target_compile_options(vorloop_simbody INTERFACE -UNDEBUG)

if(VL_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()
if(VL_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
endif()

add_subdirectory(common)
add_subdirectory(idl)
add_subdirectory(common/transport)  # vorloop::transport (needs vorloop::msgs from idl/)
add_subdirectory(common/mcap)  # vorloop::mcap: MCAP writer/reader (recordings of runs)
add_subdirectory(transfer_functions)
add_subdirectory(brain_server)
add_subdirectory(body_server)
add_subdirectory(orchestrator)
if(VL_FUZZ)
  add_subdirectory(tests/fuzz)  # the fuzz build builds only the fuzz targets (scripts/fuzz.sh)
elseif(VL_BUILD_TESTS OR VL_BUILD_BENCHMARKS)
  add_subdirectory(tests)  # tests/<room>/: GoogleTest suites and (label "bench") Google Benchmarks
endif()
